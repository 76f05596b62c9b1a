"""The shared vocabulary of the ``contirob`` sub-commands: plain help text, the default worker
count, the robot names and deprecated option spellings.

A module docstring is written for the documentation site (reStructuredText roles and literals:
``:func:`x` ``, double backticks); ``--help`` shows plain text: its first paragraph, whole, with
the markup taken out. Every command spells one concept one way (``--repeats N`` for how many
timing passes or seeds, ``--repeat I`` for which one, ``--robot one_segment`` as the dataset
names the robots, ``--workers`` defaulting to :data:`DEFAULT_WORKERS`); an old spelling stays
accepted as a hidden option that warns on stderr (:func:`add_deprecated_alias`). This module
imports only the standard library, so that a parser built from it answers ``--help`` at once.
"""

from __future__ import annotations

import argparse
import re
import sys
from collections.abc import Sequence
from typing import Any

_ROLE = re.compile(r":[a-z]+:`~?([^`<]*?)(?:\s*<[^>]*>)?`")
_LITERAL = re.compile(r"``([^`]*)``")

#: Default of every ``--workers`` option (processes; a result never depends on it).
DEFAULT_WORKERS = 2
#: The robots as the datasets name them (``contirob_gym.datasets.ROBOTS``), the only spelling
#: of every ``--robot`` option.
ROBOT_NAMES = ("one_segment", "two_segment")
#: Old ``--robot`` spellings -> the dataset's name (accepted with a warning).
OLD_ROBOT_NAMES = {"one": "one_segment", "two": "two_segment"}


def plain(text: str) -> str:
    """``text`` without reStructuredText roles and literals (``:func:`~a.b` `` -> ``a.b``,
    double-backticked literals -> their text), its lines joined by single spaces."""
    text = _ROLE.sub(lambda m: m.group(1).strip(), text)
    text = _LITERAL.sub(r"\1", text)
    return " ".join(text.split())


def doc_summary(doc: str | None) -> str:
    """The first paragraph of a module docstring as plain text (``""`` without a docstring)."""
    if not doc:
        return ""
    return plain(doc.strip().split("\n\n")[0])


def deprecated(old: str, new: str, prog: str = "contirob") -> None:
    """Tell the user on stderr that ``old`` is an old spelling of ``new`` (the message of
    Python 3.13's ``add_argument(deprecated=True)``, with the new spelling)."""
    print(f"{prog}: warning: {old} is deprecated; use {new}", file=sys.stderr)


class _DeprecatedAlias(argparse.Action):
    """Store the value under the new option's ``dest`` after a deprecation warning."""

    def __init__(self, option_strings: Sequence[str], dest: str, new: str, **kwargs: Any) -> None:
        self.new = new
        super().__init__(option_strings, dest, **kwargs)

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: Any,
        option_string: str | None = None,
    ) -> None:
        deprecated(f"option {option_string!r}", f"{self.new!r}", parser.prog)
        setattr(namespace, self.dest, values)


def add_deprecated_alias(
    parser: argparse.ArgumentParser, old: str, new: str, dest: str, **kwargs: Any
) -> None:
    """Accept option ``old`` as a hidden, deprecated spelling of option ``new`` (same ``dest``;
    ``kwargs`` such as ``type`` as for ``new``): it works, warns, and is not in ``--help``."""
    parser.add_argument(
        old,
        action=_DeprecatedAlias,
        new=new,
        dest=dest,
        default=argparse.SUPPRESS,
        help=argparse.SUPPRESS,
        **kwargs,
    )


def robot_name(text: str) -> str:
    """An argparse ``type`` for ``--robot``: the dataset's name; ``one``/``two`` are accepted
    with a warning and mapped to ``one_segment``/``two_segment``."""
    if text in OLD_ROBOT_NAMES:
        deprecated(f"--robot {text}", f"--robot {OLD_ROBOT_NAMES[text]}")
        return OLD_ROBOT_NAMES[text]
    return text
