"""Every sub-command's ``--help`` is cheap and plain: it loads no heavy library (checked on
``sys.modules`` in a fresh process, not by timing), shows no reStructuredText markup, a whole
description, and a help text for every option. The option vocabulary is one: ``--repeats``,
the datasets' robot names, one ``--workers`` default; old spellings still work and warn."""

from __future__ import annotations

import json
import re
import subprocess
import sys

import pytest

from contirob_gym._cli_text import DEFAULT_WORKERS, doc_summary, plain
from contirob_gym.cli import COMMANDS, PARSERS, main

#: Libraries a ``--help`` must not import (each costs 0.2-1.5 s of a 0.5 s budget).
HEAVY = (
    "numba",
    "torch",
    "scipy.stats",
    "scipy.optimize",
    "stable_baselines3",
    "optuna",
    "pymoo",
    "matplotlib",
)

#: Commands whose ``--help`` still imports heavy libraries, because their entry module (owned
#: elsewhere) builds its parser after module-level imports of the model; each is fixed by moving
#: its parser into ``contirob_gym.commands`` and naming it in ``contirob_gym.cli.PARSERS``.
#: Strict: a fixed command fails here until it is taken off this list.
NOT_YET_CHEAP = {
    ("bench", "kinematics"): "contirob_gym.bench imports kinematics (numba) at module level",
    ("bench", "identify"): "contirob_gym.identify_bench imports kinematics (numba)",
    ("bench", "track"): "tracking.bench -> tracking.metrics -> datasets -> kinematics (numba)",
    ("bench", "prior"): "contirob_gym.priors imports kinematics (numba)",
    ("bench", "uncertainty"): "contirob_gym.uncertainty imports kinematics (numba)",
    ("generate-dataset",): "datasets.build imports kinematics (numba)",
    ("train", "ppo-track"): "tracking.ppo -> tracking.metrics -> datasets -> kinematics",
    ("track",): "tracking.board -> tracking.metrics -> datasets -> kinematics (numba)",
    ("tune",): "benchmark.tuning imports the runner and every method at module level",
    ("leaderboard",): "leaderboard -> raw_v2 -> reference -> datasets -> kinematics (numba)",
    ("report",): "report -> leaderboard.export -> ... -> datasets -> kinematics (numba)",
}

_PROBE = """
import contextlib, io, json, sys
from contirob_gym.cli import main
with contextlib.redirect_stdout(io.StringIO()):
    try:
        main({argv!r})
    except SystemExit:
        pass
print(json.dumps([m for m in {heavy!r} if m in sys.modules]))
"""


def _help(words: tuple[str, ...], capsys: pytest.CaptureFixture[str]) -> str:
    with pytest.raises(SystemExit) as stop:
        main([*words, "--help"])
    assert stop.value.code == 0
    return capsys.readouterr().out


def _commands_cheap_or_not() -> list:
    return [
        pytest.param(
            words,
            id=" ".join(words),
            marks=pytest.mark.xfail(reason=NOT_YET_CHEAP[words], strict=True)
            if words in NOT_YET_CHEAP
            else (),
        )
        for words in sorted(COMMANDS)
    ]


def test_plain_strips_roles_and_literals_and_joins_lines():
    assert plain(
        "``contirob run``: see :func:`~contirob_gym.identify` and\n  :class:`A <x.A>`."
    ) == ("contirob run: see contirob_gym.identify and A.")
    assert doc_summary("First line\ncontinues here.\n\nSecond paragraph.") == (
        "First line continues here."
    )
    assert doc_summary(None) == ""


@pytest.mark.parametrize("words", _commands_cheap_or_not())
def test_help_loads_no_heavy_library(words):
    probe = _PROBE.format(argv=[*words, "--help"], heavy=HEAVY)
    out = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, check=True, timeout=300
    )
    assert json.loads(out.stdout.strip().splitlines()[-1]) == []


@pytest.mark.parametrize("words", sorted(COMMANDS), ids=" ".join)
def test_help_is_plain_whole_and_every_option_has_a_help_text(words, capsys):
    text = _help(words, capsys)
    name = " ".join(words)
    assert "``" not in text and ":func:" not in text and ":class:" not in text, name
    cut = re.search(r"\w\.\.\.|\u2026", text)  # "two_..." (argparse's "[X ...]" is fine)
    assert cut is None, f"{name}: a help text is cut short"
    # the description: the paragraph after the usage, ending a sentence
    paragraphs = text.split("\n\n")
    description = " ".join(paragraphs[1].split())
    assert description[-1] in ".)", f"{name}: description ends mid-sentence: {description!r}"
    options = text[text.index("options:") :] if "options:" in text else ""
    # an option line ("  --name VALUE" or "  -x, --name") with nothing after it and no
    # continuation line indented below it has no help text
    lines = options.splitlines()
    for i, line in enumerate(lines):
        if re.fullmatch(r"  (-\w, )?--[\w-]+( [A-Z_{},.\[\]]+)*", line):
            following = lines[i + 1] if i + 1 < len(lines) else ""
            assert following.startswith(" " * 8), f"{name}: {line.strip()} has no help"


#: Commands whose ``--workers`` default is still another (their modules are owned elsewhere).
OTHER_WORKERS_DEFAULT: dict[tuple[str, ...], str] = {}


def test_every_workers_option_has_the_same_default(capsys):
    with_workers = [w for w in sorted(COMMANDS) if "--workers" in _help(w, capsys)]
    assert ("run",) in with_workers and ("bench", "control") in with_workers
    for words in with_workers:
        text = " ".join(_help(words, capsys).split())
        same = re.search(rf"--workers WORKERS [^-]*\(default: {DEFAULT_WORKERS}\)", text)
        assert bool(same) is (words not in OTHER_WORKERS_DEFAULT), words


def test_the_pre_parsed_commands_parse_as_their_main_does(capsys):
    """Each PARSERS entry is the parser its command's main builds: same options in --help."""
    from contirob_gym.cli import _entry

    for words, target in PARSERS.items():
        prog = "contirob " + " ".join(words)
        assert _help(words, capsys) == _entry(target)(prog).format_help()


def test_run_lists_exactly_the_runners_executors():
    from contirob_gym.benchmark.executors import EXECUTORS
    from contirob_gym.commands.benchmark import EXECUTOR_NAMES

    assert tuple(sorted(EXECUTORS)) == EXECUTOR_NAMES


def test_a_bad_option_of_a_pre_parsed_command_fails_before_the_work_is_imported():
    probe = _PROBE.format(argv=["run", "quick", "--workers", "x"], heavy=HEAVY)
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    assert "invalid int value: 'x'" in out.stderr
    assert json.loads(out.stdout.strip().splitlines()[-1]) == []


def test_old_spellings_still_work_and_warn(capsys):
    from contirob_gym.commands.bench import bench_physics_parser
    from contirob_gym.envs import bench as env_bench

    args = bench_physics_parser("p").parse_args(["--robot", "two"])
    assert args.robot == "two_segment"
    assert "--robot two is deprecated; use --robot two_segment" in capsys.readouterr().err
    assert bench_physics_parser("p").parse_args([]).robot == "one_segment"
    with pytest.raises(SystemExit):
        bench_physics_parser("p").parse_args(["--robot", "three"])
    assert "invalid choice: 'three'" in capsys.readouterr().err
    # a hidden alias sets the new option and says so; --help shows only the new spelling
    with pytest.raises(SystemExit) as stop:
        env_bench.main(["--rounds", "0"], "contirob bench env")
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert "option '--rounds' is deprecated; use '--repeats'" in err
    assert "--repeats must be >= 1" in err
    text = _help(("bench", "env"), capsys)
    assert "--repeats" in text and "--rounds" not in text


def test_robot_names_are_the_datasets():
    from contirob_gym import datasets
    from contirob_gym._cli_text import ROBOT_NAMES

    assert ROBOT_NAMES == datasets.ROBOTS
