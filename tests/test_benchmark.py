"""The shared runner: problem, counter, trials, configs, store, resume, executors, CLI."""

from __future__ import annotations

import contextlib
import dataclasses
import sqlite3
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import yaml

from contirob_gym.benchmark import (
    BudgetExceeded,
    ConfigError,
    CountedProblem,
    Optimizer,
    RunStore,
    SearchSpace,
    ShapeFitProblem,
    load_benchmark_config,
    plan_trials,
    run_benchmark,
    run_trial,
)
from contirob_gym.benchmark.cli import run_main
from contirob_gym.benchmark.protocol import REGISTRY, get_method, register
from contirob_gym.benchmark.runner import TrialSpec
from contirob_gym.benchmark.store import RESULT_COLUMNS
from contirob_gym.kinematics import JACOBIAN_COST
from contirob_gym.metrics import evaluate_coefficients
from contirob_gym.tasks import get_task

ROOT = Path(__file__).resolve().parent.parent
METHODS = ROOT / "configs" / "methods"


@pytest.fixture(scope="module")
def problem() -> ShapeFitProblem:
    return ShapeFitProblem.from_task(get_task("synthetic"), "test", 0)


def write_config(path: Path, methods: list, **over) -> Path:
    data = {"name": "t", "task": "synthetic", "split": "test", "targets": 2, "repeats": 1,
            "seed": 3, "budget": 40, "methods": methods}  # fmt: skip
    data.update(over)
    path.write_text(yaml.safe_dump(data))
    return path


def method(name: str, **settings) -> dict:
    entry = {"config": str(METHODS / f"{name}.yaml")}
    if settings:
        entry["settings"] = settings
    return entry


def result_rows(rows: list[dict]) -> list[tuple]:
    return [tuple(r[c] for c in RESULT_COLUMNS) for r in sorted(rows, key=lambda r: r["key"])]


# --- problem -------------------------------------------------------------------------------------


def test_problem_matches_metrics_and_residuals(problem):
    rng = np.random.default_rng(1)
    X = problem.space.uniform(rng, 7)
    ev = problem.evaluate_batch(X)
    m1, m2 = evaluate_coefficients(X, problem.ideal_points, problem.ideal_tcp, problem.length, K=3)
    np.testing.assert_allclose(ev.mse1, m1, rtol=1e-14)
    np.testing.assert_allclose(ev.mse2, m2, rtol=1e-14)
    for i in range(7):  # a candidate's value does not depend on its batch, to the bit
        one = problem.evaluate_batch(X[i : i + 1])
        assert (one.mse1[0], one.mse2[0]) == (ev.mse1[i], ev.mse2[i])
    np.testing.assert_allclose((ev.residuals**2).sum(axis=1), ev.fitness, rtol=1e-12)
    assert ev.F.shape == (7, 2)


def test_problem_optimum_is_zero_at_true_coefficients(problem):
    shapes = get_task("synthetic").targets("test")
    ev = problem.evaluate_batch(shapes.inputs["coeffs"][0].reshape(1, 6))
    assert ev.fitness[0] < 1e-28


def test_problem_rejects_out_of_bounds_without_clipping(problem):
    X = np.zeros((2, 6))
    X[1, 4] = 7.0  # bound is 2 pi
    with pytest.raises(ValueError, match=r"X\[1, 4\].*outside the bounds"):
        problem.evaluate_batch(X)
    with pytest.raises(ValueError, match=r"shape \(n, 6\)"):
        problem.evaluate_batch(np.zeros((2, 5)))


def test_problem_is_a_pymoo_problem(problem):
    from pymoo.algorithms.moo.nsga2 import NSGA2
    from pymoo.optimize import minimize

    res = minimize(problem, NSGA2(pop_size=10), ("n_gen", 3), seed=1, verbose=False)
    assert res.F.shape[1] == 2
    np.testing.assert_allclose(res.F, problem.evaluate_batch(res.X).F)


# --- counter -------------------------------------------------------------------------------------


def test_counter_enforces_budget_and_tracks_best(problem):
    counted = CountedProblem(problem, budget=10)
    rng = np.random.default_rng(2)
    X = problem.space.uniform(rng, 6)
    ev = counted.evaluate(X)
    with pytest.raises(BudgetExceeded):
        counted.evaluate(problem.space.uniform(rng, 5))
    assert counted.used == 6  # the refused batch was not evaluated
    counted.evaluate(problem.space.uniform(rng, 4))
    assert counted.exhausted and counted.remaining == 0
    fits = [c[1] for c in counted.curve]
    assert fits == sorted(fits, reverse=True) and len(set(fits)) == len(fits)
    assert counted.best_fitness <= ev.fitness.min()
    assert counted.curve[0][0] == 1


@pytest.mark.parametrize("jacobian", [False, True])
def test_counter_best_is_the_best_row_of_a_batch_not_its_last(problem, jacobian):
    """The kept candidate re-evaluates to the kept fitness, also when the batch's best row is in
    the middle (a counter keeping the batch's last row fails this)."""
    rng = np.random.default_rng(5)
    exact = get_task("synthetic").targets("test").inputs["coeffs"][0].reshape(1, 6)
    X = np.concatenate([problem.space.uniform(rng, 2), exact, problem.space.uniform(rng, 3)])
    fit = problem.evaluate_batch(X).fitness
    assert int(np.argmin(fit)) == 2 and fit[-1] > fit[2]  # the best row is not the last
    counted = CountedProblem(problem, budget=None)
    counted.evaluate(X, jacobian=jacobian)
    counted.evaluate(problem.space.uniform(rng, 4))  # a later, worse batch changes nothing
    np.testing.assert_array_equal(counted.best_x, X[2])
    again = problem.evaluate_batch(counted.best_x[None, :])
    assert again.fitness[0] == counted.best_fitness == fit[2]
    assert (again.mse1[0], again.mse2[0]) == counted.best_mse
    cost = JACOBIAN_COST if jacobian else 1
    assert counted.curve[-1][:2] == (3 * cost, fit[2])  # reached at the best row's evaluation


# --- trials --------------------------------------------------------------------------------------


def specs_for(tmp_path, methods, **over):
    return plan_trials(load_benchmark_config(write_config(tmp_path / "c.yaml", methods, **over)))


def test_trial_is_deterministic_and_seeded_per_repeat(tmp_path):
    specs = specs_for(tmp_path, [method("cmaes")], repeats=2, targets=1)
    a, b = run_trial(specs[0]), run_trial(specs[0])
    c = run_trial(specs[1])
    assert a.status == "ok", a.error
    da, db = a.to_dict(), b.to_dict()
    da.pop("wall_time"), db.pop("wall_time")
    assert da == db
    assert a.coeffs != c.coeffs


def test_nsga2_paper_records_every_generation(tmp_path):
    (spec,) = specs_for(tmp_path, [method("nsga2-paper")], targets=1, budget=200)
    res = run_trial(spec)
    assert res.status == "ok", res.error
    assert res.evaluations == 200
    assert [g[1] for g in res.generations] == list(range(20, 201, 20))
    assert all(len(g[2]) == 20 and len(g[3]) == 20 for g in res.generations)
    last_F = np.array(res.generations[-1][3])
    assert res.fitness <= last_F.sum(axis=1).min()  # the result is the best evaluated


def test_least_squares_reaches_the_known_optimum(tmp_path):
    (spec,) = specs_for(tmp_path, [method("least-squares", n_starts=2)], targets=1)
    res = run_trial(spec)
    assert res.status == "ok", res.error
    assert spec.budget is None and res.evaluations > 40
    assert res.fitness < 1e-20 and res.optimum == 0.0


class _OutOfBounds(Optimizer):
    """Test only: asks outside the box."""

    def ask(self):
        return np.full((3, self.space.dim), 2 * self.space.upper)

    def tell(self, X, evaluation):
        pass


class _Greedy(Optimizer):
    """Test only: asks for more than the budget in one batch."""

    told = 0

    def ask(self):
        return self.space.uniform(np.random.default_rng(self.seed), 1000)

    def tell(self, X, evaluation):
        type(self).told += 1


TEST_METHODS = {"test-out-of-bounds": _OutOfBounds, "test-greedy": _Greedy}


@contextlib.contextmanager
def registered(methods: dict[str, type]) -> Iterator[None]:
    """Register test-only methods for the block and remove them afterwards (the registry is
    global: methods registered at import would leak into every later test of the process)."""
    get_method("random")  # fill the registry with the shipped methods first
    clash = sorted(set(methods) & set(REGISTRY))
    if clash:
        raise ValueError(f"test methods {clash} are already registered")
    try:
        for name, cls in methods.items():
            register(name, cls.__doc__.strip())(cls)
        yield
    finally:
        for name in methods:
            REGISTRY.pop(name, None)


@pytest.fixture
def fake_methods() -> Iterator[None]:
    """The module's test-only methods (``test-*``), registered for one test."""
    with registered(TEST_METHODS):
        yield


def test_test_methods_are_registered_only_inside_the_fixture():
    assert not [n for n in REGISTRY if n.startswith("test-")]
    with registered(TEST_METHODS):
        assert get_method("test-greedy").cls is _Greedy
    assert not [n for n in REGISTRY if n.startswith("test-")]
    with pytest.raises(ValueError, match="unknown method 'test-greedy'"):
        get_method("test-greedy")


def _spec(tmp_path, name):
    (tmp_path / f"{name}.yaml").write_text(f"method: {name}\n")
    return specs_for(tmp_path, [{"config": str(tmp_path / f"{name}.yaml")}], targets=1)[0]


def test_out_of_bounds_ask_fails_the_trial_with_traceback(tmp_path, fake_methods):
    res = run_trial(_spec(tmp_path, "test-out-of-bounds"))
    assert res.status == "failed"
    assert "outside the bounds" in res.error and "Traceback" in res.error


def test_no_method_evaluates_past_its_budget(tmp_path, fake_methods):
    _Greedy.told = 0
    res = run_trial(_spec(tmp_path, "test-greedy"))
    assert res.status == "ok" and res.evaluations == 40
    assert _Greedy.told == 0  # a truncated batch is never told


# --- configs -------------------------------------------------------------------------------------


def test_config_misspelt_keys_name_key_and_file(tmp_path):
    path = write_config(tmp_path / "a.yaml", [method("random")], budgett=3)
    with pytest.raises(ConfigError, match=r"a\.yaml.*'budgett'"):
        load_benchmark_config(path)
    path = write_config(tmp_path / "b.yaml", [method("cmaes", sigma=0.3)])
    with pytest.raises(ConfigError, match=r"b\.yaml.*'methods\[0\]\.settings\.sigma'"):
        load_benchmark_config(path)
    bad_method = tmp_path / "m.yaml"
    bad_method.write_text("method: cmaes\nsetings: {}\n")
    with pytest.raises(ConfigError, match=r"m\.yaml.*'setings'"):
        load_benchmark_config(write_config(tmp_path / "c.yaml", [{"config": str(bad_method)}]))
    with pytest.raises(ConfigError, match=r"d\.yaml.*'methods\[0\]\.labell'"):
        load_benchmark_config(
            write_config(tmp_path / "d.yaml", [{**method("random"), "labell": "x"}])
        )


def test_config_rejects_wrong_types_and_values(tmp_path):
    with pytest.raises(ConfigError, match=r"settings\.popsize must be"):
        load_benchmark_config(write_config(tmp_path / "a.yaml", [method("cmaes", popsize="9")]))
    with pytest.raises(ConfigError, match="sigma0 must be > 0"):
        load_benchmark_config(write_config(tmp_path / "b.yaml", [method("cmaes", sigma0=-1.0)]))
    with pytest.raises(ConfigError, match="unknown method"):
        (tmp_path / "m.yaml").write_text("method: nsga3\n")
        load_benchmark_config(
            write_config(tmp_path / "c.yaml", [{"config": str(tmp_path / "m.yaml")}])
        )
    with pytest.raises(ConfigError, match="task must be"):
        load_benchmark_config(write_config(tmp_path / "d.yaml", [method("random")], task="x"))


@pytest.mark.parametrize("name", ["quick", "paper"])
def test_shipped_benchmark_configs_load(name):
    config = load_benchmark_config(ROOT / "configs" / "benchmark" / f"{name}.yaml")
    assert config.budget == 200
    budgeted = {m.method for m in config.methods if REGISTRY[m.method].budgeted}
    assert {"random", "nsga2-paper", "cmaes"} <= budgeted
    if name == "paper":
        assert config.targets == "all" and config.repeats == 5 and config.split == "test"
        in_paper = {m.method for m in config.methods}
        # the published v0 leaderboard (protocol 1): its methods, frozen with it
        assert config.protocol == 1
        assert in_paper == {"random", "nsga2-paper", "nsga2", "cmaes", "nelder-mead",
                            "differential-evolution", "least-squares", "ppo"}  # fmt: skip


# --- store, resume, failures, executors ----------------------------------------------------------


def test_store_resume_and_failed_trials(tmp_path, fake_methods):
    (tmp_path / "f.yaml").write_text("method: test-out-of-bounds\n")
    cfg = load_benchmark_config(
        write_config(tmp_path / "c.yaml", [method("random"), {"config": str(tmp_path / "f.yaml")}])
    )
    out = run_benchmark(cfg, tmp_path / "run", "serial", progress=False, command="x")
    assert (out.ran, out.skipped, out.failed) == (4, 0, 2)
    again = run_benchmark(cfg, tmp_path / "run", "serial", progress=False, command="y")
    assert (again.ran, again.skipped, again.failed) == (2, 2, 2)  # failed trials are retried
    with RunStore(out.store_path) as store:
        rows = store.trials()
        assert len(rows) == 4  # each trial exactly once
        assert [i["command"] for i in store.invocations()] == ["x", "y"]
        ok = [r for r in rows if r["status"] == "ok"]
        assert all(r["evaluations"] == 40 and r["error"] is None for r in ok)
        assert store.curve(ok[0]["key"])[-1][1] == ok[0]["fitness"]
    assert (tmp_path / "run" / "config.resolved.yaml").exists()


def test_process_executor_equals_serial(tmp_path):
    cfg = load_benchmark_config(
        write_config(tmp_path / "c.yaml", [method("random"), method("nsga2-paper", n_gen=2)])
    )
    a = run_benchmark(cfg, tmp_path / "serial", "serial", progress=False)
    b = run_benchmark(cfg, tmp_path / "process", "process", workers=2, progress=False)
    assert a.failed == b.failed == 0
    assert result_rows(a.rows) == result_rows(b.rows)
    con = [sqlite3.connect(p.store_path) for p in (a, b)]
    q = "SELECT * FROM generations ORDER BY key, generation"
    assert con[0].execute(q).fetchall() == con[1].execute(q).fetchall()


def test_cli_run_prints_table_and_signals_failures(tmp_path, capsys, fake_methods):
    path = write_config(tmp_path / "c.yaml", [method("random")], targets=1)
    assert run_main([str(path), "--out", str(tmp_path / "r"), "--executor", "serial",
                     "--no-progress"], prog="contirob run") == 0  # fmt: skip
    text = capsys.readouterr().out
    assert "| random | 40 | 1 | 0 |" in text and "1 run now" in text
    (tmp_path / "f.yaml").write_text("method: test-out-of-bounds\n")
    path = write_config(tmp_path / "d.yaml", [{"config": str(tmp_path / "f.yaml")}], targets=1)
    code = run_main([str(path), "--out", str(tmp_path / "r2"), "--executor", "serial",
                     "--no-progress"], prog="contirob run")  # fmt: skip
    assert code == 1 and "1 trial(s) failed" in capsys.readouterr().err
    bad = write_config(tmp_path / "e.yaml", [method("random")], seeds=3)
    assert run_main([str(bad)], prog="contirob run") == 2
    assert "'seeds'" in capsys.readouterr().err


def test_trial_spec_is_frozen_and_the_plan_is_stable(tmp_path):
    path = write_config(tmp_path / "c.yaml", [method("random"), method("cmaes")], repeats=2)
    specs = plan_trials(load_benchmark_config(path))
    spec = specs[0]
    assert isinstance(spec, TrialSpec)
    for name, value in [("budget", 10**6), ("target_index", 1), ("entropy", (0,)),
                        ("config_hash", "x"), ("label", "other")]:  # fmt: skip
        with pytest.raises(dataclasses.FrozenInstanceError):
            setattr(spec, name, value)
    with pytest.raises(dataclasses.FrozenInstanceError):
        del spec.repeat
    # the same config (loaded again, or written again) plans the same trials, in the same order
    again = plan_trials(load_benchmark_config(path))
    assert again == specs and [s.key for s in again] == [s.key for s in specs]
    copy = write_config(tmp_path / "d.yaml", [method("random"), method("cmaes")], repeats=2)
    assert plan_trials(load_benchmark_config(copy)) == specs
    assert [(s.label, s.target_index, s.repeat) for s in specs] == [
        (label, i, r) for label in ("random", "cmaes") for i in (0, 1) for r in (0, 1)
    ]
    assert len({s.key for s in specs}) == len(specs) == 8
    assert len({s.entropy for s in specs}) == 8  # every trial its own seed


def test_search_space_requires_lower_below_upper():
    space = SearchSpace(np.full(6, -1.0), np.full(6, 1.0))
    with pytest.raises(ValueError, match="lower < upper"):
        SearchSpace(np.full(6, 1.0), np.full(6, 1.0))
    assert space.K == 3


def test_readonly_store_reads_without_creating_or_writing(tmp_path):
    import sqlite3

    from contirob_gym.benchmark.store import RunStore

    missing = tmp_path / "none" / "results.sqlite"
    with pytest.raises(FileNotFoundError, match="not found"):
        RunStore(missing, readonly=True)
    assert not missing.parent.exists()
    db = tmp_path / "run" / "results.sqlite"
    with RunStore(db) as store:
        store.add_invocation("contirob run x.yaml", "abc", "{}", {"numpy": "2"})
    with RunStore(db, readonly=True) as store:
        assert store.invocations()[0]["command"] == "contirob run x.yaml"
        with pytest.raises(sqlite3.OperationalError, match="readonly"):
            store.add_invocation("again", "abc", "{}", {})
