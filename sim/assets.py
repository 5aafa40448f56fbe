"""Procedural assets: meshes built with trimesh and textures drawn with numpy.

Every mesh is expressed in its object frame and built from a shape name and a
size tuple, so that any renderer can rebuild exactly the same geometry from a
scene description (:mod:`sim.sampling`).  Textures are generated once per
machine into a cache directory (PNG, :func:`cache_dir`) and reused: not the
package's directory, which may be read-only once installed, nor the working one.

Object frames
-------------
- ``clamp``: origin at the centre of the bottom face of the base block, x along
  the long axis (lever at +x, knob at -x), z up; the peg points down along -z
  from the origin.  Dimensions in :mod:`sim.workcell`.
- ``box`` (sx, sy, sz), ``cylinder`` (radius, height), ``cone`` (radius,
  height), ``capsule`` (radius, length): origin at the centre of the bottom
  face, z up.  ``sphere`` (radius,): origin at the centre.
- ``bin`` (sx, sy, sz, wall): open top, origin at the centre of the floor's
  underside.
- ``rail`` (length, width, height, x offset of the hole rows...): origin at the
  centre of the underside, length along y.
- ``table`` (sx, sy, thickness): origin at the centre of the top face.
"""

from __future__ import annotations

import functools
import os
from pathlib import Path

import cv2
import numpy as np
import shapely.geometry as sg
import trimesh

from common.files import write_bytes_atomic
from common.images import write_png_atomic
from sim import workcell as wc

TEXTURE_CACHE = "textures-v1"
"""Cache subdirectory of the textures; a new name when the texture generators change (stale PNGs are never read)."""
TEXTURE_VARIANTS = 6
"""Number of procedural wood textures; a scene picks one and tints it."""
TEXTURE_SIZE = 512


# ---------------------------------------------------------------------- meshes
def _box(sx: float, sy: float, sz: float, center: tuple[float, float, float]) -> trimesh.Trimesh:
    m = trimesh.creation.box(extents=(sx, sy, sz))
    m.apply_translation(center)
    return m


def _cylinder(r: float, h: float, center: tuple[float, float, float], sections: int = 32) -> trimesh.Trimesh:
    m = trimesh.creation.cylinder(radius=r, height=h, sections=sections)
    m.apply_translation(center)
    return m


def clamp_parts() -> list[trimesh.Trimesh]:
    """Convex parts of the grid clamp (object frame): base, lever, knob, peg."""
    base_h = wc.CLAMP_BASE_HEIGHT
    lx, ly, lz = wc.CLAMP_LEVER
    return [
        _box(wc.CLAMP_LENGTH, wc.CLAMP_WIDTH, base_h, (0.0, 0.0, base_h / 2)),
        _box(lx, ly, lz, (wc.CLAMP_LENGTH / 2 - lx / 2 - 0.002, 0.0, base_h + lz / 2)),
        _cylinder(wc.CLAMP_KNOB_RADIUS, wc.CLAMP_KNOB_HEIGHT, (-0.011, 0.0, base_h + wc.CLAMP_KNOB_HEIGHT / 2)),
        _cylinder(wc.CLAMP_PEG_RADIUS, wc.CLAMP_PEG_LENGTH, (0.0, 0.0, -wc.CLAMP_PEG_LENGTH / 2), sections=24),
    ]


def bin_parts(sx: float, sy: float, sz: float, wall: float) -> list[trimesh.Trimesh]:
    """Floor and four walls of an open bin (object frame)."""
    return [
        _box(sx, sy, wall, (0, 0, wall / 2)),
        _box(wall, sy, sz, (sx / 2 - wall / 2, 0, sz / 2)),
        _box(wall, sy, sz, (-sx / 2 + wall / 2, 0, sz / 2)),
        _box(sx - 2 * wall, wall, sz, (0, sy / 2 - wall / 2, sz / 2)),
        _box(sx - 2 * wall, wall, sz, (0, -sy / 2 + wall / 2, sz / 2)),
    ]


def rail_mesh(length: float, width: float, height: float) -> trimesh.Trimesh:
    """A rail profile with two rows of real through holes (object frame, length along y)."""
    outline = sg.box(-width / 2, -length / 2, width / 2, length / 2)
    ys = np.arange(-length / 2 + wc.HOLE_PITCH / 2, length / 2 - wc.HOLE_PITCH / 2 + 1e-9, wc.HOLE_PITCH)
    holes = [sg.Point(dx, y).buffer(wc.HOLE_DIAMETER / 2, quad_segs=6) for dx in wc.HOLE_ROW_OFFSETS for y in ys]
    polygon = outline.difference(sg.MultiPolygon(holes))
    return trimesh.creation.extrude_polygon(polygon, height)


def _union(parts: list[trimesh.Trimesh]) -> trimesh.Trimesh:
    return trimesh.boolean.union(parts, engine="manifold")


@functools.lru_cache(maxsize=256)
def mesh_for(shape: str, size: tuple[float, ...]) -> trimesh.Trimesh:
    """Watertight triangle mesh (object frame, metres) of a shape; cached, do not modify.

    Raises
    ------
    ValueError
        For an unknown shape name.
    """
    if shape == "clamp":
        mesh = _union(clamp_parts())
    elif shape == "box":
        mesh = _box(size[0], size[1], size[2], center=(0, 0, size[2] / 2))
    elif shape == "cylinder":
        mesh = _cylinder(size[0], size[1], (0, 0, size[1] / 2))
    elif shape == "cone":
        mesh = trimesh.creation.cone(radius=size[0], height=size[1], sections=32)
    elif shape == "capsule":
        mesh = trimesh.creation.capsule(radius=size[0], height=size[1], count=(16, 16))
        mesh.apply_translation((0, 0, size[1] / 2 + size[0]))
    elif shape == "sphere":
        mesh = trimesh.creation.icosphere(subdivisions=3, radius=size[0])
    elif shape == "bin":
        mesh = _union(bin_parts(*size))
    elif shape == "rail":
        mesh = rail_mesh(*size)
    elif shape == "table":
        mesh = _box(size[0], size[1], size[2], center=(0, 0, -size[2] / 2))
    else:
        raise ValueError(
            f"unknown shape {shape!r}; expected clamp, box, cylinder, cone, capsule, sphere, bin, rail, table"
        )
    mesh.fix_normals()
    return mesh


def collision_parts(shape: str, size: tuple[float, ...]) -> list[trimesh.Trimesh]:
    """Convex pieces used for physics (object frame)."""
    if shape == "clamp":
        return clamp_parts()
    if shape == "bin":
        return bin_parts(*size)
    if shape == "rail":
        return [_box(size[1], size[0], size[2], (0, 0, size[2] / 2))]
    return [mesh_for(shape, size).convex_hull]


def render_arrays(
    shape: str, size: tuple[float, ...], uv_scale: float = 0.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Vertices (n, 3) float32, triangles (m, 3) uint32, normals (n, 3), uvs (n, 2) for rendering.

    Vertices are split per face where the surface bends by more than 30 degrees,
    so boxes get flat faces and cylinders smooth sides.  UVs are a planar
    projection on the object's xy plane, ``uv = xy / uv_scale`` (0 = no texture).
    """
    return _render_arrays(shape, tuple(size), float(uv_scale))


@functools.lru_cache(maxsize=256)
def _render_arrays(
    shape: str, size: tuple[float, ...], uv_scale: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    mesh = trimesh.graph.smooth_shade(mesh_for(shape, size), angle=np.radians(30))
    v = np.asarray(mesh.vertices, dtype=np.float32)
    uv = v[:, :2] / uv_scale if uv_scale > 0 else np.zeros((len(v), 2), np.float32)
    return (
        v,
        np.asarray(mesh.faces, dtype=np.uint32),
        np.asarray(mesh.vertex_normals, dtype=np.float32),
        uv.astype(np.float32),
    )


# -------------------------------------------------------------------- textures
def _fractal_noise(rng: np.random.Generator, size: int, octaves: int = 5) -> np.ndarray:
    """Smooth value noise in [0, 1], shape (size, size), tileable enough for a table."""
    out = np.zeros((size, size), np.float32)
    amp, total = 1.0, 0.0
    for o in range(octaves):
        cells = 4 * 2**o
        grid = rng.random((cells, cells)).astype(np.float32)
        out += amp * cv2.resize(grid, (size, size), interpolation=cv2.INTER_CUBIC)
        total += amp
        amp *= 0.5
    out /= total
    return (out - out.min()) / max(float(out.max() - out.min()), 1e-6)


def wood_texture(variant: int, size: int = TEXTURE_SIZE) -> np.ndarray:
    """RGB uint8 (size, size, 3) wood grain: rings along x bent by noise."""
    rng = np.random.default_rng(1000 + variant)
    y, x = np.mgrid[0:size, 0:size].astype(np.float32) / size
    warp = _fractal_noise(rng, size, 4)
    rings = 30 + 20 * rng.random()
    # grain: sin(2 pi (rings * y + 1.2 * warp)): long rings along x, bent by low-frequency noise
    g = 0.5 + 0.5 * np.sin(
        2 * np.pi * (rings * (y + 0.02 * np.sin(2 * np.pi * x * rng.uniform(0.5, 1.5))) + 1.2 * warp)
    )
    fine = _fractal_noise(rng, size, 6)
    t = 0.55 * g**3 + 0.25 * fine + 0.2 * warp
    light = np.array(rng.uniform([180, 130, 80], [225, 175, 120]), np.float32)
    dark = light * rng.uniform(0.45, 0.65)
    img = dark[None, None] + (light - dark)[None, None] * t[..., None]
    return np.clip(img, 0, 255).astype(np.uint8)


def brushed_metal_texture(size: int = TEXTURE_SIZE) -> np.ndarray:
    """RGB uint8 (size, size, 3) brushed aluminium: streaks along y (the rail length)."""
    rng = np.random.default_rng(7)
    lines = np.repeat(rng.random((1, size)).astype(np.float32), size, 0)
    streak = cv2.GaussianBlur(lines, (0, 0), sigmaX=0.7, sigmaY=40)
    t = 0.8 * streak + 0.2 * _fractal_noise(rng, size, 5)
    img: np.ndarray = 150 + 60 * t
    return np.clip(np.repeat(img[..., None], 3, -1), 0, 255).astype(np.uint8)


def cache_dir() -> Path:
    """Where generated files are kept: ``$TIDYBOT_CACHE``, else ``$XDG_CACHE_HOME/tidybot`` (``~/.cache/tidybot``)."""
    if os.environ.get("TIDYBOT_CACHE"):
        return Path(os.environ["TIDYBOT_CACHE"]).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME", "")
    # the XDG base directory specification ignores a relative XDG_CACHE_HOME
    return (Path(xdg) if os.path.isabs(xdg) else Path.home() / ".cache") / "tidybot"


def texture_path(name: str) -> Path:
    """Path of a generated texture PNG (``wood_<k>`` or ``metal``), creating it on first use."""
    path = cache_dir() / TEXTURE_CACHE / f"{name}.png"
    if not path.exists():
        if name.startswith("wood_"):
            image = wood_texture(int(name.split("_")[1]))
        elif name == "metal":
            image = brushed_metal_texture()
        else:
            raise ValueError(f"unknown texture {name!r}; expected wood_<0..{TEXTURE_VARIANTS - 1}> or metal")
        try:
            write_png_atomic(path, image)
        except OSError as exc:  # not writable, or a file where a folder should be
            raise OSError(f"texture cache: {exc}; set TIDYBOT_CACHE to a writable folder") from None
    return path


def load_texture(name: str) -> np.ndarray:
    """Texture as RGB uint8 (H, W, 3)."""
    img = cv2.imread(str(texture_path(name)), cv2.IMREAD_COLOR)
    if img is None:
        raise ValueError(f"cannot read texture {texture_path(name)}")
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def export_assets(out_dir: Path) -> list[Path]:
    """Write the clamp, rail and bin meshes (``out_dir/meshes``, OBJ) and all textures (``out_dir/textures``, PNG)."""
    written = []
    mesh_dir = out_dir / "meshes"
    mesh_dir.mkdir(parents=True, exist_ok=True)
    for name, shape, size in [
        ("clamp", "clamp", ()),
        ("rail", "rail", (wc.RAIL_Y[1] - wc.RAIL_Y[0], wc.RAIL_WIDTH, wc.RAIL_HEIGHT)),
        ("bin", "bin", (*wc.BIN_SIZE, wc.BIN_WALL)),
    ]:
        path = mesh_dir / f"{name}.obj"
        mesh_for(shape, size).export(str(path))
        written.append(path)
    for name in [*(f"wood_{k}" for k in range(TEXTURE_VARIANTS)), "metal"]:
        path = out_dir / "textures" / f"{name}.png"
        write_bytes_atomic(path, texture_path(name).read_bytes())
        written.append(path)
    return written
