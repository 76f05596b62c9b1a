"""Parsers of ``contirob run``, ``train ppo|sac``, ``train regressor`` and ``tune-ppo``.

Used by :mod:`contirob_gym.benchmark.cli`, :mod:`contirob_gym.benchmark.methods.amortised`,
:mod:`contirob_gym.benchmark.methods._policy` and :mod:`contirob_gym.benchmark.tuning`, which
import the runner and the methods.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from contirob_gym._cli_text import DEFAULT_WORKERS
from contirob_gym._config_io import add_config_arguments

#: The executors of ``contirob run`` (the keys of ``contirob_gym.benchmark.executors.EXECUTORS``,
#: which imports the runner; a test holds the two equal).
EXECUTOR_NAMES = ("process", "ray", "serial")


def run_parser(prog: str = "contirob run") -> argparse.ArgumentParser:
    """The parser of ``contirob run CONFIG``."""
    parser = argparse.ArgumentParser(
        prog=prog,
        description="Run a benchmark config through the shared runner. Rerunning the same "
        "command resumes: only the missing (or failed) trials run. One run at a time writes a "
        "run folder: while a run holds the folder's lock (OUT/run.lock), a second run into it "
        "stops at once with an error naming the holder's pid (exit code 2), or with --wait "
        "waits for it and then resumes. A results.sqlite that is not a database, or is "
        "damaged, is an error (exit code 2) that leaves the file as it was.",
    )
    parser.add_argument(
        "config",
        help="benchmark YAML file or shipped name, e.g. quick, paper, v2/paper "
        "('contirob configs benchmark' lists them)",
    )
    parser.add_argument(
        "--out", type=Path, default=None, help="run folder (default: runs/<config name>)"
    )
    parser.add_argument(
        "--executor",
        choices=EXECUTOR_NAMES,
        default="process",
        help="where trials run (default: process); never changes a result",
    )
    parser.add_argument(
        "--workers",
        type=int,
        default=DEFAULT_WORKERS,
        help=f"parallel workers (default: {DEFAULT_WORKERS}); never changes a result",
    )
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    parser.add_argument(
        "--wait",
        action="store_true",
        help="if another run is writing the run folder, wait for it to end and then resume "
        "(default: stop at once with an error)",
    )
    return parser


#: The RL methods of ``contirob train <method> CONFIG``, with a shipped config as example.
POLICY_METHODS = {"ppo": ("PPO", "ppo, ppo-paper"), "sac": ("SAC", "protocol3/sac-paper")}


def train_policy_parser(prog: str = "contirob train ppo") -> argparse.ArgumentParser:
    """The parser of ``contirob train ppo|sac CONFIG`` (the method is the last word of
    ``prog``)."""
    word = prog.split()[-1]
    name, example = POLICY_METHODS.get(word, (word.upper(), word))
    parser = argparse.ArgumentParser(
        prog=prog,
        description=f"Train {name} on the train split of the config's task, one model per "
        "training seed (models[i] with train.seed + i); writes each model, its training curve "
        "(CSV) and its training record (JSON) beside the config. A shipped config of an "
        "installed package is first copied into --out (default: the current folder).",
    )
    add_config_arguments(parser, example, "train")
    parser.add_argument(
        "--timesteps",
        type=int,
        default=None,
        help="override train.total_timesteps (for smoke tests)",
    )
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    return parser


def train_ppo_parser(prog: str = "contirob train ppo") -> argparse.ArgumentParser:
    """The parser of ``contirob train ppo CONFIG`` (:func:`train_policy_parser`)."""
    return train_policy_parser(prog)


def train_regressor_parser(prog: str = "contirob train regressor") -> argparse.ArgumentParser:
    """The parser of ``contirob train regressor CONFIG``."""
    parser = argparse.ArgumentParser(
        prog=prog,
        description="Train the regressor of a method config on its task's train split (early "
        "stopping on val), one model per train.seeds entry; writes each model and its "
        "<model stem>.training.json beside the config. Given a nearest-neighbour config, "
        "records the time to build its look-up table in its cost_file.",
    )
    add_config_arguments(parser, "regressor", "train")
    parser.add_argument(
        "--epochs", type=int, default=None, help="override train.epochs (for smoke tests)"
    )
    return parser


def tune_ppo_parser(prog: str = "contirob tune-ppo") -> argparse.ArgumentParser:
    """The parser of ``contirob tune-ppo CONFIG``."""
    parser = argparse.ArgumentParser(
        prog=prog,
        description="Tune PPO's learning_rate, n_steps, ent_coef and max_step on the val split "
        "(never test): 'contirob tune CONFIG --task <its task> --repeats 1' with these options. "
        "Each Optuna trial (seeded TPE; trial 0 the config's own settings, kept unless a trial "
        "beats it by more than 0.001) trains one model for --timesteps on the train split and "
        "scores it by the mean log10(fitness / optimum) over --targets val shapes at --budget. "
        "The study is stored in <config dir>/tuned/<task>/<stem>.study.sqlite (rerunning "
        "continues it); the best settings are written to <config dir>/tuned/<task>/<stem>.yaml "
        "at full training length, to be retrained with 'contirob train ppo' (three seeds).",
    )
    add_config_arguments(parser, "ppo-paper (protocol 2, with models)", "tune")
    parser.add_argument(
        "--trials", type=int, default=8, help="Optuna trials in the study (default: 8)"
    )
    parser.add_argument(
        "--timesteps",
        type=int,
        default=None,
        help="training per trial (default: total_timesteps / 10)",
    )
    parser.add_argument("--targets", type=int, default=20, help="first N val targets (default: 20)")
    parser.add_argument(
        "--budget", type=int, default=200, help="evaluations per run (default: 200)"
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the sampler (default: 0)")
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bars")
    return parser
