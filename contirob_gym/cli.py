"""The ``contirob`` command: a thin dispatcher to lazily imported sub-commands.

Every sub-command exposes ``main(argv, prog) -> int`` in the module of the code it drives; this
module maps command words to those ``"module:function"`` entry points and imports only the one a
command line names, so ``contirob --help`` stays fast and no sub-command imports another's
dependencies. A command whose module is slow to import also names its parser in :data:`PARSERS`
(a function in :mod:`contirob_gym.commands` that returns the ``argparse`` parser its ``main``
uses): the command line is parsed with it first, so ``--help`` and a mistyped option answer
before the work is imported.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Sequence
from typing import Any

#: Command words -> (entry point, one-line help). Multi-word commands use a tuple key.
COMMANDS: dict[tuple[str, ...], tuple[str, str]] = {
    ("bench", "kinematics"): (
        "contirob_gym.bench:kinematics_main",
        "Shapes per second and accuracy of forward kinematics vs. the paper-script port.",
    ),
    ("bench", "identify"): (
        "contirob_gym.identify_bench:main",
        "Quality and speed of contirob_gym.identify on the v0 test shapes (batched, one by one).",
    ),
    ("bench", "physics"): (
        "contirob_gym.physics.bench:main",
        "Cosserat statics solves per second (cold and warm-started) and dataset build time.",
    ),
    ("bench", "control"): (
        "contirob_gym.control.benchmark:main",
        "Closed-loop FOPI trajectories: settle rate, samples to settle, seconds per trajectory.",
    ),
    ("bench", "env"): (
        "contirob_gym.envs.bench:main",
        "Steps per second of ContinuumFit-v0, Pendulum-v1 and the batched vector env.",
    ),
    ("bench", "track"): (
        "contirob_gym.tracking.bench:main",
        "Wall time per update and core share of warm Gauss-Newton tracking at 50 Hz (v1).",
    ),
    ("bench", "prior"): (
        "contirob_gym.priors:main",
        "Plain identify vs MAP with the train-learned prior (strength chosen on val), noisy test.",
    ),
    ("bench", "uncertainty"): (
        "contirob_gym.uncertainty:main",
        "Coverage of identify's nominal 95 % intervals of the division points on the noisy task.",
    ),
    ("bench", "viewer"): (
        "contirob_gym.viewer.bench:main",
        "Round-trip latency of the viewer's /api/shape against one kinematics call.",
    ),
    ("configs",): (
        "contirob_gym._config_io:configs_main",
        "List the shipped configs (benchmarks, methods, datasets, tracking) by name.",
    ),
    ("generate-dataset",): (
        "contirob_gym.datasets.build:main",
        "Build a versioned dataset of ideal shapes from a YAML config.",
    ),
    ("run",): (
        "contirob_gym.benchmark.cli:run_main",
        "Run a benchmark config through the shared runner (resumable).",
    ),
    ("train", "ppo"): (
        "contirob_gym.benchmark.methods._policy:train_main",
        "Train the PPO agent on the train split from a method config (one model per seed).",
    ),
    ("train", "sac"): (
        "contirob_gym.benchmark.methods._policy:train_main",
        "Train the SAC agent (protocol 3) on the train split from a method config.",
    ),
    ("train", "ppo-track"): (
        "contirob_gym.tracking.ppo:main",
        "Train PPO on ContinuumTrack-v0 over a robot's train trajectories (dataset v1).",
    ),
    ("train", "regressor"): (
        "contirob_gym.benchmark.methods.amortised:main",
        "Train the supervised coefficient regressor (one model per training seed).",
    ),
    ("track",): (
        "contirob_gym.tracking.board:main",
        "Run the tracking leaderboard (trackers through the test trajectories) or --check it.",
    ),
    ("tune",): (
        "contirob_gym.benchmark.tuning:main",
        "Tune a method's settings on the val split with seeded Optuna TPE (study stored).",
    ),
    ("tune-ppo",): (
        "contirob_gym.benchmark.methods.ppo:tune_main",
        "Alias of 'contirob tune' for a PPO config on its task, with shorter trainings.",
    ),
    ("leaderboard",): (
        "contirob_gym.leaderboard:main",
        "Regenerate the leaderboard tables from the committed raw results.",
    ),
    ("verify",): (
        "contirob_gym.protocols.protocol3.verify:main",
        "Re-evaluate a seeded sample of a protocol-3 raw file's rows independently of the run.",
    ),
    ("report",): (
        "contirob_gym.report:main",
        "Write the PNG figures of a run folder.",
    ),
    ("view",): (
        "contirob_gym.viewer:main",
        "Serve the interactive backbone viewer on 127.0.0.1.",
    ),
}


#: Command words -> ``"module:function"`` returning the command's parser, for commands whose entry
#: module is slow to import (the parser module imports only the standard library and yaml).
PARSERS: dict[tuple[str, ...], str] = {
    ("bench", "physics"): "contirob_gym.commands.bench:bench_physics_parser",
    ("bench", "control"): "contirob_gym.commands.bench:bench_control_parser",
    ("run",): "contirob_gym.commands.benchmark:run_parser",
    ("train", "ppo"): "contirob_gym.commands.benchmark:train_policy_parser",
    ("train", "sac"): "contirob_gym.commands.benchmark:train_policy_parser",
    ("train", "regressor"): "contirob_gym.commands.benchmark:train_regressor_parser",
    ("tune-ppo",): "contirob_gym.commands.benchmark:tune_ppo_parser",
    ("verify",): "contirob_gym.commands.verify:verify_parser",
}


def _entry(target: str) -> Any:
    """The object a ``"module:function"`` string names."""
    module_name, func_name = target.split(":")
    return getattr(importlib.import_module(module_name), func_name)


HELP_WORDS = frozenset({"-h", "--help", "help"})
VERSION_WORDS = frozenset({"-V", "--version"})


def _version() -> str:
    from contirob_gym import __version__

    return f"contirob-gym {__version__}"


def _groups() -> dict[str, list[tuple[str, ...]]]:
    """First word -> its multi-word commands (``bench`` -> ``bench kinematics``, ...)."""
    out: dict[str, list[tuple[str, ...]]] = {}
    for key in COMMANDS:
        if len(key) > 1:
            out.setdefault(key[0], []).append(key)
    return out


def _table(keys: Sequence[tuple[str, ...]]) -> list[str]:
    width = max(len(" ".join(k)) for k in keys)
    return [f"  {' '.join(k):<{width}}  {COMMANDS[k][1]}" for k in keys]


def _usage() -> str:
    lines = ["usage: contirob COMMAND [ARGS...]", "       contirob --version", "", "commands:"]
    lines += _table(list(COMMANDS))
    lines.append("")
    lines.append("Run 'contirob COMMAND --help' for a command's options.")
    return "\n".join(lines)


def _group_usage(group: str) -> str:
    """Help of a command group: its sub-commands."""
    keys = _groups()[group]
    words = "|".join(k[1] for k in keys)
    lines = [f"usage: contirob {group} {{{words}}} [ARGS...]", "", f"{group} commands:"]
    lines += _table(keys)
    lines.append("")
    lines.append(f"Run 'contirob {group} COMMAND --help' for a command's options.")
    return "\n".join(lines)


def _resolve(argv: Sequence[str]) -> tuple[tuple[str, ...], list[str]]:
    for n in (2, 1):
        key = tuple(argv[:n])
        if len(key) == n and key in COMMANDS:
            return key, list(argv[n:])
    raise KeyError(" ".join(argv[:2]))


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``contirob`` console script."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in HELP_WORDS:
        print(_usage())
        return 0
    if argv[0] in VERSION_WORDS:
        print(_version())
        return 0
    try:
        key, rest = _resolve(argv)
    except KeyError:
        group = argv[0] if argv[0] in _groups() else None
        if group is not None and len(argv) > 1 and argv[1] in HELP_WORDS:
            print(_group_usage(group))  # 'contirob bench --help': the group's sub-commands
            return 0
        if group is not None and len(argv) == 1:
            print(f"contirob: {group!r} needs a sub-command\n", file=sys.stderr)
            print(_group_usage(group), file=sys.stderr)
            return 2
        print(f"contirob: unknown command {' '.join(argv[:2])!r}\n", file=sys.stderr)
        print(_group_usage(group) if group else _usage(), file=sys.stderr)
        return 2
    prog = "contirob " + " ".join(key)
    if key in PARSERS:  # --help and a bad option exit here, before the work is imported
        _entry(PARSERS[key])(prog).parse_args(rest)
    target, _ = COMMANDS[key]
    module_name, func_name = target.split(":")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        if exc.name and module_name.startswith(exc.name):
            print(
                f"contirob: command {' '.join(key)!r} is not available in this build",
                file=sys.stderr,
            )
            return 2
        raise
    func = getattr(module, func_name)
    return int(func(rest, prog=prog) or 0)


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
