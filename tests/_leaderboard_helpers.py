"""Helpers shared by the leaderboard tests of both protocols (``test_leaderboard.py``,
``test_leaderboard_v2.py``); the ``board`` fixture is in ``conftest.py``."""

from __future__ import annotations

import csv
import shutil
from collections.abc import Callable
from pathlib import Path

import pytest
import yaml

from contirob_gym.benchmark import RunStore, load_benchmark_config, plan_trials, run_benchmark
from contirob_gym.benchmark.runner import TrialResult
from contirob_gym.leaderboard import RawResultsError, generate, main

ROOT = Path(__file__).resolve().parent.parent
METHODS = ROOT / "configs" / "methods"


def run_tiny(folder: Path, cfg: dict, protocol: int, failed: int = 0) -> Path:
    """Run the benchmark config ``cfg`` serially (seconds for a tiny one).

    Parameters
    ----------
    folder : Path
        Where the config is written (``<name>.yaml``) and the run folder made
        (``run-<name>``).
    cfg : dict
        The benchmark config (its ``name`` names the files).
    protocol : int
        The protocol the config must resolve to.
    failed : int
        Extra trials stored as failures (repeats 100, 101, ... of the first planned trial).

    Returns
    -------
    Path
        The run folder.
    """
    name = cfg["name"]
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}.yaml"
    path.write_text(yaml.safe_dump(cfg))
    config = load_benchmark_config(path)
    assert config.protocol == protocol
    run_dir = folder / f"run-{name}"
    run_benchmark(config, run_dir, "serial", 1, f"contirob run {name}.yaml", progress=False)
    if failed:
        spec = plan_trials(config)[0]
        with RunStore(run_dir / "results.sqlite") as store:
            for k in range(failed):
                bad = type(spec)(**{**spec.__dict__, "repeat": 100 + k})
                err = "Traceback (most recent call last):\n  ...\nRuntimeError: solver diverged"
                store.write(bad, TrialResult(key=bad.key, status="failed", error=err))
    return run_dir


def first_data_line(path: Path) -> int:
    """The (1-based) line of the first trial row of a raw file."""
    lines = path.read_text().splitlines()
    return next(i for i, ln in enumerate(lines, 1) if not ln.startswith("#")) + 1


def rewrite(path: Path, line: int, col: str, value: str) -> None:
    """Set column ``col`` (named by the file's header row) of (1-based) ``line`` of a raw file."""
    lines = path.read_text().splitlines()
    header = next(csv.reader([lines[first_data_line(path) - 2]]))
    row = next(csv.reader([lines[line - 1]]))
    row[header.index(col)] = value
    lines[line - 1] = ",".join(row)
    path.write_text("\n".join(lines) + "\n")


def check_regeneration(root: Path, page: Path, capsys: pytest.CaptureFixture) -> str:
    """Check that regenerating ``root`` is byte-identical and that ``--check`` passes, then edit
    ``page`` and check that ``--check`` fails; returns what the failing check printed."""
    assert generate(root) == generate(root)
    assert main(["--root", str(root)]) == 0
    before = page.read_bytes()
    assert main(["--root", str(root)]) == 0 and page.read_bytes() == before
    assert main(["--root", str(root), "--check"]) == 0
    page.write_text(page.read_text().replace("cmaes", "cma-es"))
    assert main(["--root", str(root), "--check"]) == 1
    return capsys.readouterr().err


def check_malformed(
    root: Path, path: Path, line: int, col: str, value: str, message: str, capsys
) -> None:
    """Set ``col`` of ``line`` of the raw file ``path`` to ``value`` and check that generating
    ``root`` fails with ``message``, named as ``path:line:``, and ``main`` with status 2."""
    rewrite(path, line, col, value)
    with pytest.raises(RawResultsError, match=message) as err:
        generate(root)
    assert str(err.value).startswith(f"{path}:{line}:")
    assert main(["--root", str(root)]) == 2
    assert f"{path}:{line}:" in capsys.readouterr().err


def check_copy_counts_once(
    root: Path, name: str, rows: Callable[[Path], object], pick: Callable[[Path], int], value: str
) -> None:
    """Copy ``raw/<name>.csv`` to ``raw/<name>-copy.csv`` and check that the generated ``rows``
    stay the same (the same trial in two files counts once); then set the evaluations of the
    copy's line ``pick(copy)`` to ``value`` and check that generating names the other copy."""
    before = rows(root)
    copy = root / "raw" / f"{name}-copy.csv"
    shutil.copy(root / "raw" / f"{name}.csv", copy)
    assert rows(root) == before
    line = pick(copy)
    rewrite(copy, line, "evaluations", value)
    message = f"{name}.csv:{line}: trial .* other \\['evaluations'\\]"
    with pytest.raises(RawResultsError, match=message):
        generate(root)
