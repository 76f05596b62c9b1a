"""``contirob bench physics``: Cosserat statics solves per second, cold and warm-started.

Solves ``one_segment_robot()`` (or ``--robot two_segment``) along a slowly varying tension sequence
(phase-shifted sinusoids around 2.5 N), once cold (every solve from the straight rod) and once
warm-started (every solve from the previous result, as the closed-loop dataset builder does).
Runs on one core in this process (nothing is parallelised); the first solve, which may compile
the numba kernels, is excluded, and each figure is the best of a few passes (the machine may
be shared). The same sequence is then solved on the robot's helically routed counterpart
(``one_segment_helical_robot`` / ``two_segment_helical_robot``, ``--turns`` turns per segment),
and the ratio of helical to straight solve time, both measured in this process, is printed.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from contirob_gym.commands.bench import bench_physics_parser
from contirob_gym.physics.model import (
    Robot,
    one_segment_helical_robot,
    one_segment_robot,
    two_segment_helical_robot,
    two_segment_robot,
)
from contirob_gym.physics.statics import StaticsResult, solve_statics

#: Warm-started solves per second that the dataset builder needs (minimum / comfortable).
TARGET_MIN = 500.0
TARGET_GOOD = 2000.0


#: ``--robot`` names (the datasets' robot names) -> factory robot, and its helical counterpart.
ROBOTS = {"one_segment": one_segment_robot, "two_segment": two_segment_robot}
HELICAL_ROBOTS = {
    "one_segment": one_segment_helical_robot,
    "two_segment": two_segment_helical_robot,
}


def tension_sequence(n: int, period: int, n_tendons: int = 3) -> np.ndarray:
    """Slowly varying tensions, shape (n, n_tendons) [N].

    Tendon ``i`` follows ``2.5 + 2 sin(2 pi k / period + 2 pi i / 3)`` (a rotating bend per
    set of three tendons).
    """
    k = np.arange(n)[:, None]
    phase = 2.0 * math.pi * np.arange(n_tendons)[None, :] / 3.0
    return 2.5 + 2.0 * np.sin(2.0 * math.pi * k / period + phase)


def _run(
    robot: Robot, tensions: np.ndarray, warm: bool, repeats: int, **loads: Any
) -> tuple[float, float, float]:
    """(solves per second, mean iterations, mean integrations) over the sequence.

    The rate is the best of ``repeats`` passes (the machine may be shared); every pass
    solves the same sequence, so the iteration counts are those of any pass.
    """
    best = math.inf
    iters = evals = 0
    for _ in range(repeats):
        prev: StaticsResult | None = solve_statics(robot, tensions=tensions[0], **loads)
        iters = evals = 0
        t0 = time.perf_counter()
        for tau in tensions:
            res = solve_statics(robot, tensions=tau, initial_guess=prev if warm else None, **loads)
            iters += res.iterations
            evals += res.evaluations
            if warm:
                prev = res
        best = min(best, time.perf_counter() - t0)
    n = len(tensions)
    return n / best, iters / n, evals / n


def main(argv: list[str], prog: str) -> int:
    """Print statics solves per second for ``one_segment_robot()`` (default); returns 0."""
    parser = bench_physics_parser(prog)
    args = parser.parse_args(argv)
    if args.solves < 1:
        parser.error("--solves must be >= 1")
    if args.period < 1:
        parser.error("--period must be >= 1")
    if args.repeats < 1:
        parser.error("--repeats must be >= 1")
    if args.nodes < 2:
        parser.error("--nodes must be >= 2")
    if not (math.isfinite(args.turns) and args.turns != 0.0):
        parser.error("--turns must be a finite nonzero number")
    robot = ROBOTS[args.robot]()
    tensions = tension_sequence(args.solves, args.period, robot.n_tendons)
    scenarios = {
        "tendons only": {"n_nodes": args.nodes},
        "tendons + gravity -z + 10 g payload": {
            "gravity": np.array([0.0, 0.0, -9.81]),
            "payload_mass": 0.01,
            "n_nodes": args.nodes,
        },
    }
    print(f"robot: {robot.name}, L = {robot.rod.length} m, n_nodes = {args.nodes} (RK4), one core")
    print(
        f"{args.solves} solves per row (best of {args.repeats} passes), "
        f"tension period {args.period} solves"
    )
    print(f"{'scenario':<38} {'start':<5} {'solves/s':>9} {'iters':>6} {'integr.':>8}")
    warm_rates = []
    straight_rates = {}
    for name, loads in scenarios.items():
        for warm in (False, True):
            rate, iters, evals = _run(robot, tensions, warm, args.repeats, **loads)
            label = "warm" if warm else "cold"
            print(f"{name:<38} {label:<5} {rate:9.0f} {iters:6.2f} {evals:8.2f}")
            straight_rates[name, label] = (rate, evals)
            if warm:
                warm_rates.append(rate)
    worst = min(warm_rates)
    print(
        f"warm-started, slowest scenario: {worst:.0f} solves/s = {worst / TARGET_MIN:.1f}x the "
        f"{TARGET_MIN:.0f}/s minimum, {worst / TARGET_GOOD:.2f}x the {TARGET_GOOD:.0f}/s goal"
    )
    helical = HELICAL_ROBOTS[args.robot](args.turns)
    print(
        f"helical counterpart: {helical.name} ({args.turns:g} turns per segment), same sequence; "
        "ratio = helical / straight time per solve and per integration (this process)"
    )
    print(
        f"{'scenario':<38} {'start':<5} {'solves/s':>9} {'iters':>6} {'integr.':>8} "
        f"{'solve':>6} {'integr.':>8}"
    )
    ratios, per_integration = [], []
    for name, loads in scenarios.items():
        for warm in (False, True):
            rate, iters, evals = _run(helical, tensions, warm, args.repeats, **loads)
            label = "warm" if warm else "cold"
            rate_s, evals_s = straight_rates[name, label]
            ratio = rate_s / rate
            ratios.append(ratio)
            per_integration.append(ratio * evals_s / evals)
            print(
                f"{name:<38} {label:<5} {rate:9.0f} {iters:6.2f} {evals:8.2f} {ratio:6.2f} "
                f"{per_integration[-1]:8.2f}"
            )
    print(
        f"helical / straight solve time: {min(ratios):.2f}x to {max(ratios):.2f}x per solve "
        f"(geometric mean {_gmean(ratios):.2f}x), {_gmean(per_integration):.2f}x per integration"
    )
    _print_dataset_build_time()
    return 0


def _gmean(values: list[float]) -> float:
    """Geometric mean of positive numbers."""
    return math.exp(sum(math.log(v) for v in values) / len(values))


def _print_dataset_build_time() -> None:
    """The shipped datasets' build times, as recorded in their manifests by the builder."""
    from contirob_gym import datasets

    for version in datasets.available():
        meta = datasets.manifest(version)
        build = meta.get("build", {})
        n = sum(entry["n"] for entry in meta.get("statistics", {}).values())
        if "seconds" in build:
            print(
                f"dataset {version} build: {n} shapes in {build['seconds']:.0f} s on "
                f"{build.get('workers', '?')} workers ({n / build['seconds']:.1f} shapes/s; "
                f"target: at most 900 s), rebuild with `contirob generate-dataset "
                f"configs/dataset_{version}.yaml --out DIR`"
            )
