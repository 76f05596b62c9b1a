"""``contirob leaderboard``: export of run databases, strict raw files, generated tables."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy import stats

from contirob_gym.benchmark import RunStore, load_benchmark_config, run_benchmark
from contirob_gym.leaderboard import RawResultsError, export_run, generate, main, read_raw
from contirob_gym.leaderboard.export import ExportError, load_training_cost
from contirob_gym.leaderboard.raw import COLUMNS
from contirob_gym.leaderboard.reference import first_reaching, reference
from tests._leaderboard_helpers import (
    METHODS,
    check_copy_counts_once,
    check_malformed,
    check_regeneration,
    first_data_line,
    rewrite,
    run_tiny,
)

ENV = "ContinuumFitSynthetic-v0"


def make_run(folder: Path, budget: int = 40, name: str = "tiny", failed: int = 0) -> Path:
    """A tiny protocol-1 synthetic run (seconds): random, NSGA-II, CMA-ES, least squares;
    ``failed`` extra trials stored as failures."""
    methods = [
        {"config": str(METHODS / "random.yaml"), "settings": {"batch": 10}},
        {"config": str(METHODS / "nsga2-paper.yaml"), "settings": {"pop_size": 8, "n_gen": 5}},
        {"config": str(METHODS / "cmaes.yaml")},
        {"config": str(METHODS / "least-squares.yaml")},
    ]
    cfg = {"name": name, "task": "synthetic", "protocol": 1, "split": "test", "targets": 3,
           "repeats": 2, "seed": 0, "budget": budget, "methods": methods}  # fmt: skip
    return run_tiny(folder, cfg, protocol=1, failed=failed)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    return make_run(tmp_path_factory.mktemp("runs"), failed=1)


def table_rows(root: Path) -> dict[tuple, dict]:
    text = generate(root)[root / f"{ENV}.csv"]
    return {(r["label"], r["budget"]): r for r in csv.DictReader(text.splitlines())}


# --- export --------------------------------------------------------------------------------------


def test_export_rows_sorted_deterministic_and_complete(run_dir, tmp_path):
    a = export_run(run_dir, tmp_path / "a")
    b = export_run(run_dir, tmp_path / "b")
    assert a.name == "tiny.csv" and a.read_bytes() == b.read_bytes()
    raw = read_raw(a)
    with RunStore(run_dir / "results.sqlite") as store:
        assert len(raw.rows) == len(store.trials())
    keys = [(r["label"], r["config_hash"], r["target_index"], r["repeat"]) for r in raw.rows]
    assert keys == sorted(keys)
    assert {r["env_id"] for r in raw.rows} == {ENV}
    assert raw.invocations and raw.invocations[0]["command"] == "contirob run tiny.yaml"
    assert "numpy" in raw.invocations[0]["versions"]
    failed = [r for r in raw.rows if r["status"] == "failed"]
    assert len(failed) == 1 and failed[0]["error"] == "RuntimeError: solver diverged"


def test_export_evals_to_2x_and_optimum_come_from_curve_and_dataset(run_dir, board):
    raw = read_raw(board / "raw" / "tiny.csv")
    ref = reference("synthetic", "test")
    with RunStore(run_dir / "results.sqlite") as store:
        trials = {t["key"]: t for t in store.trials()}
        for row in raw.rows:
            if row["status"] != "ok":
                continue
            assert row["optimum"] == ref.optimum_of(row["target_id"]) == 0.0
            key = f"{row['label']}/{row['target_id']}/{row['repeat']}/{row['config_hash']}"
            curve = store.curve(key)
            hits = [e for e, f, *_ in curve if f <= 2 * row["optimum"] + ref.success_atol]
            assert row["evals_to_2x"] == (hits[0] if hits else None)
            assert row["fitness"] == trials[key]["fitness"]
    ls = [r for r in raw.rows if r["label"] == "least-squares"]
    assert ls and all(r["evals_to_2x"] is not None and r["budget"] is None for r in ls)


def test_first_reaching():
    curve = [(1, 5.0), (4, 2.0), (9, 0.5)]
    assert first_reaching(curve, 2.0) == 4
    assert first_reaching(curve, 0.1) is None


def test_export_missing_folder_and_database(tmp_path, capsys):
    assert main(["--export", str(tmp_path / "nope"), "--root", str(tmp_path)]) == 2
    assert "not found" in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    with pytest.raises(ExportError, match=r"no results\.sqlite"):
        export_run(tmp_path / "empty", tmp_path)


def test_training_cost_json(tmp_path):
    good = tmp_path / "m.training.json"
    good.write_text(json.dumps({"timesteps": 4096, "wall_time_s": 1.5, "model_sha256": "ab"}))
    assert load_training_cost(good) == (4096, 1.5)
    with pytest.raises(ExportError, match="evaluated model"):
        load_training_cost(good, model_sha256="cd")
    bad = tmp_path / "bad.json"
    bad.write_text("{}")
    with pytest.raises(ExportError, match="timesteps"):
        load_training_cost(bad)


def test_training_cost_for_a_method_that_is_not_learned_is_refused(run_dir, tmp_path):
    with pytest.raises(ExportError, match="not learned"):
        export_run(run_dir, tmp_path, training_costs={"cmaes": (10, 1.0)})


# --- tables --------------------------------------------------------------------------------------


def test_regeneration_is_byte_identical_and_check_detects_staleness(board, capsys):
    assert "stale" in check_regeneration(board, board / f"{ENV}.md", capsys)


def test_header_states_the_protocol(board, run_dir):
    text = generate(board)[board / f"{ENV}.md"]
    ref = reference("synthetic", "test")
    with RunStore(run_dir / "results.sqlite") as store:
        inv = store.invocations()[0]
    for needle in ("Generated file: do not edit", ref.checksum, "split `test`", "Budget 40",
                   "run seed 0", "repeats 0–100", inv["config_hash"], "contirob run tiny.yaml",
                   "numpy ", "scipy ", "fitness ≤ 1.1 × optimum + 1e-06",
                   "`contirob leaderboard`"):  # fmt: skip
        assert needle in text, needle
    assert "Reference methods (unbudgeted, not ranked)" in text


def test_statistics_match_an_independent_computation(board):
    raw = read_raw(board / "raw" / "tiny.csv").rows
    table = table_rows(board)
    ok = [r for r in raw if r["status"] == "ok"]
    f_rand = {}
    for r in ok:
        if r["method"] == "random":
            f_rand.setdefault(r["target_id"], []).append(r["fitness"])
    for label in ("cmaes", "nsga2-paper", "random"):
        rows = [r for r in ok if r["label"] == label]
        fit = np.array([r["fitness"] for r in rows])
        got = table[(label, "40")]
        assert float(got["median_fitness"]) == pytest.approx(np.median(fit), rel=1e-12)
        srt = np.sort(fit)
        n = len(srt)
        assert float(got["iqm_fitness"]) == pytest.approx(srt[n // 4 : n - n // 4].mean())
        lo, hi = float(got["iqm_ci_low"]), float(got["iqm_ci_high"])
        assert fit.min() <= lo <= float(got["iqm_fitness"]) <= hi <= fit.max()
        scores = [(np.mean(f_rand[r["target_id"]]) - r["fitness"])
                  / np.mean(f_rand[r["target_id"]]) for r in rows]  # fmt: skip
        assert float(got["score_iqm"]) == pytest.approx(stats.trim_mean(scores, 0.25))
        assert got["median_ratio"] == ""  # optimum 0: undefined
    assert float(table[("random", "40")]["score_iqm"]) == pytest.approx(0.0, abs=0.5)
    ls = table[("least-squares", "")]
    assert float(ls["success_rate"]) == 1.0 and ls["score_iqm"] == ""


def test_failed_trials_are_counted_not_dropped(board):
    table = table_rows(board)
    (failed_label,) = [k for k, r in table.items() if r["failed"] == "1"]
    row = table[failed_label]
    raw = read_raw(board / "raw" / "tiny.csv").rows
    n = sum(r["label"] == failed_label[0] and r["budget"] == 40 for r in raw)
    assert int(row["trials"]) == n
    md = generate(board)[board / f"{ENV}.md"]
    line = next(ln for ln in md.splitlines() if f"| {failed_label[0]} |" in ln)
    assert f"| {n} | 1 |" in line
    failed = md.split("## Failed trials")[1]
    assert "| random | 40 | 0 | 100 | RuntimeError: solver diverged |" in failed


def test_budgets_are_separate_tracks(board, tmp_path_factory):
    other = make_run(tmp_path_factory.mktemp("runs80"), budget=30, name="tiny30")
    export_run(other, board)
    text = generate(board)[board / f"{ENV}.md"]
    assert "## Budget 30 evaluations" in text and "## Budget 40 evaluations" in text
    ls = [ln for ln in text.splitlines() if "| least-squares |" in ln]
    assert len(ls) == 1 and "| 3 | 0 |" in ls[0]  # the shared unbudgeted reference, once
    table = list(csv.DictReader(generate(board)[board / f"{ENV}.csv"].splitlines()))
    cmaes = [r for r in table if r["label"] == "cmaes"]
    assert sorted(r["budget"] for r in cmaes) == ["30", "40"]
    assert cmaes[0]["config_hash"] != cmaes[1]["config_hash"]


@pytest.mark.parametrize(
    ("col", "value", "offset", "message"),
    [
        ("fitness", "abc", 1, "fitness must be a number"),
        ("mse1", "-1", 1, "finite and >= 0"),
        ("protocol", "other-bench-v9", 1, "another benchmark protocol"),
        ("split", "val", 0, "leaderboards use only"),
        ("optimum", "0.5", 1, "differs from the dataset's reference optimum"),
        ("dataset_checksum", "deadbeef", 0, "another dataset"),
        ("repeat", "", 1, "repeat is empty"),
        ("run_seed", "7", 1, "one raw file holds one run"),
        ("status", "maybe", 1, "status must be"),
    ],
)
def test_malformed_row_names_file_and_line(board, col, value, offset, message, capsys):
    path = board / "raw" / "tiny.csv"
    check_malformed(board, path, first_data_line(path) + offset, col, value, message, capsys)


def test_optimum_differing_from_the_dataset_is_refused(board):
    path = board / "raw" / "tiny.csv"
    line = first_data_line(path)
    lines = path.read_text().splitlines()
    row = next(csv.reader([lines[line - 1]]))
    assert row[COLUMNS.index("status")] == "ok"
    rewrite(path, line, "optimum", "0.01")
    with pytest.raises(RawResultsError, match=f"{line}: optimum .* reference optimum"):
        read_raw(path)


def test_header_of_another_protocol_and_empty_files(board, tmp_path):
    path = board / "raw" / "tiny.csv"
    text = path.read_text().replace("evals_to_2x", "evals_to_target")
    path.write_text(text)
    with pytest.raises(RawResultsError, match="another protocol"):
        read_raw(path)
    with pytest.raises(RawResultsError, match="no raw results"):
        generate(tmp_path)


def test_the_same_trial_in_two_files_counts_once_and_must_agree(board):
    check_copy_counts_once(board, "tiny", table_rows, first_data_line, "39")


@pytest.fixture
def fake_v0(tmp_path):
    """A small fake v0 archive in place of the shipped dataset (never the package's folder)."""
    from contirob_gym import datasets
    from contirob_gym.envs._testing import write_fake_dataset

    write_fake_dataset(tmp_path / "data")
    with datasets.use_data_dir(tmp_path / "data"):
        yield tmp_path


def test_paper_task_ratios_scores_and_success_against_the_dataset(fake_v0):
    from contirob_gym import datasets

    cfg = {"name": "paper-tiny", "task": "paper", "protocol": 1, "split": "test", "targets": 2,
           "repeats": 2, "seed": 0, "budget": 30,
           "methods": [{"config": str(METHODS / "random.yaml"), "settings": {"batch": 10}},
                       {"config": str(METHODS / "cmaes.yaml")}]}  # fmt: skip
    path = fake_v0 / "paper.yaml"
    path.write_text(yaml.safe_dump(cfg))
    run_dir = fake_v0 / "run"
    run_benchmark(load_benchmark_config(path), run_dir, "serial", 1, "x", progress=False)
    root = fake_v0 / "leaderboards"
    export_run(run_dir, root)
    texts = generate(root)
    md = texts[root / "ContinuumFit-v0.md"]
    assert datasets.manifest("v0")["sha256"] in md and "dataset `v0`" in md
    shapes = datasets.load("v0", "test")
    raw = read_raw(root / "raw" / "paper-tiny.csv").rows
    for r in raw:
        assert r["optimum"] == float(shapes.optimum(3).fitness[r["target_index"]]) > 0
    table = {
        r["label"]: r for r in csv.DictReader(texts[root / "ContinuumFit-v0.csv"].splitlines())
    }
    cm = [r for r in raw if r["label"] == "cmaes"]
    ratios = [r["fitness"] / r["optimum"] for r in cm]
    assert float(table["cmaes"]["median_ratio"]) == pytest.approx(np.median(ratios))
    success = np.mean([r["fitness"] <= 1.1 * r["optimum"] + 1e-6 for r in cm])
    assert float(table["cmaes"]["success_rate"]) == success
    assert "| n/a |" not in md.split("## Budget 30")[1]


def test_success_counts_fitness_within_the_env_factor_of_the_optimum(fake_v0):
    """A raw row at 1.05x its optimum is a success under the env's factor 1.1, one at 1.2x is not
    (the fake optima dwarf the absolute tolerance, so the factor decides)."""
    from contirob_gym.leaderboard.raw import PROTOCOL, write_raw

    ref = reference("paper", "test")
    assert (ref.success_factor, ref.success_atol) == (1.1, 1e-6)  # ContinuumFit-v0's defaults
    ratios = {0: 1.05, 1: 1.2, 2: 1.05, 3: 1.0999}
    rows = []
    for i, ratio in ratios.items():
        opt = float(ref.optimum[i])
        assert 0.05 * opt > 10 * ref.success_atol  # the tolerance cannot decide these rows
        fit = ratio * opt
        rows.append({
            "protocol": PROTOCOL, "env_id": ref.env_id, "task": "paper", "dataset": ref.dataset,
            "dataset_checksum": ref.checksum, "split": "test", "K": ref.K, "budget": 30,
            "run_seed": 0, "config_hash": "h", "label": "m", "method": "cmaes",
            "target_index": i, "target_id": ref.ids[i], "repeat": 0, "status": "ok",
            "mse1": fit, "mse2": 0.0, "fitness": fit, "optimum": opt, "evaluations": 30,
            "wall_time": 1.0, "evals_to_2x": 1, "learned": False, "train_steps": None,
            "train_time": None, "error": None,
        })  # fmt: skip
    root = fake_v0 / "leaderboards"
    write_raw(root / "raw" / "factor.csv", rows, ["hand-made rows"], [])
    texts = generate(root)
    (row,) = csv.DictReader(texts[root / f"{ref.env_id}.csv"].splitlines())
    assert float(row["success_rate"]) == 0.75  # 1.05, 1.05 and 1.0999 succeed; 1.2 does not
    assert "| 75% (3/4) |" in texts[root / f"{ref.env_id}.md"]
