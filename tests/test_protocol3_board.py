"""Protocol 3's board end to end: seen-objective curves, export, pages, --check, ranks, verify.

Two tiny protocol-3 runs (``configs/benchmark/protocol3/tiny.yaml``: paper, 2 targets, budget
20; ``tiny-noisy.yaml``: noisy, 3 targets, budget 200, a tuned row and an amortised one) are run
through the CLI with isolated trials, exported into a temporary leaderboards folder and turned
into pages; the checks then corrupt pages and raw files, build a tie by hand, and verify a raw
file through ``contirob verify``.
"""

from __future__ import annotations

import gzip
from pathlib import Path

import numpy as np
import pytest

from contirob_gym.benchmark.observer import CountedProblem
from contirob_gym.benchmark.runner import TrialSpec, make_problem
from contirob_gym.cli import main
from contirob_gym.leaderboard._common import RawResultsError
from contirob_gym.protocols.protocol3 import board, raw
from contirob_gym.protocols.protocol3.scoring import score_trials
from contirob_gym.protocols.protocol3.tasks import TASKS

CONFIGS = Path(__file__).resolve().parents[1] / "configs" / "benchmark" / "protocol3"


def _run(tmp: Path, config: str) -> Path:
    out = tmp / config
    assert main(["run", str(CONFIGS / f"{config}.yaml"), "--out", str(out), "--no-progress"]) == 0
    return out


@pytest.fixture(scope="module")
def root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A leaderboards folder with both tiny runs exported and their pages generated."""
    tmp = tmp_path_factory.mktemp("protocol3-board")
    lb = tmp / "leaderboards"
    for config in ("tiny", "tiny-noisy"):
        board.export(_run(tmp, config), lb)
    written, problems = board.generate(lb)
    assert problems == []
    assert {p.name for p in written} == {"paper.md", "paper.csv", "noisy.md", "noisy.csv",
                                         "README.md"}  # fmt: skip
    return lb


def _noisy_spec() -> TrialSpec:
    return TrialSpec(label="random", method="random", settings={}, task="noisy", split="test",
                     target_index=0, target_id=str(TASKS["noisy"].targets("test").ids[0].item()),
                     repeat=0, budget=50, entropy=(0,), config_hash="x", protocol=3)  # fmt: skip


def test_counter_records_the_seen_fitness_beside_the_truth() -> None:
    """On a noisy task the curve's points are the truth's, and the seen values are the
    reading's fitness of the same candidates: non-increasing, one per point."""
    problem, _, truth = make_problem(_noisy_spec())
    assert truth is not None
    counted = CountedProblem(problem, 50, truth=truth)
    rng = np.random.default_rng(0)
    lo, hi = problem.space.lower, problem.space.upper
    counted.evaluate(lo + (hi - lo) * rng.random((50, lo.size)))
    assert len(counted.seen_curve) == len(counted.curve) > 1
    assert np.all(np.diff(counted.seen_curve) <= 0)
    assert counted.seen_curve[-1] == problem.evaluate_batch(counted.best_x[None]).fitness[0]
    truths = [p[1] for p in counted.curve]
    assert truths[-1] == truth.evaluate_batch(counted.best_x[None]).fitness[0]
    assert counted.seen_curve != truths  # the reading is not the truth


@pytest.mark.slow
def test_check_passes_then_fails_on_a_stale_page_or_an_orphan(root: Path) -> None:
    assert board.generate(root, check=True) == ([], [])
    assert board.leaderboard(root, check=True, echo=lambda s: None) == 0
    page = root / "protocol3" / "paper.md"
    text = page.read_text()
    page.write_text(text.replace("| 1 |", "| 2 |", 1))
    try:
        _, problems = board.generate(root, check=True)
        assert problems == [f"{page} is stale"]
        assert board.leaderboard(root, check=True, echo=lambda s: None) == 1
    finally:
        page.write_text(text)
    orphan = root / "protocol3" / "helical.md"
    orphan.write_text("old page\n")
    try:
        assert board.generate(root, check=True)[1] == [
            f"{orphan} has no raw results (its raw file was removed?)"
        ]
    finally:
        orphan.unlink()


@pytest.mark.slow
def test_a_corrupted_raw_file_fails_the_check(root: Path, tmp_path: Path) -> None:
    """A changed value makes the pages stale; a malformed one is an error naming file:line."""
    copy = tmp_path / "leaderboards"
    for path in root.rglob("*"):
        if path.is_file():
            (copy / path.relative_to(root)).parent.mkdir(parents=True, exist_ok=True)
            (copy / path.relative_to(root)).write_bytes(path.read_bytes())
    gz = copy / "raw" / "protocol3" / "protocol3-tiny.csv.gz"
    f = raw.read_raw(gz)
    row = next(r for r in f.rows if r["label"] == "random")
    n, fit, m1, m2 = row["curve"][-1]
    row["curve"][-1] = (n, fit * 10, m1 * 10, m2 * 10)  # a worse last point
    row["fitness"], row["mse1"], row["mse2"] = fit * 10, m1 * 10, m2 * 10
    raw.write_raw(gz, f.rows, ["corrupted"], f.invocations)
    _, problems = board.generate(copy, check=True)
    assert f"{copy / 'protocol3' / 'paper.md'} is stale" in problems
    text = gzip.decompress(gz.read_bytes()).decode().replace(repr(fit * 10), "x", 1)
    gz.write_bytes(gzip.compress(text.encode(), mtime=0))
    with pytest.raises(RawResultsError, match=r"protocol3-tiny\.csv\.gz:\d+: fitness must be"):
        board.generate(copy, check=True)


@pytest.mark.slow
def test_pages_regenerate_byte_for_byte(root: Path) -> None:
    texts = board.texts(root)
    assert texts == board.texts(root)
    assert all(p.read_text() == t for p, t in texts.items())
    index = (root / "protocol3" / "README.md").read_text()
    assert "| [paper](paper.md) | — | — |" in index  # budget 20 only: no row at 200 or 1000
    assert "| [noisy](noisy.md) | `gauss-newton`, `nearest-neighbour` | — |" in index


@pytest.mark.slow
def test_seen_curve_reaches_the_raw_file_and_scores_the_reading(root: Path) -> None:
    """The raw file's seen values end at the reading's fitness of the stored coefficients
    (recomputed by protocol-3 scoring), so every rung is scored on what the method saw."""
    f = raw.read_raw(root / "raw" / "protocol3" / "protocol3-tiny-noisy.csv.gz")
    ok = [r for r in f.rows if r["status"] == "ok"]
    s = score_trials("noisy", "test", [r["target_id"] for r in ok],
                     [r["fitness"] for r in ok], [r["mse1"] for r in ok],
                     [r["mse2"] for r in ok], [r["coeffs"] for r in ok],
                     [r["evaluations"] for r in ok], [r["optimum"] for r in ok])  # fmt: skip
    seen_last = np.array([r["seen"][-1] for r in ok])
    np.testing.assert_allclose(seen_last, s.objective, rtol=1e-12)
    for r in ok:
        assert len(r["seen"]) == len(r["curve"])
        assert r["curve"][-1][1:] == (r["fitness"], r["mse1"], r["mse2"])
    assert (
        raw.read_raw(root / "raw" / "protocol3" / "protocol3-tiny.csv.gz").rows[0]["seen"] is None
    )


@pytest.mark.slow
def test_noisy_page_scores_estimation_apart_and_tuned_rows_at_their_rung(root: Path) -> None:
    text = (root / "protocol3" / "noisy.md").read_text()
    assert "median log10(f/f*) on the reading [95% CI] | success (reading) | est. RMS mm (truth)" \
        " | est. solved" in text  # fmt: skip
    assert (
        text.count("Estimation floor (the in-box optimum of each reading, scored on the truth)")
        == 3
    )
    sections = text.split("## Budget ")
    assert [s.split(" ")[0] for s in sections[1:]] == ["20", "50", "200"]
    for s in sections[1:]:
        assert ("cmaes-tuned (tuned at 200)" in s) == s.startswith("200 ")
    assert "Jacobian cost** (evaluations per residual Jacobian, per K)" in text
    paper = (root / "protocol3" / "paper.md").read_text()
    assert "est. RMS" not in paper and "Estimation floor" not in paper
    rows = (root / "protocol3" / "noisy.csv").read_text().splitlines()
    nn = [r for r in rows if ",nearest-neighbour," in r]
    assert len(nn) == 3 and all(",label evaluations," in r for r in nn)
    costs, _ = board.label_costs()
    if costs is not None:  # the measured labels of the noisy task's train split (dataset v0)
        want = costs["v0/one_segment/K3/train"].evaluations(board.jacobian_cost(3))
        head = rows[0].split(",")
        values = dict(zip(head, nn[0].split(","), strict=True))
        assert float(values["train_evaluations"]) == pytest.approx(want, rel=1e-9)
        assert float(values["train_evaluations_per_target"]) == pytest.approx(want / 200, rel=1e-9)
    else:
        assert "label costs not measured yet" in text


def _trial(label: str, target: str, optimum: float, fitness: float, mse1: float) -> board.Trial:
    return board.Trial(label=label, method="random", target_id=target, status="ok", budget=20,
                       own_budget=False, budgeted=True, optimum=optimum, evaluations=20,
                       curve=[(10, fitness, mse1, fitness - mse1)])  # fmt: skip


def _rows(task, ids, f, m1, factors: dict[str, list[float]]) -> list[board.BoardRow]:
    out = []
    for label, fac in factors.items():
        trials = [_trial(label, t, f[i], f[i] * fac[i], m1[i]) for i, t in enumerate(ids)]
        row = board.rung_rows(task, "test", trials, 20)
        assert row is not None
        out.append(row)
    return out


def test_rows_the_data_cannot_tell_apart_share_a_rank() -> None:
    """Rows whose per-target results at the optimum differ by a few percent, in overlapping
    intervals, tie at rank 1; a row 10 x above it ranks third; a row without any point before
    the rung scores nothing and counts as unsuccessful; medians 0.004 decade apart whose
    intervals do not overlap do not tie."""
    task = TASKS["paper"]
    shapes = task.targets("test")
    opt = shapes.optimum(task.K)
    ids = [str(v.item()) for v in shapes.ids[:6]]
    f, m1 = np.asarray(opt.fitness)[:6], np.asarray(opt.mse1)[:6]
    rows = _rows(task, ids, f, m1, {
        "b-near-optimum": [1.0, 1.05, 1.0, 1.1, 1.02, 1.0],
        "a-near-optimum": [1.03, 1.0, 1.08, 1.0, 1.0, 1.04],
        "c-ten-x": [10.0] * 6,
    })  # fmt: skip
    late = [
        board.Trial(label="d-late", method="random", target_id=t, status="ok", budget=50,
                    own_budget=False, budgeted=True, optimum=f[i], evaluations=50,
                    curve=[(21, f[i], m1[i], f[i] - m1[i])])
        for i, t in enumerate(ids)
    ]  # fmt: skip
    assert board.rung_rows(task, "test", late, 50) is not None
    d = board.rung_rows(task, "test", late, 20)
    assert d is not None
    ranked = board.rank([*rows, d])
    assert {r.label: r.rank for r in ranked} == {
        "a-near-optimum": 1, "b-near-optimum": 1, "c-ten-x": 3, "d-late": 4
    }  # fmt: skip
    assert [r.label for r in ranked[2:]] == ["c-ten-x", "d-late"]
    assert ranked[0].success == ranked[1].success == 1.0 and ranked[2].success == 0.0
    assert ranked[3].median is None and ranked[3].success == 0.0
    apart = board.rank(_rows(task, ids, f, m1, {"x": [1.0] * 6, "y": [1.01] * 6}))
    assert [(r.label, r.rank) for r in apart] == [("x", 1), ("y", 2)]


@pytest.mark.slow
def test_contirob_verify_through_the_cli(root: Path, capsys: pytest.CaptureFixture) -> None:
    path = root / "raw" / "protocol3" / "protocol3-tiny.csv.gz"
    assert main(["verify", str(path), "--sample", "4"]) == 0
    out = capsys.readouterr().out
    assert "4 rows re-evaluated" in out and "4 verify, 0 mismatch" in out
    assert main(["verify", str(root / "nothing.csv")]) == 2
