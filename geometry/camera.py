"""Pinhole cameras in the OpenCV convention (x right, y down, z forward).

``K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`` maps camera coordinates to pixels:
``u = fx * X / Z + cx``, ``v = fy * Y / Z + cy``; pixel centres sit at integer
``(u, v)``, so the top-left pixel's centre is (0, 0).
``T_world_camera`` maps OpenCV camera coordinates into the world.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from common.types import FloatArray
from geometry.transforms import transform_from

T_OPENCV_OPENGL = np.diag([1.0, -1.0, -1.0, 1.0])
"""Maps OpenGL camera coordinates (x right, y up, z backward) into OpenCV ones."""


def check_intrinsics(K: ArrayLike, name: str = "K") -> FloatArray:
    """Validate a 3x3 pinhole intrinsic matrix (positive focal lengths, last row 0 0 1)."""
    arr = np.asarray(K, dtype=np.float64)
    if arr.shape != (3, 3):
        raise ValueError(f"{name}: expected a 3x3 intrinsic matrix, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: contains NaN or inf")
    if arr[0, 0] <= 0 or arr[1, 1] <= 0 or not np.allclose(arr[2], [0.0, 0.0, 1.0]) or arr[1, 0] != 0:
        raise ValueError(f"{name}: expected [[fx, s, cx], [0, fy, cy], [0, 0, 1]] with fx, fy > 0, got {arr.tolist()}")
    return arr


PIXEL_EDGE_OFFSET = 0.5
"""Pixel-edge minus pixel-centre coordinates: ``u_edge = u_centre + 1/2``.

Pixel-centre coordinates (OpenCV, this toolkit) put the centre of the top-left
pixel at (0, 0); pixel-edge ones (OpenGL-style renderers such as SAPIEN and
pyrender, COLMAP) put its top-left corner there.
"""


def intrinsics_edge_from_centre(K: ArrayLike) -> FloatArray:
    """K (3, 3) in pixel-edge coordinates from K (3, 3) in pixel-centre ones: ``cx + 1/2``, ``cy + 1/2``."""
    out = np.array(K, dtype=np.float64)
    out[:2, 2] += PIXEL_EDGE_OFFSET
    return out


def intrinsics_centre_from_edge(K: ArrayLike) -> FloatArray:
    """K (3, 3) in pixel-centre coordinates from K (3, 3) in pixel-edge ones: ``cx - 1/2``, ``cy - 1/2``."""
    out = np.array(K, dtype=np.float64)
    out[:2, 2] -= PIXEL_EDGE_OFFSET
    return out


def pixels_edge_from_centre(uv: ArrayLike) -> FloatArray:
    """Pixel-edge coordinates (..., 2) of pixel-centre ones (..., 2): ``u + 1/2``, ``v + 1/2``."""
    return np.asarray(uv, dtype=np.float64) + PIXEL_EDGE_OFFSET


def pixels_centre_from_edge(uv: ArrayLike) -> FloatArray:
    """Pixel-centre coordinates (..., 2) of pixel-edge ones (..., 2): ``u - 1/2``, ``v - 1/2``."""
    return np.asarray(uv, dtype=np.float64) - PIXEL_EDGE_OFFSET


def rescale_pixels(uv: ArrayLike, scale: float | ArrayLike) -> FloatArray:
    """Pixel-centre coordinates (..., 2) of the same points in an image resized by ``scale``.

    Pixel edges scale, centres do not: ``u' = scale (u + 1/2) - 1/2``; ``scale`` is
    a number or per-axis ``(s_u, s_v)`` (new size / old size).
    """
    return np.asarray(scale, dtype=np.float64) * (np.asarray(uv, dtype=np.float64) + 0.5) - 0.5


def intrinsics_of_window(K: ArrayLike, origin: ArrayLike, scale: float = 1.0) -> FloatArray:
    """K (3, 3) of a camera that sees only the window of the image whose top-left pixel edge is ``origin``
    ``(u0, v0)`` (pixels of the image of ``K``), at ``scale`` times its resolution.

    A pixel centre ``u`` of the image lies at ``u' = scale (u - u0 + 1/2) - 1/2`` in the window
    (:func:`rescale_pixels` of ``u - u0``), so ``fx' = scale fx``, ``cx' = scale (cx - u0 + 1/2) - 1/2``;
    the window of origin 0 is the whole image resized by ``scale``.
    """
    out = check_intrinsics(K).copy()
    out[:2, 2] = rescale_pixels(out[:2, 2] - np.asarray(origin, dtype=np.float64), scale)
    out[:2, :2] *= scale
    return out


def intrinsics_from_fov(width: int, height: int, fovy_deg: float) -> FloatArray:
    """Square-pixel K for an image of ``width`` x ``height`` pixels and vertical field of view.

    ``fy = (height / 2) / tan(fovy / 2)``, ``fx = fy``, principal point at the
    image centre ``((width - 1) / 2, (height - 1) / 2)`` in pixel-centre coordinates.
    """
    fy = 0.5 * height / np.tan(0.5 * np.radians(fovy_deg))
    return np.array([[fy, 0.0, (width - 1) / 2.0], [0.0, fy, (height - 1) / 2.0], [0.0, 0.0, 1.0]])


def project(points_camera: ArrayLike, K: ArrayLike) -> FloatArray:
    """Pixels (..., 2) of points (..., 3) in the OpenCV camera frame (metres); Z must be > 0."""
    p = np.asarray(points_camera, dtype=np.float64)
    k = np.asarray(K, dtype=np.float64)
    z = p[..., 2:3]
    # u = fx X/Z + s Y/Z + cx ; v = fy Y/Z + cy
    xy = p[..., :2] / z
    u = k[0, 0] * xy[..., 0] + k[0, 1] * xy[..., 1] + k[0, 2]
    v = k[1, 1] * xy[..., 1] + k[1, 2]
    return np.stack([u, v], axis=-1)


def backproject(uv: ArrayLike, depth: ArrayLike, K: ArrayLike) -> FloatArray:
    """Camera-frame points (..., 3) from pixels (..., 2) and depth Z (...) in metres.

    ``p = Z * K^-1 [u, v, 1]^T``, the inverse of :func:`project`.
    """
    pix = np.asarray(uv, dtype=np.float64)
    z = np.asarray(depth, dtype=np.float64)
    k = np.asarray(K, dtype=np.float64)
    y = (pix[..., 1] - k[1, 2]) / k[1, 1]
    x = (pix[..., 0] - k[0, 2] - k[0, 1] * y) / k[0, 0]
    return np.stack([x * z, y * z, z], axis=-1)


def depth_to_points(
    depth: ArrayLike, K: ArrayLike, mask: ArrayLike | None = None
) -> tuple[FloatArray, NDArray[np.intp]]:
    """Back-project a depth image into camera-frame points.

    Parameters
    ----------
    depth : array-like, shape (H, W)
        Metric depth Z along the optical axis, metres; 0 or non-finite = no reading.
    K : array-like, shape (3, 3)
        Intrinsics.
    mask : array-like of bool, shape (H, W), optional
        Pixels to use.

    Returns
    -------
    points : ndarray, shape (n, 3)
        Points in the OpenCV camera frame, metres.
    pixels : ndarray of int, shape (n, 2)
        Their (row, column) indices.
    """
    d = np.asarray(depth, dtype=np.float64)
    valid = np.isfinite(d) & (d > 0)
    if mask is not None:
        valid &= np.asarray(mask, dtype=bool)
    rows, cols = np.nonzero(valid)
    pts = backproject(np.stack([cols, rows], axis=-1).astype(np.float64), d[rows, cols], K)
    return pts, np.stack([rows, cols], axis=-1)


def look_at(eye: ArrayLike, target: ArrayLike, up: ArrayLike = (0.0, 0.0, 1.0)) -> FloatArray:
    """``T_world_camera`` (4, 4) of an OpenCV camera at ``eye`` looking at ``target``.

    The camera z axis points at the target, x is ``z cross up`` (right in the
    image) and y completes the right-handed frame (down in the image).
    """
    e = np.asarray(eye, dtype=np.float64)
    z = np.asarray(target, dtype=np.float64) - e
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, dtype=np.float64))
    if np.linalg.norm(x) < 1e-9:
        raise ValueError("look_at: viewing direction is parallel to 'up'")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return transform_from(np.stack([x, y, z], axis=1), e)


def opengl_from_opencv(T_world_camera_cv: ArrayLike) -> FloatArray:
    """World pose of the OpenGL camera frame from the OpenCV one (a 180 degree turn about x)."""
    return np.asarray(T_world_camera_cv, dtype=np.float64) @ T_OPENCV_OPENGL


def opencv_from_opengl(T_world_camera_gl: ArrayLike) -> FloatArray:
    """World pose of the OpenCV camera frame from the OpenGL one."""
    return np.asarray(T_world_camera_gl, dtype=np.float64) @ T_OPENCV_OPENGL
