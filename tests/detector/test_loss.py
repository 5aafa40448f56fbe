from __future__ import annotations

import torch
from torchvision.ops import box_iou

from detector.boxes import decode_ltrb, dfl_expectation, make_anchors
from detector.config import LossConfig
from detector.loss import DetectionLoss, candidate_mask, dfl_loss, task_aligned_assign

# a 32 x 32 input at stride 8: 4 x 4 anchors at 4, 12, 20, 28 px
POINTS, STRIDE = make_anchors([(4, 4)], (8,))


def anchor(x: float, y: float) -> int:
    return int(((POINTS[:, 0] == x) & (POINTS[:, 1] == y)).nonzero())


def far_boxes() -> torch.Tensor:
    """Predicted boxes (1, 16, 4) that overlap nothing of interest."""
    return torch.tensor([100.0, 100.0, 110.0, 110.0]).repeat(1, 16, 1)


def assign(pred: torch.Tensor, gt: list[list[float]], labels: list[int], mask: list[bool], topk: int = 10):
    scores = torch.full((1, 16, 2), 0.5)
    return task_aligned_assign(
        scores,
        pred,
        POINTS,
        STRIDE,
        torch.tensor([labels]),
        torch.tensor([gt]),
        torch.tensor([mask]),
        topk=topk,
        alpha=0.5,
        beta=6.0,
    )


def test_topk_keeps_the_best_aligned_candidates_with_normalised_targets() -> None:
    pred = far_boxes()
    pred[0, anchor(4, 4)] = torch.tensor([0.0, 0.0, 16.0, 16.0])  # IoU 1 with the object
    pred[0, anchor(12, 4)] = torch.tensor([0.0, 0.0, 16.0, 8.0])  # IoU 0.5
    fg, boxes, scores = assign(pred, [[0.0, 0.0, 16.0, 16.0]], [1], [True], topk=2)
    assert fg[0].nonzero().flatten().tolist() == sorted([anchor(4, 4), anchor(12, 4)])
    # t = s^0.5 u^6 with equal s: targets t / max t * max u = 1 and 0.5^6
    assert scores[0, anchor(4, 4)].tolist() == [0.0, 1.0]
    torch.testing.assert_close(scores[0, anchor(12, 4)], torch.tensor([0.0, 0.5**6]))
    assert boxes[0, anchor(12, 4)].tolist() == [0.0, 0.0, 16.0, 16.0]
    assert scores[0, ~fg[0]].abs().sum() == 0


def test_box_smaller_than_a_cell_still_gets_its_nearest_anchor() -> None:
    gt = [[13.0, 13.0, 15.0, 15.0]]  # 2 x 2 px, no anchor point inside
    assert candidate_mask(torch.tensor([gt]), POINTS, STRIDE)[0, 0].nonzero().flatten().tolist() == [anchor(12, 12)]
    pred = far_boxes()
    pred[0, anchor(12, 12)] = torch.tensor(gt[0])
    fg, _, scores = assign(pred, gt, [0], [True])
    assert fg[0].nonzero().flatten().tolist() == [anchor(12, 12)]
    assert scores[0, anchor(12, 12)].tolist() == [1.0, 0.0]


def test_anchor_claimed_twice_goes_to_the_object_it_overlaps_most() -> None:
    a, b = [0.0, 0.0, 16.0, 16.0], [8.0, 0.0, 24.0, 16.0]
    pred = far_boxes()
    shared = anchor(12, 4)  # inside both boxes
    pred[0, shared] = torch.tensor(b)  # IoU 1 with b, 1/3 with a
    pred[0, anchor(4, 4)] = torch.tensor(a)
    fg, boxes, scores = assign(pred, [a, b], [0, 1], [True, True])
    assert fg[0, shared] and boxes[0, shared].tolist() == b
    assert scores[0, shared].tolist() == [0.0, 1.0]
    assert boxes[0, anchor(4, 4)].tolist() == a


def test_padding_and_empty_targets_assign_nothing() -> None:
    pred = far_boxes()
    pred[0, anchor(4, 4)] = torch.tensor([0.0, 0.0, 16.0, 16.0])
    fg, _, scores = assign(pred, [[0.0, 0.0, 16.0, 16.0]], [0], [False])
    assert not fg.any() and scores.sum() == 0
    fg, boxes, scores = task_aligned_assign(
        torch.rand(2, 16, 2), torch.rand(2, 16, 4), POINTS, STRIDE, torch.zeros(2, 0, dtype=torch.int64),
        torch.zeros(2, 0, 4), torch.zeros(2, 0, dtype=torch.bool),
    )  # fmt: skip
    assert fg.shape == (2, 16) and not fg.any() and boxes.shape == (2, 16, 4) and scores.sum() == 0


def test_dfl_loss_interpolates_neighbouring_bins() -> None:
    r = 8
    g = torch.Generator().manual_seed(1)
    z = torch.randn(1, 4 * r, generator=g)
    ce = -z.reshape(4, r).log_softmax(-1)
    got = dfl_loss(z, torch.tensor([[2.0, 2.25, 0.0, 6.5]]), r)
    expected = (ce[0, 2] + (0.75 * ce[1, 2] + 0.25 * ce[1, 3]) + ce[2, 0] + (0.5 * ce[3, 6] + 0.5 * ce[3, 7])) / 4
    torch.testing.assert_close(got, expected.reshape(1))


def test_dfl_minimum_has_the_target_as_expectation() -> None:
    r = 8
    z = torch.zeros(1, 4 * r, requires_grad=True)
    target = torch.tensor([[1.3, 4.0, 0.6, 5.75]])
    opt = torch.optim.Adam([z], lr=0.1)
    for _ in range(400):
        opt.zero_grad()
        dfl_loss(z, target, r).sum().backward()
        opt.step()
    torch.testing.assert_close(dfl_expectation(z.detach(), r), target, rtol=0, atol=0.02)


def test_loss_trains_raw_predictions_onto_the_objects() -> None:
    torch.manual_seed(0)
    points, stride = make_anchors([(8, 8), (4, 4)], (8, 16))
    loss_fn = DetectionLoss(LossConfig(), num_classes=2, reg_max=8)
    targets = {
        "boxes": torch.tensor([[[6.0, 10.0, 30.0, 26.0], [40.0, 36.0, 58.0, 60.0]]]),
        "labels": torch.tensor([[0, 1]]),
        "mask": torch.tensor([[True, True]]),
    }
    raw = torch.zeros(1, len(points), 4 * 8 + 2)
    raw[..., 32:] = -4.0
    raw.requires_grad_(True)
    first, _ = loss_fn(raw, points, stride, targets)
    opt = torch.optim.Adam([raw], lr=0.05)
    for _ in range(150):
        loss, parts = loss_fn(raw, points, stride, targets)
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert loss.item() < 0.25 * first.item()
    with torch.no_grad():
        boxes = decode_ltrb(dfl_expectation(raw[0, :, :32], 8), points, stride)
        scores = raw[0, :, 32:].sigmoid()
    for k, label in enumerate([0, 1]):
        best = scores[:, label].argmax()
        assert box_iou(boxes[best : best + 1], targets["boxes"][0, k : k + 1]).item() > 0.9
        assert scores[best, label] > 0.5 and scores[best, 1 - label] < 0.1


def test_loss_without_objects_is_finite_and_only_classification() -> None:
    points, stride = make_anchors([(4, 4)], (8,))
    loss_fn = DetectionLoss(LossConfig(), num_classes=2, reg_max=8)
    raw = torch.randn(2, 16, 34, requires_grad=True)
    empty = {
        "boxes": torch.zeros(2, 0, 4),
        "labels": torch.zeros(2, 0, dtype=torch.int64),
        "mask": torch.zeros(2, 0, dtype=torch.bool),
    }
    loss, parts = loss_fn(raw, points, stride, empty)
    loss.backward()
    assert parts["box"] == 0.0 and parts["dfl"] == 0.0 and parts["cls"] > 0
    assert torch.isfinite(raw.grad).all()
