"""Skill model files: a :class:`~learning.skill.Skill` as a plain ``.npz``, no pickle.

Format version 1 holds these arrays (``numpy.load(path, allow_pickle=False)``
reads them without this package):

==================  ===========  =====================================================
key                 shape        content
==================  ===========  =====================================================
format              ()           the string ``"tidybot-skill"``
format_version      ()           int, 1
frame               ()           skill frame name (str)
duration            ()           mean demonstration duration, s
q_ref               (4,)         reference / auxiliary quaternion in the skill frame
database_t          (N,)         phases in [0, 1]
database_mean       (N, 6)       ``[p (m), u (rad)]`` in the skill frame
database_cov        (N, 6, 6)    covariances of the above
length_scale        ()           KMP kernel length scale (phase units)
lambda_mean         ()           KMP mean regularisation
lambda_cov          ()           KMP covariance regularisation
via_variance        ()           default via-point variance, m^2 and rad^2
gmm_weights         (C,)         GMM over ``[s, p, u]``
gmm_means           (C, 7)
gmm_covariances     (C, 7, 7)
==================  ===========  =====================================================

Files are written atomically; loading checks the format name, the version and
every shape, and rejects files that need pickle.
"""

from __future__ import annotations

import os
import zipfile
from pathlib import Path

import numpy as np

from common.files import atomic_write
from geometry.quaternions import check_quaternions
from learning.database import ReferenceDatabase
from learning.errors import LearningError
from learning.skill import Skill

SKILL_FORMAT = "tidybot-skill"
SKILL_FORMAT_VERSION = 1


def save_skill(path: str | os.PathLike[str], skill: Skill, overwrite: bool = False) -> Path:
    """Write a skill file atomically; refuses to replace a file unless ``overwrite``. Returns the path."""
    p = Path(path)
    arrays = {
        "format": np.array(SKILL_FORMAT),
        "format_version": np.array(SKILL_FORMAT_VERSION, dtype=np.int64),
        "frame": np.array(skill.frame),
        "duration": np.array(skill.duration),
        "q_ref": np.asarray(skill.q_ref, dtype=np.float64),
        "database_t": skill.database.t,
        "database_mean": skill.database.mean,
        "database_cov": skill.database.cov,
        "length_scale": np.array(skill.length_scale),
        "lambda_mean": np.array(skill.lambda_mean),
        "lambda_cov": np.array(skill.lambda_cov),
        "via_variance": np.array(skill.via_variance),
        "gmm_weights": np.asarray(skill.gmm_weights, dtype=np.float64),
        "gmm_means": np.asarray(skill.gmm_means, dtype=np.float64),
        "gmm_covariances": np.asarray(skill.gmm_covariances, dtype=np.float64),
    }
    with atomic_write(p, overwrite, "wb") as f:
        np.savez(f, **arrays)  # type: ignore[arg-type]
    return p


def _scalar(z: dict[str, np.ndarray], key: str, path: Path) -> float:
    v = z[key]
    if v.shape != () or not np.issubdtype(v.dtype, np.number) or not np.isfinite(v):
        raise LearningError(f"{path}: {key} must be a finite number, got shape {v.shape} dtype {v.dtype}")
    return float(v)


def _string(z: dict[str, np.ndarray], key: str, path: Path) -> str:
    v = z[key]
    if v.shape != () or v.dtype.kind != "U":
        raise LearningError(f"{path}: {key} must be a string, got shape {v.shape} dtype {v.dtype}")
    return str(v)


def _shaped(z: dict[str, np.ndarray], key: str, shape: tuple[int, ...], path: Path) -> np.ndarray:
    v = z[key]
    if v.shape != shape or not np.issubdtype(v.dtype, np.floating):
        raise LearningError(f"{path}: {key} must have shape {shape} (float), got {v.shape} {v.dtype}")
    if not np.all(np.isfinite(v)):
        raise LearningError(f"{path}: {key} contains NaN or inf")
    return v.astype(np.float64)


def load_skill(path: str | os.PathLike[str]) -> Skill:
    """Read a skill file, checking format, version and shapes.

    Raises
    ------
    LearningError
        (a ValueError) If the file is missing, not an npz, needs pickle, has another format or
        version, or an array has the wrong shape.
    """
    p = Path(path)
    if not p.is_file():
        raise LearningError(f"{p}: no such skill file")
    if not zipfile.is_zipfile(p):
        raise LearningError(f"{p}: not an .npz skill file (not a zip archive)")
    try:
        with np.load(p, allow_pickle=False) as npz:
            z = {k: npz[k] for k in npz.files}
    except ValueError as err:
        if "pickle" in str(err):
            raise LearningError(
                f"{p}: contains pickled objects; skill files are plain arrays (refusing to unpickle)"
            ) from None
        raise LearningError(f"{p}: not a skill file ({err})") from None
    except (OSError, zipfile.BadZipFile, EOFError) as err:
        raise LearningError(f"{p}: not an .npz skill file ({err})") from None
    if "format" not in z or z["format"].dtype.kind != "U" or str(z["format"]) != SKILL_FORMAT:
        raise LearningError(f"{p}: not a skill file (format {z.get('format')!r}, expected {SKILL_FORMAT!r})")
    version = z.get("format_version")
    if version is None or version.shape != () or int(version) != SKILL_FORMAT_VERSION:
        raise LearningError(
            f"{p}: skill file format version {None if version is None else version.tolist()!r}, "
            f"this toolkit reads version {SKILL_FORMAT_VERSION}"
        )
    missing = [
        k
        for k in (
            "frame duration q_ref database_t database_mean database_cov length_scale lambda_mean lambda_cov "
            "via_variance gmm_weights gmm_means gmm_covariances"
        ).split()
        if k not in z
    ]
    if missing:
        raise LearningError(f"{p}: skill file lacks {', '.join(missing)}")
    t = z["database_t"]
    if t.ndim != 1 or len(t) == 0:
        raise LearningError(f"{p}: database_t must have shape (N,) with N >= 1, got {t.shape}")
    N = len(t)
    C = z["gmm_weights"].shape[0] if z["gmm_weights"].ndim == 1 else -1
    if C < 0:
        raise LearningError(f"{p}: gmm_weights must have shape (C,), got {z['gmm_weights'].shape}")
    try:
        q_ref = check_quaternions(_shaped(z, "q_ref", (4,), p), f"{p}: q_ref")
        db = ReferenceDatabase(
            _shaped(z, "database_t", (N,), p),
            _shaped(z, "database_mean", (N, 6), p),
            _shaped(z, "database_cov", (N, 6, 6), p),
        )
    except ValueError as err:
        raise LearningError(f"{p}: {err}") from None
    return Skill(
        db,
        q_ref,
        _string(z, "frame", p),
        _scalar(z, "duration", p),
        _scalar(z, "length_scale", p),
        _scalar(z, "lambda_mean", p),
        _scalar(z, "lambda_cov", p),
        _scalar(z, "via_variance", p),
        _shaped(z, "gmm_weights", (C,), p),
        _shaped(z, "gmm_means", (C, 7), p),
        _shaped(z, "gmm_covariances", (C, 7, 7), p),
    )
