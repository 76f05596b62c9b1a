"""Parsers of ``contirob bench physics`` and ``contirob bench control``.

Used by :mod:`contirob_gym.physics.bench` and :mod:`contirob_gym.control.benchmark`, whose
packages import the Cosserat solver (numba) and scipy.
"""

from __future__ import annotations

import argparse

from contirob_gym._cli_text import DEFAULT_WORKERS, ROBOT_NAMES, robot_name


def bench_physics_parser(prog: str = "contirob bench physics") -> argparse.ArgumentParser:
    """The parser of ``contirob bench physics``."""
    parser = argparse.ArgumentParser(
        prog=prog,
        description="Cosserat statics solves per second of a factory robot, cold and "
        "warm-started, and of its helically routed counterpart; the best of --repeats passes.",
    )
    parser.add_argument(
        "--solves", type=int, default=2000, help="solves per measurement (default: 2000)"
    )
    parser.add_argument(
        "--period",
        type=int,
        default=400,
        help="period of the tension sinusoids, in solves (default: 400)",
    )
    parser.add_argument(
        "--repeats",
        type=int,
        default=3,
        help="timing passes; the best is reported (default: 3)",
    )
    parser.add_argument(
        "--robot",
        type=robot_name,
        choices=ROBOT_NAMES,
        default="one_segment",
        help="factory robot: one_segment_robot() or two_segment_robot() (default: one_segment)",
    )
    parser.add_argument(
        "--nodes", type=int, default=64, help="n_nodes of every solve, RK4 steps (default: 64)"
    )
    parser.add_argument(
        "--turns",
        type=float,
        default=0.25,
        help="turns per segment of the helical counterpart (default: 0.25)",
    )
    return parser


def bench_control_parser(prog: str = "contirob bench control") -> argparse.ArgumentParser:
    """The parser of ``contirob bench control``."""
    parser = argparse.ArgumentParser(
        prog=prog,
        description="Closed-loop FOPI trajectories of both factory robots: settle rate, samples "
        "to settle and wall time per trajectory, and the projected time of a dataset build.",
    )
    parser.add_argument("--n", type=int, default=40, help="trajectories per robot (default: 40)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the scenarios (default: 0)")
    parser.add_argument(
        "--project",
        type=int,
        default=5000,
        help="trajectories of the projected dataset build (default: 5000)",
    )
    parser.add_argument(
        "--workers",
        type=int,
        default=DEFAULT_WORKERS,
        help=f"processes of the projected build (default: {DEFAULT_WORKERS})",
    )
    return parser
