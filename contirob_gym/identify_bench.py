"""``contirob bench identify``: quality and speed of ``contirob_gym.identify`` on v0 test shapes.

For each robot of the v0 test split (``one_segment`` at K = 3, ``two_segment`` at K = 5, 200
shapes each) it runs :func:`contirob_gym.identify` batched, after a warm-up call that excludes
numba compilation, and prints on one core of this machine (the numba kernels are
single-threaded; the process is pinned to one CPU, and torch is not involved):

- the ratio identified fitness / stored reference optimum (``shapes.optimum(K).fitness``), median
  and max, and the success share (fitness <= 2 x optimum + 1e-9);
- evaluations per shape (median and max), the share converged and the fallback starts used;
- wall time per shape batched (best of ``--repeat`` calls on all shapes) and for one shape per call
  (a loop over the first ``--single`` shapes, best of ``--repeat`` loops);
- the 50 Hz budget: 20 ms per frame / batched time per shape = robots one core can serve.

Targets: median ratio <= 1.01, success >= 99 %, <= 0.2 ms per shape batched, <= 2 ms
for one shape per call. Each is reported PASS or FAIL; timings are figures, never test assertions.

With ``--protocol3`` each robot is then run twice more on the protocol-3 solver
(``identify(..., method="tangent")``: the fused Jacobian, blocks as wide as the instruction set
suits, a scalar path for one shape), cold and with the amortised warm start
(:class:`~contirob_gym.identification.WarmStart` of the robot's v0 train optima), against the
speed targets of issue 24 item 5 (batched <= 0.02 ms per shape, one shape <= 0.15 ms) at the
same accuracy targets.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from contirob_gym import scoring
from contirob_gym._cli_text import doc_summary

if TYPE_CHECKING:
    from contirob_gym.identification import Identification

#: (robot, K) pairs of the benchmark, in print order.
ROBOTS = (("one_segment", 3), ("two_segment", 5))
#: Frame period of a 50 Hz control loop, seconds.
FRAME = 0.02

TARGET_MEDIAN_RATIO = 1.01
TARGET_SUCCESS = 0.99
TARGET_BATCHED = 0.2e-3
TARGET_SINGLE = 2e-3
#: Speed targets of the protocol-3 solver (issue 24 item 5), seconds per shape.
TARGET_BATCHED_P3 = 0.02e-3
TARGET_SINGLE_P3 = 0.15e-3


def _verdict(ok: bool) -> str:
    return "PASS" if ok else "FAIL"


def _best_time(fn: Callable[[], object], repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def fitness_ratio(fitness: np.ndarray, optimum: np.ndarray) -> np.ndarray:
    """``fitness / optimum`` per shape (1 where both are 0, inf where only the optimum is 0)."""
    f = np.asarray(fitness, dtype=np.float64)
    o = np.asarray(optimum, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = f / o
    return np.where(o > 0.0, ratio, np.where(f <= 0.0, 1.0, np.inf))


def bench_robot(
    robot: str, K: int, limit: int | None, repeat: int, n_single: int, variant: str = "published"
) -> dict:
    """Identify the v0 test shapes of ``robot`` at ``K`` and return the figures.

    ``variant``: ``"published"`` (the default path), ``"tangent"`` (``method="tangent"``) or
    ``"tangent+warm"`` (with the warm start of the robot's v0 train optima; building the table
    is not timed).
    """
    import contirob_gym as cg
    from contirob_gym.datasets import load
    from contirob_gym.identification import WarmStart

    kw: dict = {}
    if variant != "published":
        kw["method"] = "tangent"
    if variant == "tangent+warm":
        kw["warm_start"] = WarmStart.from_shapes(load("v0", "train", robot), K)

    shapes = load("v0", "test", robot)
    n = len(shapes) if limit is None else min(limit, len(shapes))
    q = np.ascontiguousarray(shapes.division_points[:n])
    t = np.ascontiguousarray(shapes.tcp[:n])
    length = shapes.length
    optimum = shapes.optimum(K).fitness[:n]

    def batched() -> Identification:
        return cg.identify(q, t, K=K, length=length, **kw)

    res = batched()  # warm-up: numba compilation / cache load
    t_batch = _best_time(batched, repeat) / n
    m = min(n_single, n)

    def one_by_one() -> None:
        for i in range(m):
            cg.identify(q[i], t[i], K=K, length=length, **kw)

    cg.identify(q[0], t[0], K=K, length=length, **kw)  # warm the single-shape path
    t_single = _best_time(one_by_one, repeat) / m if m else float("nan")

    ratio = fitness_ratio(res.fitness, optimum)
    success = np.asarray(scoring.is_success(res.fitness, optimum))
    fallback = res.starts > 1
    return {
        "robot": robot,
        "variant": variant,
        "K": K,
        "n": n,
        "length": length,
        "median_ratio": float(np.median(ratio)),
        "max_ratio": float(np.max(ratio)),
        "success": float(np.mean(success)),
        "median_evals": float(np.median(res.evaluations)),
        "max_evals": int(np.max(res.evaluations)),
        "converged": float(np.mean(res.converged)),
        "fallback_shapes": int(np.sum(fallback)),
        "fallback_starts": int(np.sum(res.starts - 1)),
        "t_batch": t_batch,
        "t_single": t_single,
        "n_single": m,
    }


def _print_robot(fig: dict) -> list[bool]:
    p3 = fig["variant"] != "published"
    batched, single = (
        (TARGET_BATCHED_P3, TARGET_SINGLE_P3) if p3 else (TARGET_BATCHED, TARGET_SINGLE)
    )
    checks = [
        fig["median_ratio"] <= TARGET_MEDIAN_RATIO,
        fig["success"] >= TARGET_SUCCESS,
        fig["t_batch"] <= batched,
        fig["n_single"] == 0 or fig["t_single"] <= single,
    ]
    label = {"published": "", "tangent": ", method='tangent'",
             "tangent+warm": ", method='tangent' + warm start"}[fig["variant"]]  # fmt: skip
    print(f"{fig['robot']} (K={fig['K']}, {fig['n']} shapes, L={fig['length']:g}{label})")
    print(
        f"  fitness / stored optimum   median {fig['median_ratio']:.6f}   max "
        f"{fig['max_ratio']:.6f}   (target median <= {TARGET_MEDIAN_RATIO}: "
        f"{_verdict(checks[0])})"
    )
    print(
        f"  success (<= 2 x optimum + 1e-9)   {100 * fig['success']:.1f} %   "
        f"(target >= {100 * TARGET_SUCCESS:.0f} %: {_verdict(checks[1])})"
    )
    print(f"  evaluations per shape      median {fig['median_evals']:g}   max {fig['max_evals']}")
    print(
        f"  converged                  {100 * fig['converged']:.1f} %   fallback starts used: "
        f"{fig['fallback_starts']} ({fig['fallback_shapes']} shapes)"
    )
    print(
        f"  batched ({fig['n']} per call)     {fig['t_batch'] * 1e3:9.4f} ms/shape   "
        f"(target <= {batched * 1e3:g} ms: {_verdict(checks[2])})"
    )
    if fig["n_single"]:
        print(
            f"  one shape per call ({fig['n_single']})  {fig['t_single'] * 1e3:9.4f} ms/shape   "
            f"(target <= {single * 1e3:g} ms: {_verdict(checks[3])})"
        )
    robots = FRAME / fig["t_batch"]
    print(
        f"  50 Hz budget: 20 ms per frame / {fig['t_batch'] * 1e3:.4f} ms per shape (batched) "
        f"= {robots:,.0f} robots per core"
    )
    return checks


def main(argv: list[str] | None = None, prog: str = "contirob bench identify") -> int:
    """Run the identification benchmark and print its figures."""
    from contirob_gym.bench import _pin_one_core

    parser = argparse.ArgumentParser(
        prog=prog,
        description=doc_summary(__doc__),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument(
        "--limit", type=int, default=None, help="use only the first N shapes of each robot"
    )
    parser.add_argument("--repeat", type=int, default=3, help="timing repeats; best is kept")
    parser.add_argument(
        "--single", type=int, default=50, help="shapes in the one-shape-per-call loop"
    )
    parser.add_argument(
        "--protocol3",
        action="store_true",
        help="also run identify(method='tangent'), cold and warm-started",
    )
    args = parser.parse_args(argv)
    if args.limit is not None and args.limit < 1:
        parser.error("--limit must be >= 1")
    if args.repeat < 1:
        parser.error("--repeat must be >= 1")
    if args.single < 0:
        parser.error("--single must be >= 0")
    where = _pin_one_core()
    print(
        f"contirob bench identify ({where}, numba single-threaded, v0 test split, "
        f"best of {args.repeat})"
    )
    checks: list[bool] = []
    for robot, K in ROBOTS:
        checks += _print_robot(bench_robot(robot, K, args.limit, args.repeat, args.single))
    print(f"all targets: {_verdict(all(checks))} ({sum(checks)}/{len(checks)})")
    if not args.protocol3:
        return 0
    p3: list[bool] = []
    for variant in ("tangent", "tangent+warm"):
        for robot, K in ROBOTS:
            fig = bench_robot(robot, K, args.limit, args.repeat, args.single, variant)
            p3 += _print_robot(fig)
    print(f"protocol-3 solver targets: {_verdict(all(p3))} ({sum(p3)}/{len(p3)})")
    return 0
