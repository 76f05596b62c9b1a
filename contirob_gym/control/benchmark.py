"""``contirob bench control``: closed-loop samples to settle and wall time per trajectory.

Run as ``contirob bench control [--n 40] [--seed 0]`` (or ``python -m
contirob_gym.control.benchmark``). It draws ``n`` scenarios per factory robot with
:func:`~contirob_gym.control.scenarios.sample_setpoints` from one seed, runs
:func:`~contirob_gym.control.closed_loop.simulate_closed_loop` on each (after one untimed warm-up
run that compiles the numba kernels and identifies the plants) and prints, per robot, the settle
rate, the samples to settle (median, 90th percentile, max) and the wall time per trajectory and
per statics solve, plus the projected time of a dataset of ``--project`` trajectories on
``--workers`` processes.
"""

from __future__ import annotations

import time

import numpy as np
from tqdm import tqdm

from contirob_gym.commands.bench import bench_control_parser
from contirob_gym.control.closed_loop import ControllerParams, simulate_closed_loop
from contirob_gym.control.scenarios import sample_setpoints
from contirob_gym.physics import one_segment_robot, two_segment_robot

__all__ = ["main", "run_benchmark"]


def run_benchmark(n: int, seed: int, *, progress: bool = True) -> dict[str, dict[str, float]]:
    """Run ``n`` closed-loop trajectories per factory robot; return figures per robot name.

    Returns
    -------
    dict
        ``{robot name: {"settled", "samples_median", "samples_p90", "samples_max",
        "seconds_per_trajectory", "ms_per_sample"}}``.
    """
    if n < 1:
        raise ValueError(f"n must be >= 1, got {n!r}")
    params = ControllerParams()
    figures: dict[str, dict[str, float]] = {}
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    for robot in (one_segment_robot(), two_segment_robot()):
        scenarios = [sample_setpoints(robot, rng) for _ in range(n)]
        warm = scenarios[0]
        simulate_closed_loop(
            robot, warm.setpoints, payload_mass=warm.payload_mass, gravity=warm.gravity
        )
        samples, settled, seconds = [], [], []
        for sc in tqdm(scenarios, desc=robot.name, disable=not progress, leave=False):
            t0 = time.perf_counter()
            res = simulate_closed_loop(
                robot,
                sc.setpoints,
                payload_mass=sc.payload_mass,
                gravity=sc.gravity,
                controller_params=params,
            )
            seconds.append(time.perf_counter() - t0)
            samples.append(res.n_samples)
            settled.append(res.settled)
        samples_arr = np.array(samples)
        figures[robot.name] = {
            "settled": float(np.mean(settled)),
            "samples_median": float(np.median(samples_arr)),
            "samples_p90": float(np.percentile(samples_arr, 90)),
            "samples_max": float(samples_arr.max()),
            "seconds_per_trajectory": float(np.mean(seconds)),
            "ms_per_sample": 1e3 * float(np.sum(seconds) / samples_arr.sum()),
        }
    return figures


def main(argv: list[str] | None = None, prog: str = "contirob bench control") -> int:
    """Command-line entry point: print the closed-loop benchmark figures."""
    parser = bench_control_parser(prog)
    args = parser.parse_args(argv)
    if args.n < 1 or args.project < 1 or args.workers < 1:
        parser.error("--n, --project and --workers must be >= 1")
    figures = run_benchmark(args.n, args.seed)
    header = ("robot", "settled", "med", "p90", "max", "s/traj", "ms/sample")
    widths = (22, 7, 5, 5, 5, 8, 9)
    print(
        " ".join(
            f"{h:<{w}}" if i == 0 else f"{h:>{w}}"
            for i, (h, w) in enumerate(zip(header, widths, strict=True))
        )
    )
    mean_seconds = []
    for name, f in figures.items():
        print(
            f"{name:<22} {f['settled']:7.2f} {f['samples_median']:5.0f} {f['samples_p90']:5.0f} "
            f"{f['samples_max']:5.0f} {f['seconds_per_trajectory']:8.3f} {f['ms_per_sample']:9.2f}"
        )
        mean_seconds.append(f["seconds_per_trajectory"])
    projected = args.project * float(np.mean(mean_seconds)) / args.workers
    print(
        f"projected: {args.project} trajectories (half per robot) on {args.workers} workers "
        f"= {projected:.0f} s"
    )
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
