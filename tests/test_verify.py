"""Protocol 3's raw rows (coefficients and curves) and ``contirob verify``, end to end.

A tiny protocol-3 run (configs/benchmark/protocol3/tiny.yaml: 2 targets, budget 20, random search
and Gauss-Newton, isolated trials) is exported to a raw file, read back exactly, verified, and
then corrupted row by row: every corruption must fail naming its row.
"""

from __future__ import annotations

import csv
import gzip
import io
from pathlib import Path

import pytest

from contirob_gym.benchmark.config import load_benchmark_config
from contirob_gym.benchmark.run import run_benchmark
from contirob_gym.benchmark.store import RunStore
from contirob_gym.leaderboard._common import RawResultsError
from contirob_gym.protocols.protocol3 import raw, verify

CONFIG = Path(__file__).resolve().parents[1] / "configs/benchmark/protocol3/tiny.yaml"


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[dict], list[dict]]:
    out = tmp_path_factory.mktemp("tiny")
    outcome = run_benchmark(load_benchmark_config(CONFIG), out, executor="serial", progress=False)
    assert outcome.failed == 0
    with RunStore(out / "results.sqlite", readonly=True) as store:
        rows, invocations = raw.run_rows(out, store)
    return out, rows, invocations


def _write(run: tuple, name: str) -> Path:
    out, rows, invocations = run
    return raw.write_raw(out / name, rows, ["protocol-3 raw results (test)"], invocations)


@pytest.mark.parametrize("name", ["raw.csv", "raw.csv.gz"])
def test_raw_round_trip_is_exact(run: tuple, name: str) -> None:
    _, rows, _ = run
    back = raw.read_raw(_write(run, name))
    assert len(back.rows) == len(rows) == 4
    by_key = {(r["label"], r["target_index"]): r for r in rows}
    for got in back.rows:
        want = by_key[(got["label"], got["target_index"])]
        assert got == want
        assert got["protocol"] == raw.PROTOCOL
        assert len(got["coeffs"]) == 6 and got["curve"][-1][1] == got["fitness"]


def test_gzip_bytes_depend_on_the_rows_only(run: tuple) -> None:
    a = _write(run, "a.csv.gz").read_bytes()
    b = _write(run, "b.csv.gz").read_bytes()
    assert a == b
    assert gzip.decompress(a) == _write(run, "c.csv").read_bytes()


def test_verify_passes_on_the_run(run: tuple, capsys: pytest.CaptureFixture) -> None:
    path = _write(run, "raw.csv")
    assert verify.main([str(path), "--sample", "100"]) == 0
    printed = capsys.readouterr().out
    assert "4 rows re-evaluated" in printed and "4 verify, 0 mismatch" in printed
    checks = verify.verify(path, sample=100)
    assert all(c.ok for c in checks)
    worst = max(abs(c.refit - c.fitness) / c.fitness for c in checks)
    assert worst < verify.FITNESS_RTOL  # torch twin vs numba: rounding only


def test_sample_is_seeded(run: tuple) -> None:
    path = _write(run, "raw.csv")
    first = [c.where for c in verify.verify(path, sample=2, seed=3)]
    assert first == [c.where for c in verify.verify(path, sample=2, seed=3)]
    assert len(first) == 2


def _corrupt(run: tuple, name: str, label: str, column: str, value: str) -> tuple[Path, int]:
    """A raw file whose row of ``label`` at target 0 has ``column`` set to ``value``."""
    path = _write(run, "clean.csv")
    lines = path.read_text().splitlines(keepends=True)
    head = next(i for i, ln in enumerate(lines) if not ln.startswith("#"))
    cols = next(csv.reader([lines[head]]))
    for i in range(head + 1, len(lines)):
        fields = next(csv.reader([lines[i]]))
        if fields[cols.index("label")] == label and fields[cols.index("target_index")] == "0":
            fields[cols.index(column)] = value
            buf = io.StringIO()
            csv.writer(buf, lineterminator="\n").writerow(fields)
            lines[i] = buf.getvalue()
            bad = path.with_name(name)
            bad.write_text("".join(lines))
            return bad, i + 1
    raise AssertionError(f"no row of {label} at target 0")


def _field(run: tuple, label: str, column: str) -> object:
    return next(r for r in run[1] if r["label"] == label and r["target_index"] == 0)[column]


@pytest.mark.parametrize(
    ("column", "change", "message"),
    [
        ("fitness", lambda v: repr(v * (1 + 1e-6)), "the coefficients re-evaluate to"),
        ("coeffs", lambda v: " ".join(repr(c + 1e-3) for c in v), "the coefficients re-evaluate"),
        ("optimum", lambda v: repr(v * 2), "is not the dataset's"),
        ("evaluations", lambda v: "21", "exceed the budget 20"),
        ("curve", lambda v: "1 1e-20 0.0 1e-20;" + raw.format_curve(v[-1:]), "curve increases"),
    ],
)
def test_verify_fails_on_a_corrupted_row(
    run: tuple, column: str, change, message: str, capsys: pytest.CaptureFixture
) -> None:
    label = "random"
    bad, line = _corrupt(
        run, f"bad-{column}.csv", label, column, change(_field(run, label, column))
    )
    assert verify.main([str(bad), "--sample", "100"]) == 1
    err = capsys.readouterr().err
    assert f"{bad}:{line} ({label}, " in err and message in err


@pytest.mark.parametrize(
    ("column", "value", "message"),
    [
        ("coeffs", "0.1 0.2", "coeffs has 2 values, expected 2K = 6"),
        ("coeffs", "0.1 nan 0 0 0 0", "coeffs must be finite"),
        ("curve", "3 0.1 0.05", "curve point 0 has 3 values"),
        ("curve", "5 0.2 0.1 0.1;5 0.1 0.05 0.05", "evaluations 5 must be >= 1 and increase"),
        ("curve", "", "an ok row needs curve"),
        ("protocol", "contirob-bench-v2", "is not 'contirob-bench-v3'"),
        ("fitness", "x", "fitness must be a number"),
    ],
)
def test_read_raw_names_file_and_line(run: tuple, column: str, value: str, message: str) -> None:
    bad, line = _corrupt(run, "bad.csv", "gauss-newton", column, value)
    with pytest.raises(RawResultsError, match=f"{bad}:{line}: .*{message}"):
        raw.read_raw(bad)
    assert verify.main([str(bad)]) == 2


def test_read_raw_refuses_another_header(tmp_path: Path) -> None:
    path = tmp_path / "v2.csv"
    path.write_text("protocol,task\ncontirob-bench-v2,paper\n")
    with pytest.raises(RawResultsError, match=r"v2.csv:1: header .* is not the contirob-bench-v3"):
        raw.read_raw(path)
