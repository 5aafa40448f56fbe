"""Configuration: one small frozen dataclass per component, with commented defaults."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class SupportConfig:
    """How the known (or fitted) support surfaces are removed from a detection's points."""

    table: str = "known"  # known: table z = TABLE_TOP_Z, rails from sim.workcell; ransac: table fitted per image
    margin: float = 0.0025  # points closer than this to a support surface belong to it, m
    rail_grow: float = 0.004  # rail footprints grown by this much (their side faces), m
    max_height: float = 0.05  # points higher than this above the support are not a clamp, m
    ransac_points: int = 20000  # RANSAC sees an even subset of this many of the image's depth points
    ransac_iterations: int = 300  # plane hypotheses per RANSAC fit
    ransac_threshold: float = 0.003  # inlier distance of a plane, m
    ransac_max_tilt_deg: float = 5.0  # a support plane is near-horizontal: normal within this of base +z, degrees
    ransac_min_inliers: int = 500  # a table plane has at least this many inliers
    seed: int = 0  # RANSAC random generator seed


@dataclass(frozen=True)
class ClusterConfig:
    """Which of the remaining points in a box belong to the clamp."""

    neighbour_px: int = 2  # pixels at most this far apart (Chebyshev) are neighbours ...
    jump: float = 0.01  # ... and one surface when their depths differ by less than this, m
    box_pad_px: float = 2.0  # box grown by this many pixels on every side (detector boxes cut edges)
    min_points: int = 12  # fewer object points: the detection is skipped
    max_points: int = 1500  # more object points are thinned to this many, evenly


@dataclass(frozen=True)
class FitConfig:
    """Resting-pose hypotheses, the near-surface correction and ICP against the clamp mesh."""

    icp: bool = True  # refine every hypothesis by ICP against the clamp mesh (False: centre + PCA only)
    trust_category: bool = True  # on rail -> upright in a hole, off rail -> on the table; False: try every pose
    resting_poses: tuple[str, ...] = ()  # only these resting poses, whatever the category (a clamp fitted before)
    min_stable_probability: float = 0.02  # resting poses of the clamp less likely than this are not tried
    yaw_offsets: int = 8  # yaw candidates per resting pose: PCA axis + k * 2 pi / yaw_offsets
    coarse_keep: int = 8  # best-scoring starts that get a few ICP iterations ...
    per_pose: int = 1  # ... and the best this many of every resting pose
    coarse_iterations: int = 8  # ... that many
    keep: int = 3  # best after the coarse ICP, refined to convergence
    fine_iterations: int = 12  # ICP iterations for the kept hypotheses
    huber: float = 0.0015  # Huber threshold of the ICP weights, m
    beta: float = 0.1  # weight of the point-to-point rows beside the point-to-plane ones
    trim: float = 0.9  # ICP uses the best-matching fraction of the points
    truncate: float = 0.006  # point-to-model distances are truncated here in the fit score, m
    free_space_weight: float = 0.02  # score penalty per unit fraction of model pixels that see through, m
    free_space_tolerance: float = 0.006  # observed depth this far behind the model surface sees through it, m
    covariance_scale: float = 16.0  # neighbouring depth residuals are correlated (quantisation, lateral jitter):
    # the least-squares covariance is multiplied by this; on the development split (seed 57, Kinect noise) the
    # median |error / std| was 2.7-2.9 without it, against 0.67 for a well-calibrated Gaussian
    model_points: int = 3000  # surface samples of the clamp mesh
    coarse_model_points: int = 1000  # ... and of the sparser sampling that scores the starts and runs the coarse ICP
    coarse_max_points: int = 150  # the starts are scored and coarsely refined on an even subset of this many points
    seed: int = 0  # surface sampling seed


@dataclass(frozen=True)
class RobustConfig:
    """The robust method: support removal, clustering, model fit."""

    support: SupportConfig = field(default_factory=SupportConfig)
    cluster: ClusterConfig = field(default_factory=ClusterConfig)
    fit: FitConfig = field(default_factory=FitConfig)


@dataclass(frozen=True)
class GraspConfig:
    """Top-down grasp of a clamp by the Panda hand; see :mod:`pose.grasp`."""

    grasp_height: float = 0.012  # grasp point above the clamp's bottom face (object z), m
    fingertip_clearance: float = 0.004  # fingertips stay this far above the support surface, m
    approach_height: float = 0.08  # pre-grasp TCP this far above the grasp pose along base z, m
