"""The robust method: the clamp's own depth points, a model of its shape and of what it rests on.

For one detection:

1. the depth pixels in the box (or mask), back-projected into the base frame;
   invalid readings (0, NaN) are already gone;
2. drop the support: the known table and rails (``sim.workcell``; with
   ``table="ransac"`` the table plane is first fitted to the image and the camera
   re-levelled onto it, see :func:`pose.estimate.estimate_detailed`), and anything
   higher than a clamp above it;
3. keep the largest cluster of pixels connected without a depth jump
   (:func:`pose.points.cluster_labels`): neighbours and distractors that the box
   cuts fall away, while depth noise does not split the clamp;
4. resting-pose hypotheses (:mod:`pose.clamp_model`): upright in a rail hole,
   its bottom face on the rail top, for ``clamp_on_rail``; the stable poses on
   the table for ``clamp_off_rail``; all of them for any other category.  Yaw
   candidates come from the principal axis of the points' top view (PCA) plus
   ``k 2 pi / yaw_offsets``; without ICP the upright clamp's half-turn ambiguity
   is resolved by the height profile (the lever end stands 5 mm higher than the
   knob end);
5. the near-surface correction: the camera sees only the near side (and the lever
   hides what lies behind it), so the robust centre of the points (trimmed mean)
   is matched to the centre of the *visible* model surface (z-buffered, see
   :func:`pose.icp.visible_samples`), not of the whole clamp:
   ``t = c_points - c_visible(R)``;
6. ICP against the clamp mesh (:mod:`pose.icp`, x, y and yaw on the support
   plane) from the most promising starts, coarse to fine: the starts are scored and
   the most promising get ``coarse_iterations`` against a sparser sampling of the
   mesh and an even subset of the points (``coarse_model_points``,
   ``coarse_max_points``: a third of the samples and at most 150 points; 600
   samples were faster still but let a wrong resting pose win in 3 of 200 demo
   episodes where all 3000 did not), the best ``keep`` of those go on against
   the full sampling with every point, and the best fit wins by
   ``score = mean(min(d_i, truncate)) + free_space_weight * see_through``, where
   ``see_through`` is the fraction of the model's visible pixels at which the
   camera measured something farther away (it sees through the hypothesis).
   ``robust_noicp`` stops after step 5 and picks the best start by the same score.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from common.types import BoolArray, FloatArray
from geometry.transforms import invert_transform, rotated_std, transform_points
from pose.clamp_model import ClampModel, RestingPose, clamp_model, principal_angle
from pose.config import FitConfig, RobustConfig
from pose.icp import Camera, Fit, evaluate_fit, icp_many, nearest_visible, pose_matrix, visible_samples_batch
from pose.points import box_points, cluster_labels, largest_cluster, pixel_box
from pose.records import DepthView, Detection, ObjectPose, Skipped
from pose.support import RAIL_PLANE, TABLE_PLANE, Plane, known_support_height, known_support_mask
from sim.records import Category


def trimmed_centre(points: FloatArray, keep: float = 0.8) -> FloatArray:
    """Mean of the ``keep`` fraction of points (n, d) closest to their per-axis median; (d,)."""
    med = np.median(points, axis=0)
    d = np.linalg.norm(points - med, axis=1)
    sel = d <= np.quantile(d, keep)
    return np.asarray(points[sel].mean(axis=0), dtype=np.float64)


def height_profile_sign(points: FloatArray, axis_angle: float) -> float:
    """Sign of cov(s, z) for points (n, 3) with ``s`` their coordinate along the axis at ``axis_angle`` (rad).

    Positive when the points rise towards +axis: for an upright clamp that is where the lever is (+x).
    """
    u = np.array([np.cos(axis_angle), np.sin(axis_angle)])
    s = (points[:, :2] - points[:, :2].mean(axis=0)) @ u
    return float(np.sign(np.sum(s * (points[:, 2] - points[:, 2].mean()))) or 1.0)


def hypotheses_for(category_id: int, model: ClampModel) -> list[RestingPose]:
    """Resting poses to try: in a hole for on-rail clamps, on the table for off-rail ones, all otherwise."""
    if category_id == Category.CLAMP_ON_RAIL:
        return [r for r in model.resting if r.in_hole]
    if category_id == Category.CLAMP_OFF_RAIL:
        return [r for r in model.resting if not r.in_hole]
    return list(model.resting)


def chosen_hypotheses(category_id: int, model: ClampModel, cfg: FitConfig) -> list[RestingPose]:
    """The resting poses named in ``cfg.resting_poses`` when it names any (a clamp fitted in an earlier view),
    else :func:`hypotheses_for` the category, or every resting pose when the category is not trusted."""
    if cfg.resting_poses:
        return [r for r in model.resting if r.name in cfg.resting_poses]
    return hypotheses_for(category_id if cfg.trust_category else 0, model)


def near_surface_starts(
    P: FloatArray, model: ClampModel, restings: list[RestingPose], thetas: FloatArray, cam: Camera, rounds: int = 1
) -> FloatArray:
    """Origins x, y (b, 2) that centre the *visible* model surface on the points' robust centre, one per start
    ``(restings[i], thetas[i])`` (yaw in rad).

    ``t = c_points - c_visible(R, t)``, iterated ``rounds`` times because what is visible
    depends (a little) on where the clamp stands.
    """
    centre = trimmed_centre(P)[:2]
    t = np.repeat(centre[None], len(thetas), axis=0)
    for _ in range(rounds):
        Ts = np.stack([pose_matrix(r, float(th), ti) for r, th, ti in zip(restings, thetas, t)])
        vis, _ = visible_samples_batch(model, Ts, cam, None, 0.0)
        for i, T in enumerate(Ts):
            pts = model.points[vis[i]] if vis[i].sum() >= 3 else model.points
            t[i] = centre - (pts @ T[:3, :3].T)[:, :2].mean(axis=0)
    return t


class Start(NamedTuple):
    """A hypothesis before ICP: resting pose, yaw (rad) and origin x, y (2,) in the support frame (m)."""

    resting: RestingPose
    theta: float
    t: FloatArray
    visible: BoolArray  # (m,) the model samples visible at this pose


def start_scores(
    P: FloatArray,
    model: ClampModel,
    restings: list[RestingPose],
    thetas: FloatArray,
    ts: FloatArray,
    cam: Camera,
    depth: FloatArray,
    cfg: FitConfig,
) -> tuple[list[float], BoolArray]:
    """:func:`fit_score` of :func:`~pose.icp.evaluate_fit` at each start ``(restings[i], thetas[i], ts[i])``, the
    score only, and visibility (b, m).

    Distances beyond ``truncate`` count as ``truncate``, so the search for them stops there.
    """
    Ts = np.stack([pose_matrix(r, float(th), t) for r, th, t in zip(restings, thetas, ts)])
    vis, frac = visible_samples_batch(model, Ts, cam, depth, cfg.free_space_tolerance)
    scores = []
    for i, T in enumerate(Ts):
        R, p = T[:3, :3], T[:3, 3]
        dist, _ = nearest_visible(model, (P - p) @ R, vis[i], cfg.truncate)
        scores.append(float(np.mean(np.minimum(dist, cfg.truncate))) + cfg.free_space_weight * float(frac[i]))
    return scores, vis


def fit_score(fit: Fit, cfg: FitConfig) -> float:
    """``mean(min(d_i, truncate)) + free_space_weight * see_through`` (m): lower is better."""
    return float(np.mean(np.minimum(fit.distances, cfg.truncate))) + cfg.free_space_weight * fit.see_through


def uncertainty(fit: Fit, scale: float) -> tuple[FloatArray, float, float]:
    """Origin std (3,) in the support frame (m), yaw std (rad) and weighted RMS point-to-model distance (m).

    x, y and yaw from the fit's Gauss-Newton covariance times ``scale``; z (fixed by the
    resting pose on the support plane) as ``sqrt(scale) * rms / sqrt(sum w)``.
    """
    w = fit.weights
    sw = max(float(w.sum()), 1.0)
    rms = float(np.sqrt(np.sum(w * fit.distances**2) / sw))
    var = scale * np.diag(fit.covariance)
    var_z = scale * rms**2 / sw
    return np.sqrt(np.array([var[0], var[1], var_z])), float(np.sqrt(var[2])), rms


def evenly(points: NDArray[Any], at_most: int) -> NDArray[Any]:
    """An even subset of at most ``at_most`` of the rows (n, ...), in their order; all of them when fewer."""
    if len(points) <= at_most:
        return points
    return points[np.linspace(0, len(points) - 1, at_most).astype(np.intp)]


def object_points(det: Detection, view: DepthView, cfg: RobustConfig) -> tuple[FloatArray, NDArray[np.intp]] | str:
    """Steps 1-3: base-frame points (n, 3) of the clamp and their (row, col) (n, 2); or why there are none."""
    sup, clu = cfg.support, cfg.cluster
    box = pixel_box(det.bbox_xyxy, view.width, view.height, clu.box_pad_px)
    pts, pix = box_points(view.depth, view.K, view.T_base_camera, box, det.mask)
    if len(pts) == 0:
        return "no valid depth reading inside the box"
    on_support = known_support_mask(pts, sup)
    height = pts[:, 2] - known_support_height(pts[:, :2], sup.rail_grow)
    keep = ~on_support & (height < sup.max_height)
    pts, pix = pts[keep], pix[keep]
    if len(pts) < clu.min_points:
        return f"only {len(pts)} depth points above the support surface (need {clu.min_points})"
    ranges = transform_points(view.T_camera_base, pts)[:, 2]
    main = largest_cluster(cluster_labels(pix, ranges, clu))
    pts, pix = pts[main], pix[main]
    if len(pts) < clu.min_points:
        return f"only {len(pts)} connected object points in the box (need {clu.min_points})"
    if len(pts) > clu.max_points:  # a close-up or a huge box: an even subset keeps the fit fast
        keep_idx = evenly(np.arange(len(pts)), clu.max_points)
        pts, pix = pts[keep_idx], pix[keep_idx]
    return pts, pix


def _known_plane(centre: FloatArray) -> Plane:
    """The known table or rail top under a point (3,)."""
    z = float(known_support_height(centre[None, :2])[0])
    return RAIL_PLANE if z > TABLE_PLANE.offset else TABLE_PLANE


def _promising(starts: list[Any], cfg: FitConfig) -> list[Any]:
    """The ``coarse_keep`` best starts overall plus the ``per_pose`` best of every resting pose (sorted input)."""
    chosen = list(range(min(cfg.coarse_keep, len(starts))))
    seen: dict[str, int] = {}
    for i, s in enumerate(starts):
        name = s[1].resting.name
        seen[name] = seen.get(name, 0) + 1
        if seen[name] <= cfg.per_pose and i not in chosen:
            chosen.append(i)
    return [starts[i] for i in chosen]


def _refine(
    starts: list[Any],
    model: ClampModel,
    depth: FloatArray,
    iterations: int,
    cfg: FitConfig,
    kw: dict[str, Any],
    same_model: bool = True,
) -> list[tuple[float, Fit, FloatArray, FloatArray, Camera]]:
    """ICP from each ``(score, start or fit, T_base_support, P, camera)``, side by side per support plane; in order.

    The starts' visible samples are reused when they were found on this ``model`` (``same_model``).
    """
    out: list[Any] = [None] * len(starts)
    groups: dict[int, list[int]] = {}
    for i, s in enumerate(starts):
        groups.setdefault(id(s[3]), []).append(i)
    for idx in groups.values():
        _, _, Tb, P, cam = starts[idx[0]]
        poses = [(starts[i][1].resting, starts[i][1].theta, starts[i][1].t) for i in idx]
        vis = [starts[i][1].visible if same_model else None for i in idx]
        for i, f in zip(idx, icp_many(P, model, poses, cam, depth, iterations, visible=vis, **kw)):
            out[i] = (fit_score(f, cfg), f, Tb, P, cam)
    return out


def estimate_robust(
    det: Detection, index: int, view: DepthView, cfg: RobustConfig, method: str
) -> ObjectPose | Skipped:
    """Pose of one detection with the robust method (see the module docstring), or why there is none."""
    fcfg = cfg.fit
    found = object_points(det, view, cfg)
    if isinstance(found, str):
        return Skipped(index, found)
    pts, pix = found

    # 4. hypotheses, each on its support plane; scored and coarsely refined against a sparser sampling
    model = clamp_model(fcfg.model_points, fcfg.seed, fcfg.min_stable_probability)
    sparse = clamp_model(fcfg.coarse_model_points, fcfg.seed, fcfg.min_stable_probability) if fcfg.icp else model
    centre = trimmed_centre(pts)
    kw: dict[str, Any] = {
        "huber": fcfg.huber,
        "trim": fcfg.trim,
        "beta": fcfg.beta,
        "see_through_tolerance": fcfg.free_space_tolerance,
    }
    starts: list[tuple[float, Start, FloatArray, FloatArray, Camera]] = []  # score, start, T_base_support, P, camera
    frames: dict[int, tuple[FloatArray, FloatArray, Camera, float]] = {}  # by plane: T_base_support, P, cam, axis
    whole: dict[int, FloatArray] = {}  # id of a plane's thinned points -> all its points
    hypotheses = chosen_hypotheses(det.category_id, sparse, fcfg)
    if not hypotheses:
        return Skipped(index, f"no resting pose of the clamp is named {', '.join(fcfg.resting_poses)}")
    candidates: list[tuple[int, RestingPose, float]] = []  # plane, resting pose, yaw: in hypothesis order
    for resting in hypotheses:
        plane = RAIL_PLANE if resting.in_hole else _known_plane(centre)
        if id(plane) not in frames:
            T_base_support = plane.frame(centre)
            P = transform_points(invert_transform(T_base_support), pts)
            cam = Camera(view.K, view.width, view.height, view.T_camera_base @ T_base_support)
            thin = evenly(P, fcfg.coarse_max_points) if fcfg.icp else P
            whole[id(thin)] = P
            frames[id(plane)] = (T_base_support, thin, cam, principal_angle(P[:, :2]))
        T_base_support, P, cam, axis = frames[id(plane)]
        if resting.in_hole and not fcfg.icp:
            # 5. the lever end is higher: the x axis points where the points rise
            thetas = [axis if height_profile_sign(P, axis) > 0 else axis + np.pi]
        else:
            alpha = axis - sparse.footprint_axis(resting)
            thetas = [alpha + 2.0 * np.pi * k / fcfg.yaw_offsets for k in range(fcfg.yaw_offsets)]
        candidates += [(id(plane), resting, float(th)) for th in thetas]
    scored: dict[int, Any] = {}  # index into candidates -> start with its score; one batch per plane
    for key, (T_base_support, P, cam, _) in frames.items():
        idx = [i for i, c in enumerate(candidates) if c[0] == key]
        rest, th = [candidates[i][1] for i in idx], np.array([candidates[i][2] for i in idx])
        ts = near_surface_starts(whole[id(P)], sparse, rest, th, cam)
        scores, vis = start_scores(P, sparse, rest, th, ts, cam, view.depth, fcfg)
        for i, r, theta, t, score, v in zip(idx, rest, th, ts, scores, vis):
            scored[i] = (score, Start(r, float(theta), t, v), T_base_support, P, cam)
    starts += [scored[i] for i in range(len(candidates))]
    # 6. ICP from the most promising starts, then the best fit wins
    starts.sort(key=lambda s: s[0])
    ranked: list[tuple[float, Fit, FloatArray, FloatArray, Camera]] = []
    if not fcfg.icp:
        for score, st, Tb, P, cam in starts[:2]:
            fit = evaluate_fit(P, model, st.resting, st.theta, st.t, cam, view.depth, **kw)
            ranked.append((score, fit, Tb, P, cam))
    else:
        coarse = _refine(_promising(starts, fcfg), sparse, view.depth, fcfg.coarse_iterations, fcfg, kw)
        coarse.sort(key=lambda s: s[0])
        kept = [(score, f, Tb, whole[id(P)], cam) for score, f, Tb, P, cam in coarse[: fcfg.keep]]
        ranked = _refine(kept, model, view.depth, fcfg.fine_iterations, fcfg, kw, sparse is model)
        ranked.sort(key=lambda s: s[0])
    best_score, fit, T_base_support, P, _ = ranked[0]
    second = ranked[1][0] if len(ranked) > 1 else float("inf")

    std_s, yaw_std, rms = uncertainty(fit, fcfg.covariance_scale)
    std_base = rotated_std(T_base_support[:3, :3], std_s)
    return ObjectPose(
        T_base_object=T_base_support @ fit.matrix(),
        category_id=det.category_id,
        score=det.score,
        n_points=int(len(pts)),
        position_std=std_base,
        yaw_std=yaw_std,
        has_yaw=True,
        method=method,
        bbox_xyxy=np.asarray(det.bbox_xyxy, dtype=np.float64),
        detection_index=index,
        residual=rms,
        info={
            "resting_pose": fit.resting.name,
            "support_z": float(T_base_support[2, 3]),
            "fit_score": float(best_score),
            "runner_up_score": float(second),
        },
        pixels=pix,
    )
