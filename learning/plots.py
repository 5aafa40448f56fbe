"""Pictures of a learned skill: the thesis figures as one PNG (matplotlib, Agg), and a rerun recording.

:func:`figure` draws, per position axis of the skill frame (columns x, y, z):

1. demonstrations before DTW (thesis Fig. 3.4 left), against time;
2. after DTW (Fig. 3.4 right), against phase;
3. GMM components as 2-sigma ellipses over the aligned data (Fig. 3.5a);
4. the GMR mean with a 2-sigma band (Fig. 3.5b);
5. the KMP mean with a 2-sigma band (Fig. 3.5c);
6. adaptation to a new end point at three length scales, one panel each
   (Fig. 4.3 a-c: l = 0.01, 0.1, 0.3).

:func:`record` writes the 3-D trajectories to a ``.rrd`` file for the rerun viewer.
Both write atomically and refuse to overwrite without ``overwrite=True``.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import Ellipse

from common.files import atomic_write, check_writable
from common.recording import rerun_recording
from common.types import FloatArray
from learning.demonstrations import Demonstration
from learning.pose_kmp import PoseKMP, poses_from_features
from learning.skill import Learned

VIA_LENGTH_SCALES = (0.01, 0.1, 0.3)
"""Length scales of the via-point panels (thesis Fig. 4.3 a, b, c)."""

DEFAULT_END_OFFSET = (0.0, 0.10, 0.0)
"""Shift (m, skill frame) of the new end point in the via-point panels."""

AXES = ("x", "y", "z")


def via_adaptations(
    learned: Learned, end_offset: Sequence[float] = DEFAULT_END_OFFSET, n: int = 200
) -> tuple[FloatArray, FloatArray, list[FloatArray], list[FloatArray]]:
    """KMP trajectories adapted to a shifted end point at :data:`VIA_LENGTH_SCALES`.

    Returns
    -------
    phase : ndarray, shape (n,)
    end : ndarray, shape (3,)
        The new end position in the skill frame, m.
    adapted : list of ndarray, shapes (n, 3)
        One trajectory with the end via point per length scale, skill frame.
    free : list of ndarray, shapes (n, 3)
        The same length scales without the via point.
    """
    skill = learned.skill
    db = skill.database
    p_end, q_end = poses_from_features(db.mean[-1:], skill.q_ref)
    end: FloatArray = p_end[0] + np.asarray(end_offset, dtype=np.float64)
    phase = np.linspace(0.0, 1.0, n, dtype=np.float64)
    adapted, free = [], []
    for ls in VIA_LENGTH_SCALES:
        kmp = PoseKMP(ls, skill.lambda_mean, skill.lambda_cov, skill.via_variance).fit(db, skill.q_ref)
        free.append(kmp.predict(phase)[0])
        adapted.append(kmp.with_via_points([(1.0, end, q_end[0])]).predict(phase)[0])
    return phase, end, adapted, free


def _ellipse(ax: Axes, mean: FloatArray, cov: FloatArray, color: str) -> None:
    vals, vecs = np.linalg.eigh(cov)
    vals = np.maximum(vals, 0.0)
    angle = float(np.degrees(np.arctan2(vecs[1, 1], vecs[0, 1])))
    # 2-sigma: full axes 2 * 2 * sqrt(lambda)
    ax.add_patch(
        Ellipse(
            (float(mean[0]), float(mean[1])),
            4.0 * np.sqrt(vals[1]),
            4.0 * np.sqrt(vals[0]),
            angle=angle,
            facecolor=color,
            alpha=0.3,
            edgecolor=color,
        )
    )


def figure(learned: Learned, end_offset: Sequence[float] = DEFAULT_END_OFFSET) -> Figure:
    """The thesis figures for one learned skill (see the module docstring); returns the figure."""
    skill = learned.skill
    frame = skill.frame
    # a bare Figure renders with Agg and touches no global pyplot state
    fig = Figure(figsize=(13, 19), layout="constrained")
    axes = fig.subplots(6, 3)
    colors = matplotlib.rcParams["axes.prop_cycle"].by_key()["color"]
    db = skill.database
    phase = np.linspace(0.0, 1.0, 200)
    p_kmp, _, cov_kmp = skill.kmp.predict(phase)
    via_phase, end, adapted, free = via_adaptations(learned, end_offset)
    std_gmr = np.sqrt(np.maximum(np.diagonal(db.cov, axis1=1, axis2=2), 0.0))
    std_kmp = np.sqrt(np.maximum(np.diagonal(cov_kmp, axis1=1, axis2=2), 0.0))
    for k, name in enumerate(AXES):
        ax = axes[0, k]
        for h, d in enumerate(learned.local):
            ax.plot(d.t - d.t[0], d.positions[:, k], color=colors[h % len(colors)], lw=1)
        ax.set(title=f"demonstrations before DTW ({name})", xlabel="t [s]", ylabel=f"{name} in {frame} [m]")
        ax = axes[1, k]
        for h, d in enumerate(learned.aligned):
            s = (d.t - d.t[0]) / (d.t[-1] - d.t[0])
            ax.plot(s, d.positions[:, k], color=colors[h % len(colors)], lw=1)
        ax.set(title=f"after DTW ({name})", xlabel="phase s", ylabel=f"{name} [m]")
        ax = axes[2, k]
        ax.scatter(learned.data[:, 0], learned.data[:, 1 + k], s=1, color="0.6")
        for c in range(len(skill.gmm_weights)):
            idx = [0, 1 + k]
            _ellipse(ax, skill.gmm_means[c, idx], skill.gmm_covariances[c][np.ix_(idx, idx)], colors[c % len(colors)])
        ax.set(title=f"GMM, C = {len(skill.gmm_weights)}, 2-sigma ellipses ({name})", xlabel="phase s")
        ax = axes[3, k]
        ax.fill_between(db.t, db.mean[:, k] - 2 * std_gmr[:, k], db.mean[:, k] + 2 * std_gmr[:, k], alpha=0.3)
        ax.plot(db.t, db.mean[:, k], lw=2)
        ax.set(title=f"GMR mean and 2-sigma ({name})", xlabel="phase s", ylabel=f"{name} [m]")
        ax = axes[4, k]
        ax.fill_between(
            phase, p_kmp[:, k] - 2 * std_kmp[:, k], p_kmp[:, k] + 2 * std_kmp[:, k], alpha=0.3, color=colors[1]
        )
        ax.plot(phase, p_kmp[:, k], lw=2, color=colors[1], label="KMP")
        ax.plot(db.t, db.mean[:, k], "k--", lw=1, label="GMR")
        ax.legend(loc="best", fontsize=8)
        ax.set(title=f"KMP mean and 2-sigma, l = {skill.length_scale:g} ({name})", xlabel="phase s")
    for j, (ls, p, p_free) in enumerate(zip(VIA_LENGTH_SCALES, adapted, free)):
        ax = axes[5, j]
        for k, name in enumerate(AXES):
            ax.plot(via_phase, p_free[:, k], "--", color=colors[k], lw=1)
            ax.plot(via_phase, p[:, k], color=colors[k], lw=2, label=name)
            ax.plot([1.0], [end[k]], "o", color=colors[k])
        miss = float(np.linalg.norm(p[-1] - end)) * 1e3
        ax.set(
            title=f"new end point, l = {ls:g}: misses it by {miss:.2f} mm",
            xlabel="phase s",
            ylabel=f"position in {frame} [m]",
        )
        ax.legend(loc="best", fontsize=8)
    fig.suptitle(
        f"skill in frame '{frame}' from {len(learned.local)} demonstrations; bottom row: via point with covariance "
        f"{skill.via_variance:g} I, dashed without it"
    )
    return fig


def save_figure(learned: Learned, path: str | os.PathLike[str], overwrite: bool = False) -> Path:
    """Draw :func:`figure` and write it as a PNG atomically; returns the path."""
    p = check_writable(path, overwrite)
    fig = figure(learned)
    with atomic_write(p, overwrite, "wb") as f:
        fig.savefig(f, format="png", dpi=90)
    return p


def record(
    learned: Learned,
    demos_base: Sequence[Demonstration],
    path: str | os.PathLike[str],
    overwrite: bool = False,
) -> Path:
    """Write a rerun recording (.rrd) of the 3-D trajectories; returns the path.

    Entities: ``base/demos/<name>`` (recorded, base frame), ``<frame>/demos/<name>``
    (skill frame, after DTW), ``<frame>/gmr``, ``<frame>/kmp`` and
    ``<frame>/via/length_scale_<l>`` with the new end point ``<frame>/via/end``.
    """
    import rerun as rr

    p = check_writable(path, overwrite)
    frame = learned.skill.frame
    with rerun_recording(p, "tidybot_learning", root="base", overwrite=overwrite) as rec:
        for d in demos_base:
            rec.log(f"base/demos/{d.name or 'demo'}", rr.LineStrips3D([d.positions]), static=True)
        for d in learned.aligned:
            rec.log(f"{frame}/demos/{d.name or 'demo'}", rr.LineStrips3D([d.positions]), static=True)
        db = learned.skill.database
        rec.log(f"{frame}/gmr", rr.LineStrips3D([db.mean[:, :3]], colors=[[0, 0, 0]]), static=True)
        p_kmp, _, _ = learned.skill.kmp.predict(np.linspace(0.0, 1.0, 200))
        rec.log(f"{frame}/kmp", rr.LineStrips3D([p_kmp], colors=[[255, 127, 14]], radii=0.002), static=True)
        _, end, adapted, _ = via_adaptations(learned)
        for ls, traj in zip(VIA_LENGTH_SCALES, adapted):
            rec.log(f"{frame}/via/length_scale_{ls:g}", rr.LineStrips3D([traj]), static=True)
        rec.log(f"{frame}/via/end", rr.Points3D([end], radii=0.005), static=True)
    return p
