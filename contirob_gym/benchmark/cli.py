"""``contirob run`` and ``contirob train ppo``: the benchmark's command-line entry points.

Their parsers are in :mod:`contirob_gym.commands.benchmark` (cheap to import, so ``--help``
answers without the runner); this module also holds the dataclass-to-parser helper of the
baseline scripts (:func:`parse_dataclass_args`).
"""

from __future__ import annotations

import argparse
import dataclasses
import shlex
import sys
import types
import typing
from collections.abc import Callable
from pathlib import Path

from contirob_gym._config_io import resolve_config
from contirob_gym.benchmark.config import (
    ConfigError,
    load_benchmark_config,
    method_config_for_command,
)
from contirob_gym.benchmark.summary import read_curves, results_table, timing_table
from contirob_gym.commands.benchmark import run_parser, train_ppo_parser

#: Words a boolean option accepts (compared case-insensitively).
TRUE_WORDS = ("true", "1", "yes")
FALSE_WORDS = ("false", "0", "no")
#: Words an optional (``X | None``) option accepts for ``None`` (compared case-insensitively).
NONE_WORDS = ("none", "null")

_T = typing.TypeVar("_T")


def parse_bool(text: str) -> bool:
    """``true``/``1``/``yes`` -> True, ``false``/``0``/``no`` -> False (any case); else an error."""
    word = text.strip().lower()
    if word in TRUE_WORDS:
        return True
    if word in FALSE_WORDS:
        return False
    raise argparse.ArgumentTypeError(
        f"expected one of {'/'.join(TRUE_WORDS + FALSE_WORDS)} (any case), got {text!r}"
    )


def _scalar_parser(tp: type) -> tuple[Callable[[str], typing.Any], str]:
    """Text -> value for a scalar field type, and its metavar."""
    if tp is bool:
        return parse_bool, "BOOL"
    if tp in (int, float, str):

        def parse(text: str, tp: type = tp) -> typing.Any:
            try:
                return tp(text)
            except ValueError:
                raise argparse.ArgumentTypeError(
                    f"expected {'an' if tp is int else 'a'} {tp.__name__}, got {text!r}"
                ) from None

        return parse, tp.__name__.upper()
    if tp is Path:
        return Path, "PATH"
    raise TypeError(f"unsupported field type {tp!r}")


def _field_parser(tp: typing.Any) -> tuple[Callable[[str], typing.Any], str]:
    """Text -> value for a field annotation (a scalar, or ``scalar | None``), and its metavar."""
    origin = typing.get_origin(tp)
    if origin is typing.Union or origin is types.UnionType:
        args = typing.get_args(tp)
        inner = [a for a in args if a is not type(None)]
        if len(inner) != 1 or len(args) != 2:
            raise TypeError(f"unsupported field type {tp!r}: only X or X | None")
        parse, metavar = _scalar_parser(inner[0])

        def optional(text: str) -> typing.Any:
            return None if text.strip().lower() in NONE_WORDS else parse(text)

        return optional, f"{metavar}|none"
    return _scalar_parser(tp)


def dataclass_parser(
    cls: type, doc: str | None = None, prog: str | None = None
) -> argparse.ArgumentParser:
    """The parser of :func:`parse_dataclass_args` (one ``--name`` option per init field).

    Field types: ``bool`` (``true/false``, ``1/0``, ``yes/no``, any case; ``--name`` alone is
    true), ``int``, ``float``, ``str``, ``Path``, and each of them ``| None`` (``none`` or
    ``null`` for ``None``). Fields without a default are required options.

    Raises
    ------
    TypeError
        A field of another type (naming the field).
    """
    parser = argparse.ArgumentParser(prog=prog, description=(doc or "").split("\n\n")[0])
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        try:
            parse, metavar = _field_parser(hints[f.name])
        except TypeError as exc:
            raise TypeError(f"{cls.__name__}.{f.name}: {exc}") from None
        kwargs: dict[str, typing.Any] = {"type": parse, "metavar": metavar}
        if hints[f.name] is bool:
            kwargs.update(nargs="?", const=True)
        if f.default is not dataclasses.MISSING:
            kwargs["default"] = f.default
        elif f.default_factory is not dataclasses.MISSING:
            kwargs["default"] = f.default_factory()
        else:
            kwargs["required"] = True
        text = str(f.metadata.get("help", "")).replace("%", "%%")
        if "default" in kwargs:
            text += f" (default: {kwargs['default']})".replace("%", "%%")
        parser.add_argument(f"--{f.name}", help=text.strip(), **kwargs)
    return parser


def parse_dataclass_args(cls: type[_T], doc: str | None, argv: list[str] | None = None) -> _T:
    """Parse the command line into dataclass ``cls``; each field's ``metadata["help"]`` and
    default become its ``--name`` option (the baseline scripts' config dataclasses).

    See :func:`dataclass_parser` for the accepted field types; a bad value exits with status 2
    and argparse's message naming the option.
    """
    return cls(**vars(dataclass_parser(cls, doc).parse_args(argv)))


def run_main(argv: list[str], prog: str = "contirob run") -> int:
    """Run a benchmark config; exit code 0 when every trial succeeded, 1 with failures, 2 on a
    bad config, a damaged results store or a run folder in use by another run."""
    parser = run_parser(prog)
    args = parser.parse_args(argv)
    if args.workers < 1:
        parser.error(f"--workers must be >= 1, got {args.workers}")
    try:
        config = load_benchmark_config(resolve_config(args.config, "benchmark"))
    except ConfigError as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return 2
    from contirob_gym.benchmark.run import RunFolderBusyError, run_benchmark
    from contirob_gym.benchmark.store import RunStoreError

    out = args.out or Path("runs") / config.name
    command = shlex.join([*prog.split(), *argv])
    try:
        outcome = run_benchmark(
            config, out, args.executor, args.workers, command, progress=not args.no_progress,
            wait=args.wait,
        )  # fmt: skip
    except (RunStoreError, RunFolderBusyError) as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return 2
    print()
    print(f"## {config.name}: {config.task}/{config.split}, budget {config.budget}")
    print()
    curves = read_curves(outcome.store_path) if config.protocol >= 2 else None
    print(results_table(outcome.rows, protocol=config.protocol, curves=curves,
                        budgets=config.budgets))  # fmt: skip
    print()
    print(timing_table(outcome.rows))
    print()
    print(
        f"{len(outcome.rows)} trials in {outcome.store_path} ({outcome.ran} run now, "
        f"{outcome.skipped} already stored, {outcome.failed} failed)"
    )
    if outcome.failed:
        print(
            f"{prog}: {outcome.failed} trial(s) failed; tracebacks are in the 'error' column of "
            f"the trials table of {outcome.store_path}",
            file=sys.stderr,
        )
        return 1
    return 0


def train_ppo_main(argv: list[str], prog: str = "contirob train ppo") -> int:
    """Train the PPO agent of a method config on the train split (files written beside it)."""
    parser = train_ppo_parser(prog)
    args = parser.parse_args(argv)
    found = method_config_for_command(args.config, prog, out=args.out)
    if found is None:
        return 2
    path, entry = found
    if entry.method != "ppo":
        print(f"{prog}: {path}: method must be 'ppo', got {entry.method!r}", file=sys.stderr)
        return 2
    from contirob_gym.benchmark.methods.ppo import train

    paths = train(entry, path, timesteps=args.timesteps, progress=not args.no_progress)
    for kind, path in paths.items():
        print(f"{kind}: {path}")
    return 0
