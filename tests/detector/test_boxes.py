from __future__ import annotations

import numpy as np
import torch

from detector.boxes import boxes_to_source, decode_ltrb, dfl_expectation, encode_ltrb, letterbox_params, make_anchors


def test_make_anchors_exact_centres() -> None:
    points, stride = make_anchors([(2, 3), (1, 2)], (8, 16))
    expected = [[4, 4], [12, 4], [20, 4], [4, 12], [12, 12], [20, 12], [8, 8], [24, 8]]
    assert points.tolist() == expected
    assert stride.squeeze(1).tolist() == [8] * 6 + [16] * 2


def test_encode_decode_round_trip() -> None:
    g = torch.Generator().manual_seed(0)
    points = torch.rand(500, 2, generator=g) * 600
    stride = torch.tensor([8.0, 16.0, 32.0])[torch.randint(0, 3, (500, 1), generator=g)]
    wh = torch.rand(500, 2, generator=g) * 60 + 1
    offset = (torch.rand(500, 2, generator=g) - 0.5) * wh  # anchor anywhere inside its box
    boxes = torch.cat([points - wh / 2 + offset, points + wh / 2 + offset], dim=1)
    dist = encode_ltrb(boxes, points, stride)
    assert (dist > 0).all()
    torch.testing.assert_close(decode_ltrb(dist, points, stride), boxes, rtol=0, atol=1e-4)
    # and the other way round
    torch.testing.assert_close(encode_ltrb(decode_ltrb(dist, points, stride), points, stride), dist, rtol=0, atol=1e-5)


def test_encode_exact_values() -> None:
    box = torch.tensor([[10.0, 20.0, 50.0, 28.0]])
    dist = encode_ltrb(box, torch.tensor([[18.0, 24.0]]), torch.tensor([[8.0]]))
    assert dist.tolist() == [[1.0, 0.5, 4.0, 0.5]]


def test_dfl_expectation_of_one_hot_and_mixed_bins() -> None:
    r = 16
    logits = torch.full((1, 4 * r), -1e4)
    for side, k in enumerate([0, 3, 7, 15]):
        logits[0, side * r + k] = 0.0
    assert dfl_expectation(logits, r).tolist() == [[0.0, 3.0, 7.0, 15.0]]
    # equal mass on bins 2 and 3 -> 2.5
    two = torch.full((1, 4 * r), -1e4)
    two[0, [2, 3, r + 2, r + 3, 2 * r + 2, 2 * r + 3, 3 * r + 2, 3 * r + 3]] = 0.0
    torch.testing.assert_close(dfl_expectation(two, r), torch.full((1, 4), 2.5))


def test_letterbox_params_and_back_mapping() -> None:
    r, px, py = letterbox_params((640, 480), (320, 320))
    assert (r, px, py) == (0.5, 0.0, 40.0)
    src = torch.tensor([[100.0, 50.0, 300.0, 400.0]])
    dst = src * r + torch.tensor([px, py, px, py])
    torch.testing.assert_close(boxes_to_source(dst, r, px, py, (640, 480)), src)
    # clipping to the source image
    out = boxes_to_source(torch.tensor([[-5.0, 0.0, 400.0, 330.0]]), r, px, py, (640, 480))
    assert out.tolist() == [[0.0, 0.0, 640.0, 480.0]]


def test_letterbox_params_upscale_keeps_aspect() -> None:
    r, px, py = letterbox_params((160, 100), (640, 480))
    assert r == 4.0 and px == 0.0 and py == 40.0
    assert np.isclose(round(100 * r) + 2 * py, 480)
