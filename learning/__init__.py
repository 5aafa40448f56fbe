"""learning: the bundled imitation learner, from recorded demonstrations to adaptable pose trajectories.

Method (thesis sections 3.1.2-3.2, with its errata fixed): demonstrations of TCP
poses are projected into an object frame, given consistent quaternion signs,
aligned in time by dynamic time warping on R^3 x SO(3), modelled by a Gaussian
mixture over ``[t, p, log_qref(q)]``, regressed (GMR) into a reference database,
and reproduced and adapted (via points) by kernelized movement primitives for
positions and orientations.

Notation
--------
- ``t`` time in s; ``s`` phase in [0, 1] (``s = (t - t_0) / (t_end - t_0)``), the
  input of a learned skill.
- ``p`` (3,) TCP position in m; ``q`` (4,) unit quaternion, scalar-first ``(w, x, y, z)``.
- ``T_base_tcp`` the recorded TCP pose, ``T_base_object`` an object pose (4, 4);
  local demonstrations are ``T_object_tcp = inverse(T_base_object) @ T_base_tcp``.
- ``q_ref`` the sign / tangent-space reference quaternion taken from the data;
  ``u = log(conj(q_ref) * q)`` (3,) rotation vector in rad, ``q = q_ref * exp(u)``.
- ``xi = [p, u]`` (6,) the pose features that GMM, GMR and KMP see.
- ``D = {t_n, mu_n, Sigma_n}`` the reference database (:class:`ReferenceDatabase`).
- KMP: ``k(t, t') = exp(-(t - t')^2 / (2 l^2))``, ``l`` the length scale;
  ``lambda_mean``, ``lambda_cov`` the regularisations; ``N`` the database size.

Public API
----------
``from learning import GMM, ReferenceDatabase, KMP, PoseKMP, dtw_align``::

    gmm = GMM(n_components=10, tol=1e-4, max_iter=3000, reg_covar=1e-6, init="kmeans", random_state=0).fit(X)
    db = gmm.regress(t_query)                   # X (n, 1 + d), column 0 is time -> ReferenceDatabase
    kmp = KMP(length_scale=0.1, lambda_mean=1.0, lambda_cov=1.0, derivatives=False).fit(db)
    mean, cov = kmp.with_via_points([(t, mean, cov), ...]).predict(t_star)      # (M, d), (M, d, d)
    aligned = dtw_align(demos, reference=0, w_rot=1.0, window=None, n_samples=None)  # list of Demonstration
    pose_kmp = PoseKMP(length_scale=0.1).fit(db6, q_aux)  # db6 means [p, u]
    positions, quaternions, covariances = pose_kmp.with_via_points([(t, p, q), ...]).predict(t_star)

and for whole skills (:mod:`learning.skill`, :mod:`learning.skill_file`)::

    skill = fit_skill(demos, SkillConfig(frame="object"))
    t, positions, quaternions, covariances = skill.plan(T_base_object, start_pose, end_pose, n=100)
    save_skill("skill.npz", skill); skill = load_skill("skill.npz")

Files
-----
- Demonstrations (:mod:`learning.demonstrations`): per demonstration a
  ``<stem>.csv`` (header ``t,x,y,z,qw,qx,qy,qz``; s, m, scalar-first quaternion
  of ``T_base_tcp``) and a ``<stem>.json`` (``{"format": "tidybot-demonstration",
  "version": 1, "base_frame": "base", "tcp_frame": "tcp", "rate_hz": 500.0 or null,
  "frames": {"object": {"position": [x, y, z], "quaternion": [w, x, y, z]}, ...}}``,
  each frame ``T_base_<name>``).  ``numpy.loadtxt(csv, delimiter=",", skiprows=1)``
  and ``json.load`` read them.  Repeated timestamps are dropped on reading
  (first sample kept); decreasing ones are an error.
- Skill files (:mod:`learning.skill_file`): one ``.npz`` of plain arrays with a
  format name and version, read with ``allow_pickle=False``.
- CLI (:mod:`learning.cli`): ``python -m learning fit | predict | plot``.

Modules
-------
demonstrations  the Demonstration record, validation, CSV + JSON files
frames          local-frame projection and back, pose covariances into the base frame
signs           quaternion sign continuity and agreement with a data reference
dtw             manifold DTW (anti-diagonal wavefront, or rows in a band), alignment, resampling
gmm             GMM (k-means / time-bin init, log-sum-exp EM) and GMR
database        ReferenceDatabase and via-point insertion
kmp             KMP with Cholesky solves, optional derivative kernel blocks
pose_kmp        PoseKMP: positions and orientations through a tangent space
skill           the pipeline, Skill.plan in the base frame
skill_file      skill model files without pickle
plots           the thesis figures (PNG) and a rerun recording
errors          LearningError, the bad-input error (a common.errors.InputError)
cli             the command line

This package owns the learning maths and its file formats.  Quaternion and
transform maths come from :mod:`geometry` (never re-derived here); it imports no
simulator, renderer or deep-learning library and never reads files from the
model code (only ``demonstrations``, ``skill_file`` and the CLI do I/O).
"""

from learning.database import ReferenceDatabase
from learning.demonstrations import Demonstration, read_demonstrations
from learning.dtw import dtw_align
from learning.gmm import GMM
from learning.kmp import KMP
from learning.pose_kmp import PoseKMP
from learning.skill import Plan, Skill, SkillConfig, fit_skill
from learning.skill_file import load_skill, save_skill

__all__ = [
    "GMM",
    "KMP",
    "Demonstration",
    "Plan",
    "PoseKMP",
    "ReferenceDatabase",
    "Skill",
    "SkillConfig",
    "dtw_align",
    "fit_skill",
    "load_skill",
    "read_demonstrations",
    "save_skill",
]
