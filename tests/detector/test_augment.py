from __future__ import annotations

import numpy as np

from detector import augment


def canvas_with_boxes(w: int, h: int, boxes: list[list[int]]) -> tuple[np.ndarray, np.ndarray]:
    """Black image with white filled boxes; box = [x1, y1, x2, y2] with x2, y2 exclusive."""
    img = np.zeros((h, w, 3), np.uint8)
    for x1, y1, x2, y2 in boxes:
        img[y1:y2, x1:x2] = 255
    return img, np.asarray(boxes, np.float32)


def white_bbox(img: np.ndarray, region: np.ndarray | None = None) -> list[int]:
    """[x1, y1, x2, y2] (exclusive) of pixels brighter than 128, within an optional xyxy region."""
    mask = img[..., 0] > 128
    if region is not None:
        x1, y1, x2, y2 = (int(round(v)) for v in region)
        sub = np.zeros_like(mask)
        sub[max(y1 - 1, 0) : y2 + 1, max(x1 - 1, 0) : x2 + 1] = True
        mask &= sub
    ys, xs = np.nonzero(mask)
    return [int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1]


def test_letterbox_pixels_follow_the_boxes() -> None:
    img, boxes = canvas_with_boxes(200, 100, [[20, 10, 60, 30]])
    out, r, px, py = augment.letterbox(img, (160, 160))
    assert out.shape == (160, 160, 3) and (r, px, py) == (0.8, 0.0, 40.0)
    assert (out[:40] == augment.PAD_VALUE).all() and (out[120:] == augment.PAD_VALUE).all()
    moved = boxes[0] * r + [px, py, px, py]
    np.testing.assert_allclose(white_bbox(out), moved, atol=1)


def test_zoom_shift_moves_pixels_and_boxes_alike() -> None:
    img, boxes = canvas_with_boxes(128, 96, [[30, 20, 50, 40], [90, 60, 110, 70]])
    out, moved = augment.zoom_shift(img, boxes, (64.0, 48.0), (128, 96), 1.25, (6.0, -4.0))
    # p' = 1.25 (p - (64, 48)) + (64, 48) + (6, -4)
    expected = 1.25 * (boxes - [64, 48, 64, 48]) + [70, 44, 70, 44]
    np.testing.assert_allclose(moved, expected, atol=1e-4)
    for box in moved:
        np.testing.assert_allclose(white_bbox(out, box), box, atol=1.5)


def test_mosaic_places_each_image_around_the_centre() -> None:
    imgs, bxs = [], []
    for k in range(4):
        img, b = canvas_with_boxes(64, 48, [[10 + k, 8, 30 + k, 20]])
        imgs.append(img)
        bxs.append(b)
    canvas, boxes, src = augment.mosaic_canvas(imgs, bxs, (70.0, 50.0), (64, 48))
    assert canvas.shape == (96, 128, 3) and src.tolist() == [0, 1, 2, 3]
    # image 0 ends at the centre, 1 starts there in x, 2 in y, 3 in both
    offsets = [(70 - 64, 50 - 48), (70, 50 - 48), (70 - 64, 50), (70, 50)]
    for k, (ox, oy) in enumerate(offsets):
        np.testing.assert_allclose(boxes[k], bxs[k][0] + [ox, oy, ox, oy])
        assert white_bbox(canvas, boxes[k]) == [int(v) for v in boxes[k]]


def test_clip_and_filter_drops_slivers_and_mostly_hidden_boxes() -> None:
    boxes = np.array([[10, 10, 30, 30], [-18, 10, 2, 30], [-5, 10, 15, 30], [50, 50, 52, 70]], np.float32)
    kept, keep = augment.clip_and_filter(boxes, (64, 64), min_px=3.0, min_kept=0.25)
    assert keep.tolist() == [True, False, True, False]
    assert kept.tolist() == [[10, 10, 30, 30], [0, 10, 15, 30]]


def test_flips_are_involutions_and_track_pixels() -> None:
    img, boxes = canvas_with_boxes(100, 80, [[5, 10, 25, 20]])
    lr, lr_boxes = augment.flip_lr(img, boxes)
    assert white_bbox(lr) == [75, 10, 95, 20] and lr_boxes.tolist() == [[75, 10, 95, 20]]
    back, back_boxes = augment.flip_lr(lr, lr_boxes)
    assert (back == img).all() and (back_boxes == boxes).all()
    ud, ud_boxes = augment.flip_ud(img, boxes)
    assert white_bbox(ud) == [5, 60, 25, 70] and ud_boxes.tolist() == [[5, 60, 25, 70]]


def test_hsv_jitter_is_seeded_and_keeps_grey_grey() -> None:
    rng = np.random.default_rng(0)
    img = rng.integers(0, 256, (32, 32, 3), dtype=np.uint8)
    a = augment.hsv_jitter(img, (0.015, 0.7, 0.4), np.random.default_rng(1))
    b = augment.hsv_jitter(img, (0.015, 0.7, 0.4), np.random.default_rng(1))
    assert (a == b).all() and a.shape == img.shape and not (a == img).all()
    grey = np.full((8, 8, 3), 100, np.uint8)
    out = augment.hsv_jitter(grey, (0.5, 0.9, 0.0), np.random.default_rng(2))
    assert (out == 100).all()  # no saturation: hue and saturation changes do nothing, value gain 0
