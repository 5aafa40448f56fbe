"""Training targets and loss: a task-aligned assigner (TOOD) and the YOLOv8-style loss.

Notation (per image): ``N`` anchors, ``M`` ground-truth objects (padded per
batch, ``gt_mask`` marks the real ones), ``C`` classes, ``R = reg_max`` bins.

Assignment.  An anchor is a *candidate* for an object when its point lies in
the object's box, enlarged to at least one stride on each side of its centre
so that even a box smaller than a cell gets a candidate at every level (the
small-object fix of STAL).  Among its candidates, an object keeps the ``topk``
with the highest alignment ``t = s^alpha * u^beta``, where ``s`` is the
predicted probability of the object's class and ``u`` the IoU of the
predicted box with the object.  An anchor claimed by several objects goes to
the one it overlaps most.  The soft class target of a positive anchor is
``t / max(t) * max(u)`` (maxima over that object's positives), so the class
score learns to rank boxes by localisation quality.

Loss = ``box * CIoU + cls * BCE + dfl * DFL``, each normalised by the sum of the
soft targets, so that it does not depend on how many objects a batch holds.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor
from torchvision.ops import box_iou, complete_box_iou_loss

from detector.boxes import decode_ltrb, dfl_expectation, encode_ltrb
from detector.config import LossConfig


def candidate_mask(gt_boxes: Tensor, points: Tensor, stride: Tensor) -> Tensor:
    """Anchors whose point lies in each object's box, enlarged to at least ``stride`` wide and high.

    Parameters
    ----------
    gt_boxes : Tensor, shape (B, M, 4)
        Objects, xyxy input pixels.
    points : Tensor, shape (N, 2)
        Anchor points, input pixels.
    stride : Tensor, shape (N, 1)
        Stride of each anchor.

    Returns
    -------
    Tensor of bool, shape (B, M, N)
    """
    centre = (gt_boxes[..., :2] + gt_boxes[..., 2:]) / 2  # (B, M, 2)
    size = gt_boxes[..., 2:] - gt_boxes[..., :2]
    half = torch.maximum(size[:, :, None, :], stride[None, None, :, :].expand(-1, -1, -1, 2)) / 2  # (B, M, N, 2)
    offset = (points[None, None] - centre[:, :, None, :]).abs()
    return (offset < half).all(dim=-1)


def task_aligned_assign(
    scores: Tensor,
    pred_boxes: Tensor,
    points: Tensor,
    stride: Tensor,
    gt_labels: Tensor,
    gt_boxes: Tensor,
    gt_mask: Tensor,
    topk: int = 10,
    alpha: float = 0.5,
    beta: float = 6.0,
    eps: float = 1e-9,
) -> tuple[Tensor, Tensor, Tensor]:
    """Assign objects to anchors by the task-alignment metric.

    Parameters
    ----------
    scores : Tensor, shape (B, N, C)
        Predicted class probabilities (detached).
    pred_boxes : Tensor, shape (B, N, 4)
        Predicted boxes, xyxy input pixels (detached).
    points, stride : Tensor, shapes (N, 2), (N, 1)
        Anchor points and strides.
    gt_labels : Tensor of int64, shape (B, M)
        Class index 0 .. C-1 of each object.
    gt_boxes : Tensor, shape (B, M, 4)
        Objects, xyxy input pixels.
    gt_mask : Tensor of bool, shape (B, M)
        True for real objects, False for padding.

    Returns
    -------
    fg : Tensor of bool, shape (B, N)
        Positive anchors.
    target_boxes : Tensor, shape (B, N, 4)
        The assigned object's box at each anchor (meaningful where ``fg``).
    target_scores : Tensor, shape (B, N, C)
        Soft class targets, ``t / max t * max u`` in the assigned class, 0 elsewhere.
    """
    b, n, c = scores.shape
    m = gt_boxes.shape[1]
    if m == 0:
        return (
            torch.zeros(b, n, dtype=torch.bool, device=scores.device),
            torch.zeros(b, n, 4, device=scores.device),
            torch.zeros_like(scores),
        )
    cand = candidate_mask(gt_boxes, points, stride) & gt_mask[:, :, None]  # (B, M, N)
    iou = torch.stack([box_iou(gt_boxes[i], pred_boxes[i]) for i in range(b)])  # (B, M, N)
    cls_score = scores.gather(2, gt_labels[:, None, :].expand(-1, n, -1)).permute(0, 2, 1)  # (B, M, N)
    # t = s^alpha * u^beta, only at candidates
    metric = cls_score.pow(alpha) * iou.pow(beta) * cand
    k = min(topk, n)
    # non-candidates rank below every candidate, even one with t = 0
    top_idx = metric.masked_fill(~cand, -1.0).topk(k, dim=-1).indices  # (B, M, k)
    top = torch.zeros_like(cand).scatter_(-1, top_idx, True)
    pos = top & cand  # (B, M, N)
    # an anchor claimed by several objects goes to the one it overlaps most
    multi = pos.sum(dim=1, keepdim=True) > 1  # (B, 1, N)
    best = F.one_hot(iou.masked_fill(~pos, -1.0).argmax(dim=1), m).permute(0, 2, 1).bool()  # (B, M, N)
    pos = torch.where(multi, best & pos, pos)
    fg = pos.any(dim=1)  # (B, N)
    gt_idx = pos.float().argmax(dim=1)  # (B, N): assigned object (0 where not fg)
    target_boxes = gt_boxes.gather(1, gt_idx[..., None].expand(-1, -1, 4))
    target_labels = gt_labels.gather(1, gt_idx)
    # normalised alignment: t / max_t * max_u per object, over its positives
    metric = metric * pos
    max_t = metric.amax(dim=-1, keepdim=True)
    max_u = (iou * pos).amax(dim=-1, keepdim=True)
    norm = (metric * max_u / (max_t + eps)).amax(dim=1)  # (B, N)
    target_scores = F.one_hot(target_labels, c).float() * (norm * fg)[..., None]
    return fg, target_boxes, target_scores


def dfl_loss(logits: Tensor, target: Tensor, reg_max: int) -> Tensor:
    """Distribution focal loss per anchor, mean over the four sides.

    Parameters
    ----------
    logits : Tensor, shape (K, 4 * reg_max)
        Bin logits of the box sides.
    target : Tensor, shape (K, 4)
        Target distances in stride units, inside [0, reg_max - 1).

    Returns
    -------
    Tensor, shape (K,)
        ``-(w_l log p_l + w_r log p_r)`` with ``l = floor(y)``, ``r = l + 1``, ``w_l = r - y``, ``w_r = y - l``.
    """
    z = logits.reshape(-1, reg_max)
    y = target.reshape(-1)
    left = y.long()
    w_right = y - left
    ce_l = F.cross_entropy(z, left, reduction="none")
    ce_r = F.cross_entropy(z, (left + 1).clamp(max=reg_max - 1), reduction="none")
    return ((1 - w_right) * ce_l + w_right * ce_r).reshape(-1, 4).mean(dim=-1)


class DetectionLoss:
    """Assign, then ``box * CIoU + cls * BCE + dfl * DFL``; call with raw predictions and padded targets."""

    def __init__(self, config: LossConfig, num_classes: int, reg_max: int) -> None:
        self.config = config
        self.num_classes = num_classes
        self.reg_max = reg_max

    def __call__(
        self, raw: Tensor, points: Tensor, stride: Tensor, targets: dict[str, Tensor]
    ) -> tuple[Tensor, dict[str, float]]:
        """Total loss (scalar, differentiable) and its detached parts.

        Parameters
        ----------
        raw : Tensor, shape (B, N, 4 * reg_max + C)
            Network output.
        points, stride : Tensor, shapes (N, 2), (N, 1)
        targets : dict
            ``boxes`` (B, M, 4) xyxy input pixels, ``labels`` (B, M) int64, ``mask`` (B, M) bool.
        """
        cfg, r = self.config, self.reg_max
        raw = raw.float()
        box_logits, cls_logits = raw[..., : 4 * r], raw[..., 4 * r :]
        pred_boxes = decode_ltrb(dfl_expectation(box_logits, r), points, stride)
        with torch.no_grad():
            fg, target_boxes, target_scores = task_aligned_assign(
                cls_logits.sigmoid(),
                pred_boxes.detach(),
                points,
                stride,
                targets["labels"],
                targets["boxes"],
                targets["mask"],
                cfg.topk,
                cfg.alpha,
                cfg.beta,
            )
        norm = target_scores.sum().clamp(min=1.0)
        loss_cls = F.binary_cross_entropy_with_logits(cls_logits, target_scores, reduction="sum") / norm
        if fg.any():
            weight = target_scores.sum(dim=-1)[fg]
            loss_box = (complete_box_iou_loss(pred_boxes[fg], target_boxes[fg], reduction="none") * weight).sum() / norm
            expand = stride.expand(fg.shape[0], -1, -1)[fg]
            ltrb = encode_ltrb(target_boxes[fg], points.expand(fg.shape[0], -1, -1)[fg], expand)
            ltrb = ltrb.clamp(0, r - 1 - 0.01)
            loss_dfl = (dfl_loss(box_logits[fg], ltrb, r) * weight).sum() / norm
        else:
            loss_box = raw.sum() * 0.0
            loss_dfl = raw.sum() * 0.0
        total = cfg.box * loss_box + cfg.cls * loss_cls + cfg.dfl * loss_dfl
        parts = {"box": float(loss_box.detach()), "cls": float(loss_cls.detach()), "dfl": float(loss_dfl.detach())}
        return total, parts
