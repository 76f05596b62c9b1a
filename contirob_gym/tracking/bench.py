"""``contirob bench track``: the real-time cost of tracking, in CPU time per update.

Runs ``gauss-newton-warm`` at one and two LM iterations per frame through the ``test``
trajectories of every robot of dataset v1 (one process, one frame at a time, as a robot's
controller would) and prints, per update, the CPU time of the process (``time.process_time``:
mean and 99th percentile, and the share of one core it takes at 50 Hz) beside the wall time
and the RMS error reached. CPU time is what the tracker costs; wall time also counts the time
other processes take from a loaded machine. The budget is 1 % of one core per robot, 0.2 ms of
CPU per frame. ``--filters`` also times the temporal filters of ``configs/tracking/v2.yaml``
(:mod:`contirob_gym.tracking.filters`) under noisy and sparse sensing. The first frame of a
trajectory (a full ``identify``, once) is left out of the per-update figures and reported
apart. Figures are measured here and now.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

import numpy as np

from contirob_gym._cli_text import doc_summary
from contirob_gym.kinematics import JACOBIAN_COST

__all__ = ["main"]

#: Robots of dataset v1 and their K.
ROBOTS = {"one_segment": 3, "two_segment": 5, "one_segment_helical": 3, "two_segment_helical": 5}
#: CPU time per update within the budget: 1 % of one core at 50 Hz [s].
CPU_BUDGET = 0.01 / 50


def _line(robot: str, what: str, rec: Any, length: float) -> str:
    from contirob_gym.tracking import score_frames

    s = score_frames(rec, length)
    later = rec.frame > 0
    cpu, first = rec.cpu[later], rec.cpu[~later]
    share = float(np.mean(cpu)) * 50
    verdict = "within" if np.mean(cpu) <= CPU_BUDGET else "OVER"
    return (
        f"{robot:20s} {what:50s} {np.mean(cpu) * 1e6:8.0f} {np.quantile(cpu, 0.99) * 1e6:8.0f} "
        f"{100 * share:7.2f}% {verdict:6s} {np.mean(rec.wall[later]) * 1e6:8.0f} "
        f"{np.mean(first) * 1e3:8.1f} {s.mean_rms_mm:8.3f}"
    )


HEADER = (
    f"{'robot':20s} {'tracker':50s} {'CPU us':>8s} {'p99 us':>8s} {'core':>8s} {'budget':6s} "
    f"{'wall us':>8s} {'1st ms':>8s} {'RMS mm':>8s}"
)


def main(argv: list[str] | None = None, prog: str = "contirob bench track") -> int:
    """Command-line entry point."""
    from contirob_gym import datasets
    from contirob_gym.tracking import WarmGaussNewton, track
    from contirob_gym.tracking.filters import _first_trajectories

    parser = argparse.ArgumentParser(prog=prog, description=doc_summary(__doc__))
    parser.add_argument("--dataset", default="v1",
                        help="dataset version with trajectories (default v1)")  # fmt: skip
    parser.add_argument("--split", default="test",
                        help="split whose trajectories are tracked (default test)")  # fmt: skip
    parser.add_argument("--robot", action="append", choices=sorted(ROBOTS),
                        help="only these robots (default all)")  # fmt: skip
    parser.add_argument("--trajectories", type=int, default=None,
                        help="only the first N trajectories of each robot")  # fmt: skip
    parser.add_argument("--filters", action="store_true",
                        help="also time the temporal filters (ekf, fixed-lag) of "
                        "configs/tracking/v2.yaml, noisy and sparse")  # fmt: skip
    args = parser.parse_args(argv)
    if args.dataset not in datasets.available():
        print(f"{prog}: dataset {args.dataset!r} is not available", file=sys.stderr)
        return 2
    if args.trajectories is not None and args.trajectories < 1:
        print(f"{prog}: --trajectories must be >= 1", file=sys.stderr)
        return 2
    robots = {r: K for r, K in ROBOTS.items() if not args.robot or r in args.robot}
    sets = {}
    for robot in robots:
        traj = datasets.load_trajectories(args.dataset, args.split, robot)
        sets[robot] = traj if args.trajectories is None else _first_trajectories(
            traj, args.trajectories
        )  # fmt: skip
    print(f"CPU time per update (time.process_time), budget {CPU_BUDGET * 1e6:.0f} us "
          "(1 % of one core at 50 Hz); '1st ms' the first frame of a trajectory")  # fmt: skip
    print(HEADER)
    for robot, K in robots.items():
        traj = sets[robot]
        for budget in (JACOBIAN_COST + 1, 2 * (JACOBIAN_COST + 1)):
            track(WarmGaussNewton(budget), traj, K)  # warm-up (compiled kernels, caches)
            rec = track(WarmGaussNewton(budget), traj, K)
            print(_line(robot, f"gauss-newton-warm(budget={budget}) clean", rec, traj.length))
    if args.filters:
        _bench_filters(sets, robots)
    return 0


def _bench_filters(sets: dict[str, Any], robots: dict[str, int]) -> None:
    """Time the filters of ``configs/tracking/v2.yaml`` on every robot of ``sets``."""
    from contirob_gym._config_io import resolve_config
    from contirob_gym.tracking import SENSING, make_tracker, track
    from contirob_gym.tracking.board import load_config

    config = load_config(resolve_config("v2", "tracking"))
    entries = [e for e in config.trackers if e["name"] in ("ekf", "fixed-lag")]
    for robot, K in robots.items():
        traj = sets[robot]
        for sensing in ("noisy", "sparse"):
            for entry in entries:
                for _ in range(2):  # the first run warms up the compiled kernels and caches
                    tracker = make_tracker(entry["name"], **{k: v for k, v in entry.items()
                                                             if k != "name"})  # fmt: skip
                    tracker.configure(robot, SENSING[sensing])
                    rec = track(tracker, traj, K, sensing)
                print(_line(robot, f"{tracker.label} {sensing}", rec, traj.length))
