"""A learned skill: demonstrations in, adaptable base-frame pose trajectories out.

Pipeline (:func:`learn`), thesis sections 3.1.2-3.2:

1. project every demonstration into the skill frame (``T_object_tcp =
   inverse(T_base_object) T_base_tcp``; frame ``"base"`` keeps the base frame);
2. make quaternion signs continuous and agree with ``q_ref``, the mean
   orientation of all samples (:mod:`learning.signs`);
3. align all demonstrations to the first with manifold DTW and resample them
   on one time base of ``n_samples`` points; time becomes the phase
   ``s = (t - t_0) / (t_end - t_0)`` in [0, 1];
4. fit a GMM on ``[s, p, log(conj(q_ref) q)]`` and regress it at
   ``n_database`` phases: the reference database (6 outputs);
5. the skill keeps the database, ``q_ref`` (the auxiliary quaternion of
   :class:`~learning.pose_kmp.PoseKMP`), the KMP hyper-parameters, the frame name
   and the mean demonstration duration.

:meth:`Skill.plan` adds start/end via points (base-frame poses, re-expressed in
the skill frame), runs the pose KMP and maps the result back into the base frame.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from common.types import FloatArray
from geometry.quaternions import check_quaternions, log_at
from geometry.transforms import invert_transform, pose_from_transform
from learning.database import DEFAULT_VIA_VARIANCE, ReferenceDatabase
from learning.demonstrations import Demonstration, transform_from_pose_like
from learning.dtw import dtw_align
from learning.errors import LearningError
from learning.frames import covariance_to_base, demonstration_in_frame, to_base
from learning.gmm import GMM
from learning.kmp import check_hyperparameters
from learning.pose_kmp import PoseKMP, poses_from_features
from learning.signs import align_signs, sign_reference


@dataclass(frozen=True)
class SkillConfig:
    """Hyper-parameters of :func:`learn` (defaults follow the thesis where it gives one)."""

    frame: str = "object"  # skill frame: a frame name from the demonstrations' metadata, or "base"
    w_rot: float = 0.1  # DTW weight of the squared geodesic angle, m^2 / rad^2 (1 rad counts as 0.32 m)
    window: float | None = None  # DTW Sakoe-Chiba band half-width in samples; None: no band
    n_samples: int = 200  # samples per demonstration after DTW resampling
    n_components: int = 10  # GMM components C (thesis: 10)
    tol: float = 1e-4  # EM stops when the mean log-likelihood gains less (thesis: 1e-4)
    max_iter: int = 3000  # most EM iterations (thesis: 3000)
    reg_covar: float = 1e-6  # added to GMM covariance diagonals (phase^2, m^2, rad^2)
    init: str = "kmeans"  # GMM initialisation: "kmeans" or "time"
    random_state: int = 0  # k-means seed
    n_database: int = 100  # GMR query phases linspace(0, 1, n_database) (thesis: 100)
    length_scale: float = 0.1  # KMP kernel length scale in phase units (thesis Fig. 4.3b: 0.1)
    lambda_mean: float = 1.0  # KMP mean regularisation lambda
    lambda_cov: float = 1.0  # KMP covariance regularisation lambda_c
    via_variance: float = DEFAULT_VIA_VARIANCE  # via-point covariance * I, m^2 and rad^2


class Plan(NamedTuple):
    """A planned pose trajectory in the robot base frame."""

    t: FloatArray  # (n,) s from the start
    positions: FloatArray  # (n, 3) m, TCP in the base frame
    quaternions: FloatArray  # (n, 4) unit, scalar-first, TCP orientation in the base frame
    # (n, 6, 6) over [p (m), d (rad)] in base-frame axes, d the rotation vector with
    # q = exp(d) * q_base_object * q_ref (learning.frames.covariance_to_base)
    covariances: FloatArray


@dataclass(frozen=True, eq=False)
class Skill:
    """A learned local trajectory (what a skill file stores).

    Attributes
    ----------
    database : ReferenceDatabase
        Phases (N,) in [0, 1], means (N, 6) ``[p (m), u (rad)]`` and covariances
        (N, 6, 6) in the skill frame, ``u = log(conj(q_ref) q)``.
    q_ref : ndarray, shape (4,)
        Reference / auxiliary quaternion in the skill frame.
    frame : str
        The skill frame's name (``"object"``, ``"place"``, ... or ``"base"``).
    duration : float
        Mean duration of the demonstrations, s (phase 1 = ``duration``).
    length_scale, lambda_mean, lambda_cov, via_variance : float
        KMP hyper-parameters.
    gmm_weights, gmm_means, gmm_covariances : ndarray, shapes (C,), (C, 7), (C, 7, 7)
        The GMM the database came from, over ``[s, p, u]`` (kept for plots and inspection).
    """

    database: ReferenceDatabase
    q_ref: FloatArray
    frame: str
    duration: float
    length_scale: float = 0.1
    lambda_mean: float = 1.0
    lambda_cov: float = 1.0
    via_variance: float = DEFAULT_VIA_VARIANCE
    gmm_weights: FloatArray = dataclasses.field(default_factory=lambda: np.zeros(0))
    gmm_means: FloatArray = dataclasses.field(default_factory=lambda: np.zeros((0, 7)))
    gmm_covariances: FloatArray = dataclasses.field(default_factory=lambda: np.zeros((0, 7, 7)))

    def __post_init__(self) -> None:
        if self.database.dim != 6:
            raise ValueError(f"Skill: database must have 6 outputs [p, u], got {self.database.dim}")
        if not (np.isfinite(self.duration) and self.duration > 0):
            raise ValueError(f"Skill: duration must be positive, got {self.duration}")
        check_hyperparameters(self.length_scale, self.lambda_mean, self.lambda_cov)
        if not (np.isfinite(self.via_variance) and self.via_variance >= 0):
            raise ValueError(f"Skill: via_variance must be finite and >= 0, got {self.via_variance}")
        object.__setattr__(self, "q_ref", check_quaternions(self.q_ref, "Skill: q_ref").reshape(4))

    @functools.cached_property
    def kmp(self) -> PoseKMP:
        """The pose KMP of the database (fitted once, then cached)."""
        return PoseKMP(self.length_scale, self.lambda_mean, self.lambda_cov, self.via_variance).fit(
            self.database, self.q_ref
        )

    def plan(
        self,
        T_base_object: ArrayLike,
        start_pose: ArrayLike | None = None,
        end_pose: ArrayLike | None = None,
        n: int = 100,
        via_poses: Sequence[tuple[float, ArrayLike]] = (),
        covariances: bool = True,
    ) -> Plan:
        """Plan the skill for an object pose, optionally from a start pose, through via poses, to an end pose.

        Parameters
        ----------
        T_base_object : array-like, shape (4, 4) or (7,)
            Pose of the skill frame in the base frame (``x y z qw qx qy qz`` or a
            transform); ignored (identity) for a ``"base"`` skill.
        start_pose, end_pose : array-like, shape (4, 4) or (7,), optional
            TCP poses ``T_base_tcp`` at phase 0 and 1, added as via points.
        n : int
            Number of samples, evenly spaced in phase over [0, 1].
        via_poses : sequence of (phase, pose)
            More TCP poses ``T_base_tcp`` ((4, 4) or (7,)) the plan must pass, at phases in [0, 1].
        covariances : bool
            False skips the covariance prediction (most of the cost); ``covariances`` is then (0, 6, 6).

        Returns
        -------
        Plan
            ``t`` (n,) s, positions (n, 3) m, quaternions (n, 4), covariances
            (n, 6, 6), all in the base frame.
        """
        if int(n) < 2:
            raise ValueError(f"plan: n must be at least 2, got {n}")
        T_bo = np.eye(4) if self.frame == "base" else transform_from_pose_like(T_base_object, "T_base_object")
        T_ob = invert_transform(T_bo)
        vias = []
        wanted = [(0.0, start_pose, "start_pose"), *((s, v, f"via_poses[{i}]") for i, (s, v) in enumerate(via_poses))]
        for s, pose, label in (*wanted, (1.0, end_pose, "end_pose")):
            if pose is None:
                continue
            if not 0.0 <= float(s) <= 1.0:
                raise ValueError(f"plan: {label} has phase {s}, expected a phase in [0, 1]")
            p, q = pose_from_transform(T_ob @ transform_from_pose_like(pose, label))
            vias.append((float(s), p, q))
        kmp = self.kmp.with_via_points(vias) if vias else self.kmp
        phase = np.linspace(0.0, 1.0, int(n), dtype=np.float64)
        if not covariances:
            p, q = poses_from_features(kmp.kmp_.predict_mean(phase), kmp.q_aux_)
            return Plan(phase * float(self.duration), *to_base(p, q, T_bo), np.zeros((0, 6, 6)))
        p, q, cov = kmp.predict(phase)
        p_b, q_b = to_base(p, q, T_bo)
        return Plan(phase * float(self.duration), p_b, q_b, covariance_to_base(cov, T_bo, self.q_ref))


@dataclass(frozen=True, eq=False)
class Learned:
    """Every stage of :func:`learn`, for plots and inspection."""

    local: list[Demonstration]  # in the skill frame, signs aligned, before DTW
    aligned: list[Demonstration]  # after DTW, on the common time base
    data: FloatArray  # (H n_samples, 7) GMM training data [s, p, u]
    gmm: GMM
    skill: Skill


def check_demonstrations(demos: Sequence[Demonstration], config: SkillConfig) -> None:
    """Raise LearningError (a ValueError) if the set is empty or a demonstration is too short for the GMM."""
    if len(demos) == 0:
        raise LearningError("learn: needs at least one demonstration, got none")
    for d in demos:
        if not isinstance(d, Demonstration):
            raise ValueError(f"learn: expected Demonstration objects, got {type(d).__name__}")
        if len(d) < config.n_components:
            raise LearningError(
                f"{d.name or 'demonstration'}: {len(d)} samples are too few for {config.n_components} GMM "
                "components (each needs samples from every demonstration); use fewer components"
            )
        if d.duration <= 0:
            raise LearningError(f"{d.name or 'demonstration'}: zero duration")


def learn(demos: Sequence[Demonstration], config: SkillConfig = SkillConfig()) -> Learned:
    """Learn a skill from demonstrations recorded in the base frame (see the module docstring)."""
    check_demonstrations(demos, config)
    local = [demonstration_in_frame(d, config.frame) for d in demos]
    q_ref = sign_reference([d.quaternions for d in local])
    signed = align_signs([d.quaternions for d in local], q_ref)
    local = [Demonstration(d.t, d.positions, q, d.frames, d.rate_hz, d.name, d.frame) for d, q in zip(local, signed)]
    aligned = dtw_align(local, 0, w_rot=config.w_rot, window=config.window, n_samples=config.n_samples)
    t = aligned[0].t
    phase = (t - t[0]) / (t[-1] - t[0])
    data = np.concatenate(
        [np.column_stack([phase, d.positions, log_at(q_ref, d.quaternions)]) for d in aligned], axis=0
    )
    gmm = GMM(config.n_components, config.tol, config.max_iter, config.reg_covar, config.init, config.random_state)
    gmm.fit(data)
    db = gmm.regress(np.linspace(0.0, 1.0, config.n_database))
    skill = Skill(
        db,
        q_ref,
        config.frame,
        float(np.mean([d.duration for d in demos])),
        config.length_scale,
        config.lambda_mean,
        config.lambda_cov,
        config.via_variance,
        gmm.weights_,
        gmm.means_,
        gmm.covariances_,
    )
    return Learned(local, aligned, data, gmm, skill)


def fit_skill(demos: Sequence[Demonstration], config: SkillConfig = SkillConfig()) -> Skill:
    """Learn a skill and return only the :class:`Skill` (see :func:`learn`)."""
    return learn(demos, config).skill
