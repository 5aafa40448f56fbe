"""Joint bundle adjustment of the camera and the hand-eye chain over every corner, robust to bad corners.

The model
---------
Corner k of view i is detected at

    u_ik = project(K, dist, T_camera_board_i p_k) + e_ik,    T_camera_board_i = X^-1 T_base_gripper_i Y,

with X = T_base_camera, Y = T_gripper_board, p_k the corner on the board and
e_ik the detector's error.  One least-squares problem over all corners of all
views estimates X, Y, fx, fy, cx, cy and the distortion coefficients together.
Every board pose is in it, but through the robot: the robot reports its TCP
poses (in the simulated workcell exactly), so a board pose has no freedom of
its own.  Freeing the board poses, as ``cv2.calibrateCamera`` must, would
throw the robot's information away (and leave X and Y undetermined); with
independent Gaussian corner errors of one size, the least-squares answer of
this problem is the maximum-likelihood estimate of all unknowns at once.
Updates are on the right, ``X = X0 exp(dx)``, ``Y = Y0 exp(dy)``, as in
:mod:`calibration.refine`, and the focal lengths relative, ``fx = fx0 (1 + a)``.

Robust corners
--------------
1. A first pass over every corner with a Huber loss (``f_scale_px``) from the
   closed-form start: a few gross outliers cannot drag it far.
2. The corner noise sigma (per coordinate) is estimated from the residuals
   robustly, ``1.4826 * median |r|``; a corner is left out when its residual
   exceeds ``reject_sigma * sigma`` (4.5 sigma: a Gaussian corner goes past it
   with probability exp(-4.5^2 / 2) = 4e-5) and ``reject_min_px``, a view
   when it keeps fewer than ``min_view_fraction`` of its corners (a wrong
   detection rather than a few bad corners).
3. Plain least squares on the kept corners, the maximum-likelihood estimate
   for Gaussian errors; 2 and 3 repeat until the kept set no longer changes.
   A rejection that would leave out more than half of the corners is refused
   (then the model, not the corners, is wrong).

The distortion model
--------------------
Each distortion coefficient that the data do not need costs accuracy: on the
simulated captures (a lens without distortion) estimating k1 k2 p1 p2 doubles
the rotation error of T_base_camera, because the coefficients trade against
the principal point and the focal lengths.  With ``distortion="auto"`` the
nested OpenCV models ``none`` < ``k1k2`` < ``k1k2p1p2`` < ``k1k2p1p2k3`` up
to the larger of ``k1k2p1p2`` and the model of the given ``dist`` are fitted
to the same kept corners, and the one with the lowest Bayesian information
criterion ``cost / sigma^2 + (number of unknowns) * ln(number of residuals)``
(sigma^2 from the largest model) is kept.  A coefficient is therefore kept
whenever the reprojection improvement it brings stands out of the noise
(ln(2000) = 7.6 units of chi^2 per coefficient at 20 views); a lens whose
distortion moves corners by a tenth of the noise over the whole image keeps
it.  A named model (a key of :data:`DISTORTION_TERMS`) is fitted as it is;
the coefficients outside it are zero.  Coefficients after k3 are held as given.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.optimize import OptimizeResult, least_squares

from calibration.errors import CalibrationError
from calibration.refine import RefineResult, covariance_sigmas, perturb, project_views, updated_intrinsics
from common.types import BoolArray, FloatArray
from geometry.quaternions import angle_between, quaternion_from_matrix

DISTORTION_TERMS: dict[str, tuple[int, ...]] = {
    "none": (),
    "k1k2": (0, 1),
    "k1k2p1p2": (0, 1, 2, 3),
    "k1k2p1p2k3": (0, 1, 2, 3, 4),
}
"""Indices into OpenCV's ``k1 k2 p1 p2 k3`` estimated by each model (the keys of ``intrinsics.DISTORTION_MODELS``)."""
MAD_TO_SIGMA = 1.4826
"""median |r| of a zero-mean Gaussian times this = its sigma."""


@dataclass(frozen=True)
class BundleConfig:
    """Settings of the joint bundle adjustment."""

    intrinsics: bool = True  # estimate fx, fy, cx, cy and distortion too; False: K and dist held (X, Y only)
    distortion: str = "auto"  # "auto" (information criterion, see the module docstring) or a DISTORTION_TERMS key
    loss: str = "huber"  # loss of the first pass over every corner (scipy.optimize.least_squares)
    f_scale_px: float = 1.0  # its scale: residuals beyond this many pixels are down-weighted
    reject_sigma: float = 4.5  # leave out corners beyond this many noise sigmas; 0 = keep every corner (one pass)
    reject_min_px: float = 0.1  # ... and beyond this many pixels
    min_view_fraction: float = 0.5  # leave out a view that keeps fewer of its corners than this
    max_rounds: int = 5  # rejection rounds at most
    max_nfev: int = 400  # evaluation budget of each least-squares solve


@dataclass
class BundleResult(RefineResult):
    """:class:`RefineResult` (rms over the kept corners) plus what the robust fit and the model choice did."""

    distortion: str = ""  # the distortion model fitted ("held" when the intrinsics were not estimated)
    noise_px: float = float("nan")  # corner noise sigma per coordinate from the kept residuals, px
    rms_all: float = float("nan")  # final RMS over every corner, kept or not, px
    inliers: BoolArray = field(default_factory=lambda: np.zeros((0, 0), dtype=bool))  # (n, m) corners kept
    dropped_views: list[int] = field(default_factory=list)  # views left out whole
    bic: dict[str, float] = field(default_factory=dict)  # information criterion per candidate distortion model
    rounds: int = 0  # least-squares solves of the rejection loop

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready summary: :meth:`RefineResult.as_dict` and the robust-fit fields."""
        n_rej = (~self.inliers).sum(axis=1)
        return {
            **super().as_dict(),
            "method": "bundle adjustment of K, dist, T_base_camera, T_gripper_board over every corner",
            "distortion": self.distortion,
            "noise_px": float(self.noise_px),
            "rms_all": float(self.rms_all),
            "corners_used": int(self.inliers.sum()),
            "corners_total": int(self.inliers.size),
            "corners_rejected_per_view": [int(k) for k in n_rej],
            "dropped_views": list(self.dropped_views),
            "bic": {k: float(v) for k, v in self.bic.items()},
            "rounds": int(self.rounds),
        }


def distortion_model_of(dist: FloatArray) -> str:
    """The smallest :data:`DISTORTION_TERMS` model whose coefficients cover the non-zero ones of ``dist[:5]``."""
    d = np.zeros(5)
    flat = np.asarray(dist, dtype=np.float64).ravel()[:5]
    d[: flat.size] = flat
    for name, terms in DISTORTION_TERMS.items():
        if not np.any(np.delete(d, terms)):
            return name
    raise AssertionError("unreachable: k1k2p1p2k3 covers every coefficient")


def candidate_models(dist: FloatArray, distortion: str) -> list[str]:
    """The distortion models to fit, smallest first (the last one is the largest)."""
    names = list(DISTORTION_TERMS)
    if distortion != "auto":
        if distortion not in DISTORTION_TERMS:
            raise CalibrationError(f"distortion: expected auto or one of {names}, got {distortion!r}")
        return [distortion]
    largest = max(names.index(distortion_model_of(dist)), names.index("k1k2p1p2"))
    return names[: largest + 1]


def _inlier_mask(r: FloatArray, sigma: float, config: BundleConfig) -> BoolArray:
    limit = max(config.reject_sigma * sigma, config.reject_min_px)
    keep = np.linalg.norm(r, axis=-1) <= limit
    keep[keep.mean(axis=1) < config.min_view_fraction] = False
    return np.asarray(keep)


@dataclass(frozen=True)
class _Problem:
    """The least-squares problem of :func:`bundle_adjust`: data, starting point and settings.

    ``x`` is ``(dx (6), dy (6))`` for X and Y, then with a distortion model
    ``(a_x, a_y, d_cx, d_cy)`` and the model's coefficient changes (see the module docstring).
    """

    g: FloatArray  # (n, 4, 4) T_base_gripper
    obs: FloatArray  # (n, m, 2) detected corners, px
    P: FloatArray  # (m, 3) board corners, m
    K0: FloatArray  # (3, 3) starting intrinsics
    d_in: FloatArray  # (>= 5,) starting distortion
    X0: FloatArray  # (4, 4) starting T_base_camera
    Y0: FloatArray  # (4, 4) starting T_gripper_board
    config: BundleConfig

    def camera(self, x: FloatArray, model: str | None) -> tuple[FloatArray, FloatArray]:
        """K (3, 3) and distortion at ``x``; the starting ones when ``model`` is None (intrinsics held)."""
        if model is None:
            return self.K0, self.d_in
        Kd = updated_intrinsics(self.K0, x[12:16])
        dd = self.d_in.copy()
        dd[:5] = 0.0
        terms = list(DISTORTION_TERMS[model])
        dd[terms] = self.d_in[terms] + x[16:]
        return Kd, dd

    def residuals(self, x: FloatArray, model: str | None) -> FloatArray:
        """Reprojection residuals (n, m, 2) of every corner, px."""
        Kd, dd = self.camera(x, model)
        X, Y = perturb(self.X0, x[:6]), perturb(self.Y0, x[6:12])
        return project_views(X, Y, self.g, self.P, Kd, dd) - self.obs

    def solve(self, x0: FloatArray, model: str | None, mask: BoolArray, loss: str) -> OptimizeResult:
        """``least_squares`` over the corners in ``mask`` (n, m) from ``x0``."""
        fun: Callable[[FloatArray], FloatArray] = lambda x: self.residuals(x, model)[mask].ravel()  # noqa: E731
        cfg = self.config
        return least_squares(
            fun,
            x0,
            loss=loss,
            f_scale=cfg.f_scale_px,
            x_scale="jac",
            ftol=1e-12,
            xtol=1e-12,
            gtol=1e-12,
            max_nfev=cfg.max_nfev,
        )


def _reject(pb: _Problem, sol: OptimizeResult, model: str | None) -> tuple[OptimizeResult, BoolArray, int, str]:
    """Steps 2-3 of the module docstring: leave out corners past ``reject_sigma`` and refit, until stable.

    Returns the last fit, the kept corners (n, m), the number of fits and a note for the message.
    """
    cfg = pb.config
    mask: BoolArray = np.ones(pb.obs.shape[:2], dtype=bool)
    rounds, note = 1, ""
    if cfg.reject_sigma <= 0:
        return sol, mask, rounds, note
    for _ in range(cfg.max_rounds):
        r = pb.residuals(sol.x, model)
        sigma = MAD_TO_SIGMA * float(np.median(np.abs(r[mask])))
        new = _inlier_mask(r, sigma, cfg)
        if new.sum() < 0.5 * new.size:
            note = f"; rejection refused: it would leave {int(new.sum())} of {new.size} corners"
            new = mask
        if rounds > 1 and np.array_equal(new, mask):
            break
        mask = new
        sol, rounds = pb.solve(sol.x, model, mask, "linear"), rounds + 1
    return sol, mask, rounds, note


def _choose_model(
    pb: _Problem, models: list[str], sol: OptimizeResult, mask: BoolArray
) -> tuple[str, OptimizeResult, dict[str, float]]:
    """The distortion model of lowest BIC, its fit, and every candidate's BIC (the largest was fitted as ``sol``)."""
    # every candidate on the same corners with the same loss as the last fit; 2 * cost = chi^2 for plain LSQ
    loss = "linear" if pb.config.reject_sigma > 0 else pb.config.loss
    n_res = 2 * int(mask.sum())
    s2 = max(2.0 * float(sol.cost) / max(1, n_res - sol.x.size), 1e-300)
    fits: dict[str, OptimizeResult] = {models[-1]: sol}
    for name in models[:-1]:
        keep = np.r_[np.arange(16), 16 + np.arange(len(DISTORTION_TERMS[name]))]
        fits[name] = pb.solve(sol.x[keep], name, mask, loss)
    bic = {name: 2.0 * float(fits[name].cost) / s2 + fits[name].x.size * np.log(n_res) for name in models}
    model = min(models, key=lambda k: bic[k])  # ties: the smaller model (listed first)
    return model, fits[model], bic


def bundle_adjust(
    T_base_gripper: FloatArray,
    corners: FloatArray,
    object_points: FloatArray,
    K: FloatArray,
    dist: FloatArray,
    T_base_camera: FloatArray,
    T_gripper_board: FloatArray,
    config: BundleConfig = BundleConfig(),
) -> BundleResult:
    """Estimate X, Y and (optionally) the intrinsics on every corner; see the module docstring.

    Parameters
    ----------
    T_base_gripper : ndarray, shape (n, 4, 4)
        Robot poses.
    corners : ndarray, shape (n, m, 2)
        Detected corners per view, pixels, in the order of ``object_points``.
    object_points : ndarray, shape (m, 3)
        Board corners in the board frame, m.
    K : ndarray, shape (3, 3); dist : ndarray, shape (k,)
        Starting intrinsics and OpenCV distortion (held when ``config.intrinsics`` is False).
    T_base_camera, T_gripper_board : ndarray, shape (4, 4)
        Starting point (the chosen closed-form method).
    """
    flat = np.asarray(dist, dtype=np.float64).ravel()
    d_in = np.zeros(max(5, flat.size))
    d_in[: flat.size] = flat
    pb = _Problem(
        np.asarray(T_base_gripper, dtype=np.float64),
        np.asarray(corners, dtype=np.float64),
        np.asarray(object_points, dtype=np.float64),
        np.asarray(K, dtype=np.float64),
        d_in,
        np.asarray(T_base_camera, dtype=np.float64),
        np.asarray(T_gripper_board, dtype=np.float64),
        config,
    )
    models = candidate_models(d_in, config.distortion) if config.intrinsics else []
    model = models[-1] if models else None
    x0 = np.zeros(12 + (4 + len(DISTORTION_TERMS[model]) if model else 0))
    r_start = pb.residuals(x0, model)
    first = pb.solve(x0, model, np.ones(pb.obs.shape[:2], dtype=bool), config.loss)
    sol, mask, rounds, note = _reject(pb, first, model)
    bic: dict[str, float] = {}
    if len(models) > 1:
        model, sol, bic = _choose_model(pb, models, sol, mask)
    return _result(pb, sol, model, mask, r_start, rounds, note, bic)


def _result(
    pb: _Problem,
    sol: OptimizeResult,
    model: str | None,
    mask: BoolArray,
    r_start: FloatArray,
    rounds: int,
    note: str,
    bic: dict[str, float],
) -> BundleResult:
    """The :class:`BundleResult` of the final fit: poses, intrinsics, residual statistics, kept corners."""
    x = sol.x
    r = pb.residuals(x, model)
    rk = r[mask]
    dof = max(1, rk.size - x.size)
    # per view over its kept corners (over all of them for a view left out whole)
    sq = np.sum(r**2, axis=-1)
    any_kept = np.asarray(mask.any(axis=1))
    kept = np.where(any_kept[:, None], mask, True)
    per_view = np.sqrt(np.sum(sq * kept, axis=1) / np.sum(kept, axis=1))
    sig_r, sig_t = covariance_sigmas(sol.jac, sol.fun)
    K1, d1 = pb.camera(x, model)
    return BundleResult(
        perturb(pb.X0, x[:6]),
        perturb(pb.Y0, x[6:12]),
        float(np.sqrt(np.mean(np.sum(r_start[mask] ** 2, axis=-1)))),
        float(np.sqrt(np.mean(np.sum(rk**2, axis=-1)))),
        per_view,
        sig_r,
        sig_t,
        "px",
        bool(sol.success),
        str(sol.message) + note,
        K1.copy(),
        d1.copy(),
        distortion=model or "held",
        noise_px=float(np.sqrt(np.sum(rk**2) / dof)),
        rms_all=float(np.sqrt(np.mean(np.sum(r**2, axis=-1)))),
        inliers=mask,
        dropped_views=[int(i) for i in np.flatnonzero(~any_kept)],
        bic=bic,
        rounds=rounds,
    )


# ------------------------------------------------------------ noise floor
@dataclass
class NoiseFloor:
    """Errors of the ideal estimator over noise draws: what no solver can beat at this corner noise."""

    rotation_deg: FloatArray  # (draws,) T_base_camera rotation error per draw
    translation_mm: FloatArray  # (draws,)
    noise_px: float
    distortion: str  # the distortion model estimated ("held": K and dist known)

    @property
    def median(self) -> tuple[float, float]:
        """Median (rotation deg, translation mm) over the draws."""
        return float(np.median(self.rotation_deg)), float(np.median(self.translation_mm))


def corner_noise(corners: FloatArray, true_corners: FloatArray) -> float:
    """Corner error sigma per coordinate, px: the RMS of detections against the true projections (bias included)."""
    return float(np.sqrt(np.mean((np.asarray(corners) - np.asarray(true_corners)) ** 2)))


def noise_floor(
    T_base_gripper: FloatArray,
    object_points: FloatArray,
    K: FloatArray,
    dist: FloatArray,
    T_base_camera: FloatArray,
    T_gripper_board: FloatArray,
    noise_px: float,
    draws: int = 50,
    seed: int = 0,
    distortion: str | None = "k1k2p1p2",
) -> NoiseFloor:
    """Monte Carlo floor of the T_base_camera error for these views at this corner noise.

    The true corners of every view are projected from the truth (``K``,
    ``dist``, X = ``T_base_camera``, Y = ``T_gripper_board`` and the robot
    poses), independent Gaussian noise of ``noise_px`` per coordinate is
    added, and the ideal estimator solves each draw: the plain least-squares
    bundle adjustment (the maximum-likelihood estimate for this noise), started
    at the truth so that it meets no local minimum and no bad start, with no
    outlier to reject.  It estimates X, Y, fx, fy, cx, cy and the coefficients
    of ``distortion`` (None: X and Y only, the intrinsics known).  Its error
    is what the noise alone costs: a pipeline whose error is near the median
    floor has nothing left to gain from a better solver, only from more or
    better views, less corner noise, or fewer unknowns.
    """
    g = np.asarray(T_base_gripper, dtype=np.float64)
    P = np.asarray(object_points, dtype=np.float64)
    X, Y = np.asarray(T_base_camera, dtype=np.float64), np.asarray(T_gripper_board, dtype=np.float64)
    truth = project_views(X, Y, g, P, K, dist)
    rng = np.random.default_rng(seed)
    config = BundleConfig(
        intrinsics=distortion is not None, distortion=distortion or "auto", loss="linear", reject_sigma=0.0
    )
    q_true = quaternion_from_matrix(X[:3, :3])
    rot, trans = [], []
    for _ in range(draws):
        r = bundle_adjust(g, truth + rng.normal(0.0, noise_px, truth.shape), P, K, dist, X, Y, config)
        rot.append(float(np.degrees(angle_between(quaternion_from_matrix(r.T_base_camera[:3, :3]), q_true))))
        trans.append(1000.0 * float(np.linalg.norm(r.T_base_camera[:3, 3] - X[:3, 3])))
    return NoiseFloor(np.array(rot), np.array(trans), float(noise_px), distortion or "held")
