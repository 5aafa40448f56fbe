"""Benchmark of the imitation learner: GMM fitting, KMP fit and prediction, manifold DTW.

    .venv/bin/python bench/learning.py [--repeats 7]

Prints, in one run:

- GMM fit time on 6 demonstrations x 1000 samples of ``[s, p, u]`` (7-D), C = 10;
- KMP fit and prediction time (100 query points) for databases of 100, 400 and
  1000 entries, positions (d = 3) and with derivatives (``[p, dp/dt]``, d = 6),
  the mean alone and mean plus covariance;
- DTW time for 6 demonstrations x 1000 samples (5 alignments to the first):
  the manifold cost (positions and quaternions) and the Euclidean cost on
  positions, beside dtaidistance (compiled C) aligning the same positions;
- if ../shared/data is present, the whole pipeline on the real DLR demonstrations.

Targets: KMP prediction of 100 points on a 400-entry database under 5 ms after
fitting; manifold DTW within 3x of the compiled library.  Times are the best of
``--repeats`` runs (interleaved for the DTW comparison), with one BLAS thread
unless OPENBLAS_NUM_THREADS / OMP_NUM_THREADS say otherwise: the learner is many
small matrix products and a threaded BLAS only adds contention on a small machine.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable, Sequence  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from common.cli import Parser, positive_int, run  # noqa: E402
from geometry.quaternions import exp_at, log_at  # noqa: E402
from learning import GMM, KMP, ReferenceDatabase, dtw_align  # noqa: E402
from learning.demonstrations import Demonstration  # noqa: E402
from learning.dtw import pose_dtw, work_size  # noqa: E402

Q_DOWN = np.array([0.0, 1.0, 0.0, 0.0])  # TCP pointing down: w = 0


def synthetic_demos(n_demos: int, n: int, seed: int = 0) -> list[Demonstration]:
    """Seeded pick approaches in an object frame, each at its own pace (smooth time warps)."""
    rng = np.random.default_rng(seed)
    demos = []
    for h in range(n_demos):
        s = np.linspace(0.0, 1.0, n)
        w = s + 0.15 * rng.uniform(-1, 1) * np.sin(np.pi * s) / np.pi
        start = np.array([rng.uniform(-0.15, 0.15), rng.uniform(-0.15, 0.15), 0.3])
        blend = 3 * w**2 - 2 * w**3
        p = start + blend[:, None] * (np.array([0.0, 0.0, 0.02]) - start)
        p[:, 2] += 0.05 * np.sin(np.pi * w)
        u = np.stack([0.2 * np.sin(2 * np.pi * w), 0.1 * (1 - w), 0.3 * (1 - w) * rng.uniform(-1, 1)], axis=1)
        demos.append(Demonstration(2.0 * s, p + rng.normal(scale=1e-3, size=p.shape), exp_at(Q_DOWN, u), name=f"{h}"))
    return demos


def best(fn: Callable[[], object], repeats: int) -> float:
    """Best wall time of ``repeats`` calls, s."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def verdict(ok: bool) -> str:
    return "met" if ok else "MISSED"


def bench_gmm(repeats: int) -> None:
    demos = synthetic_demos(6, 1000)
    X = np.concatenate([np.column_stack([d.t / 2.0, d.positions, log_at(Q_DOWN, d.quaternions)]) for d in demos])
    gmm = GMM(n_components=10, random_state=0)
    t = best(lambda: gmm.fit(X), max(1, repeats // 3))
    state = "converged" if gmm.converged_ else "hit max_iter"
    print(f"GMM fit, 6 demos x 1000 samples, 7-D, C = 10: {t * 1e3:8.1f} ms  ({gmm.n_iter_} EM iterations, {state})")


def random_database(N: int, d: int, seed: int) -> ReferenceDatabase:
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, N)
    mean = np.cumsum(rng.normal(scale=0.05, size=(N, d)), axis=0)
    A = rng.normal(scale=0.03, size=(N, d, d))
    return ReferenceDatabase(t, mean, A @ np.swapaxes(A, 1, 2) + 1e-4 * np.eye(d))


def bench_kmp(repeats: int) -> None:
    t_star = np.linspace(0.0, 1.0, 100)
    print("KMP, 100 query points         fit [ms]   predict mean [ms]   predict mean + cov [ms]")
    target: dict[str, float] = {}
    for derivatives in (False, True):
        d = 6 if derivatives else 3
        for N in (100, 400, 1000):
            db = random_database(N, d, seed=N)
            kmp = KMP(length_scale=0.1, derivatives=derivatives)
            t_fit = best(lambda kmp=kmp, db=db: kmp.fit(db), max(1, repeats // 3 if N == 1000 else repeats))
            t_mean = best(lambda kmp=kmp: kmp.predict_mean(t_star), repeats)
            t_full = best(lambda kmp=kmp: kmp.predict(t_star), repeats)
            label = f"N = {N:4d}, d = {d}{' (x, dx/dt)' if derivatives else '          '}"
            print(f"  {label}  {t_fit * 1e3:9.1f}   {t_mean * 1e3:17.3f}   {t_full * 1e3:23.1f}")
            if N == 400 and not derivatives:
                target = {"mean": t_mean, "full": t_full}
    print(
        f"  target: predict 100 points on a 400-entry database < 5 ms: mean {target['mean'] * 1e3:.2f} ms "
        f"({verdict(target['mean'] < 5e-3)}), mean + covariance {target['full'] * 1e3:.1f} ms "
        f"({verdict(target['full'] < 5e-3)})"
    )


def bench_dtw(repeats: int) -> None:
    demos = synthetic_demos(6, 1000, seed=1)
    ref = demos[0]
    try:
        from dtaidistance import dtw_ndim
    except ImportError:
        dtw_ndim = None

    def manifold() -> None:
        dtw_align(demos, 0, w_rot=0.1)

    work = np.empty(work_size(1000, 1000))

    def ours_euclidean() -> None:
        for d in demos[1:]:
            pose_dtw(ref.positions, d.positions, work=work)

    def compiled() -> None:
        assert dtw_ndim is not None
        for d in demos[1:]:
            dtw_ndim.warping_path(ref.positions, d.positions, use_c=True)

    runs: dict[str, list[float]] = {"manifold": [], "euclid": [], "compiled": []}
    for _ in range(repeats):  # interleaved, so that load from elsewhere hits all alike
        runs["manifold"].append(best(manifold, 1))
        runs["euclid"].append(best(ours_euclidean, 1))
        if dtw_ndim is not None:
            runs["compiled"].append(best(compiled, 1))
    t_man, t_euc = min(runs["manifold"]), min(runs["euclid"])
    print("DTW, 6 demos x 1000 samples (5 alignments to the first, full warping paths, no band)")
    print(f"  manifold cost (p, q), dtw_align incl. resampling   {t_man * 1e3:8.1f} ms")
    print(f"  Euclidean cost on positions, this package           {t_euc * 1e3:8.1f} ms")
    if runs["compiled"] and dtw_ndim is not None:
        t_c = min(runs["compiled"])
        same = all(
            np.array_equal(pose_dtw(ref.positions, d.positions)[0], dtw_ndim.warping_path(ref.positions, d.positions))
            for d in demos[1:]
        )
        print(f"  Euclidean cost on positions, dtaidistance (C)       {t_c * 1e3:8.1f} ms")
        ratio = t_man / t_c
        print(f"  target: manifold DTW within 3x of the compiled library: {ratio:.2f}x ({verdict(ratio < 3)})")
        print(f"  Euclidean: {t_euc / t_c:.2f}x the compiled library; warping paths identical to its paths: {same}")
    else:
        print("  dtaidistance is not installed: no compiled reference")


def bench_real(repeats: int) -> None:
    data = Path(__file__).resolve().parents[2] / "shared" / "data" / "dlr_pick_place" / "demos.npz"
    if not data.is_file():
        print(f"real data: {data} absent, skipped")
        return
    from geometry.transforms import transform_from_pose
    from learning.demonstrations import demonstration_from_array, transform_from_vector
    from learning.skill import SkillConfig, learn

    with np.load(data, allow_pickle=False) as z:
        samples, frames = z["demonstrations"].astype(np.float64), z["frames"].astype(np.float64)
    demos = [
        demonstration_from_array(s, {"place": transform_from_vector(f[1])}, name=f"dlr_{h}")[0]
        for h, (s, f) in enumerate(zip(samples, frames))
    ]
    t_learn = best(lambda: learn(demos, SkillConfig(frame="place")), max(1, repeats // 3))
    skill = learn(demos, SkillConfig(frame="place")).skill
    d = demos[0]
    end = transform_from_pose(d.positions[-1] + [0.0, 0.1, 0.0], d.quaternions[-1])
    t_plan = best(lambda: skill.plan(d.frames["place"], None, end, 100), repeats)
    plan = skill.plan(d.frames["place"], None, end, 100)
    miss = np.linalg.norm(plan.positions[-1] - end[:3, 3]) * 1e3
    print(
        f"real DLR pick-and-place (4 demos x 1979 samples, frame 'place'): learn {t_learn * 1e3:.0f} ms, "
        f"plan 100 poses with an end via point {t_plan * 1e3:.1f} ms, via point missed by {miss:.3f} mm"
    )


def bench(args: argparse.Namespace) -> None:
    print(f"numpy {np.__version__}, BLAS threads {os.environ.get('OPENBLAS_NUM_THREADS')}, {os.cpu_count()} CPUs")
    bench_gmm(args.repeats)
    bench_kmp(args.repeats)
    bench_dtw(args.repeats)
    bench_real(args.repeats)


def main(argv: Sequence[str] | None = None) -> int:
    parser = Parser(prog="bench/learning.py", description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=positive_int, default=7, help="runs per timing, best taken (7)")
    return run(parser.prog, bench, parser.parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(main())
