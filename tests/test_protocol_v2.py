"""Protocol 2 in the runner (docs/design.md §5): information classes enforced, budgets cut
through finite-difference probes, one trial per deterministic target, physical task boxes, the
noisy task scored against the truth, and protocol 1's published trials unchanged."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from contirob_gym.benchmark.config import load_benchmark_config
from contirob_gym.benchmark.observer import CountedProblem
from contirob_gym.benchmark.problem import SearchSpace, ShapeFitProblem
from contirob_gym.benchmark.protocol import (
    INFORMATION_CLASSES,
    REGISTRY,
    Feedback,
    Optimizer,
    get_method,
)
from contirob_gym.benchmark.runner import (
    TrialSpec,
    _drive_ask_tell,
    plan_trials,
    run_trial,
)
from contirob_gym.kinematics import division_poses, evaluate
from contirob_gym.tasks import BOX_MARGIN, TASKS, TASKS_V1, get_task, physical_half_width

ROOT = Path(__file__).resolve().parents[1]


def _problem() -> ShapeFitProblem:
    c = np.array([0.7, -0.05, 0.01, 0.3, 0.02, -0.004])
    p, t = division_poses(c, 0.2, K=3)
    return ShapeFitProblem(p, t, 0.2, SearchSpace(np.full(6, -np.pi), np.full(6, np.pi)))


def _spec(task: str, method: str, settings: dict, budget: int, index: int = 0, protocol=2):
    shapes = get_task(task, protocol).targets("test")
    return TrialSpec(
        label=method, method=method, settings=settings, task=task, split="test",
        target_index=index, target_id=str(shapes.ids[index].item()), repeat=0, budget=budget,
        entropy=(0, index), config_hash="t", protocol=protocol,
    )  # fmt: skip


# -- information classes ------------------------------------------------------------------------


def test_feedback_shows_only_what_the_class_allows():
    problem = _problem()
    ev = problem.evaluate_batch(np.zeros((2, 6)), jacobian=True)
    allowed = {
        "scalar": {"fitness"},
        "objectives": {"fitness", "F", "mse1", "mse2"},
        "residual": {"fitness", "F", "mse1", "mse2", "residuals"},
        "gradient": {"fitness", "F", "mse1", "mse2", "residuals", "jacobian"},
    }
    for cls in INFORMATION_CLASSES:
        fb = Feedback(ev, cls)
        for name in ("fitness", "F", "mse1", "mse2", "residuals", "jacobian"):
            if name in allowed[cls]:
                np.testing.assert_array_equal(getattr(fb, name), getattr(ev, name))
            else:
                with pytest.raises(PermissionError, match=f"class {cls!r} may not read '{name}'"):
                    getattr(fb, name)
    with pytest.raises(ValueError, match="information must be one of"):
        Feedback(ev, "oracle")


class _Peeker(Optimizer):
    """A scalar-class method that tries to read the residuals."""

    information = "scalar"

    def ask(self):
        return np.zeros((1, self.space.dim))

    def tell(self, X, evaluation):
        evaluation.residuals  # noqa: B018 - the forbidden read


def test_a_method_reading_above_its_class_is_refused():
    counted = CountedProblem(_problem(), 10)
    opt = _Peeker(counted.problem.space, 10, np.random.SeedSequence(0), None)
    with pytest.raises(PermissionError, match="'scalar' may not read 'residuals'"):
        _drive_ask_tell(opt, counted)


def test_every_registered_method_declares_its_class_explicitly():
    assert REGISTRY, "the registry is filled when the benchmark package is imported"
    for name, info in REGISTRY.items():
        assert info.information in INFORMATION_CLASSES, name
        assert issubclass(info.cls, Optimizer), name
    assert get_method("least-squares-fd").information == "residual"
    assert get_method("cmaes").information == "scalar"


def test_registry_is_filled_on_import_not_on_first_lookup():
    code = (
        "from contirob_gym.benchmark.protocol import REGISTRY; "
        "assert {'cmaes', 'gauss-newton', 'least-squares-fd'} <= set(REGISTRY), sorted(REGISTRY)"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


# -- budgets ------------------------------------------------------------------------------------


@pytest.mark.parametrize("budget", [5, 37, 61])
def test_finite_difference_probes_are_counted_and_cut(budget):
    res = run_trial(_spec("paper", "least-squares-fd", {}, budget))
    assert res.status == "ok", res.error
    assert res.evaluations == budget  # every probe counted, none past the budget
    assert res.curve[-1][0] <= budget


def test_least_squares_fd_reaches_the_optimum_at_200():
    res = run_trial(_spec("paper", "least-squares-fd", {}, 200, index=3))
    assert res.status == "ok", res.error
    assert res.fitness <= 2 * res.optimum + 1e-9


def test_deterministic_methods_run_once_per_target(tmp_path):
    cfg = tmp_path / "c.yaml"
    cfg.write_text(
        "name: t\ntask: paper\nsplit: test\ntargets: 2\nrepeats: 3\nseed: 0\n"
        f"budgets: [20, 50]\nmethods:\n  - {{config: {ROOT}/configs/methods/gauss-newton.yaml}}\n"
        f"  - {{config: {ROOT}/configs/methods/cmaes.yaml}}\n"
    )
    config = load_benchmark_config(cfg)
    assert config.protocol == 2 and config.budgets == (20, 50) and config.budget == 50
    specs = plan_trials(config)
    per = {m: sum(s.method == m for s in specs) for m in ("gauss-newton", "cmaes")}
    assert per == {"gauss-newton": 2, "cmaes": 6}
    assert {s.budget for s in specs} == {50} and {s.protocol for s in specs} == {2}


def test_protocol_1_trials_keep_their_published_hashes():
    config = load_benchmark_config(ROOT / "configs" / "benchmark" / "paper.yaml")
    assert config.protocol == 1
    with (ROOT / "leaderboards" / "raw" / "paper.csv").open() as fh:
        rows = [r for r in csv.DictReader(line for line in fh if not line.startswith("#"))]
    published = {(r["label"], r["config_hash"]) for r in rows}
    planned = {(s.label, s.config_hash) for s in plan_trials(config)}
    assert planned == published


# -- task boxes and the noisy task ------------------------------------------------------------


@pytest.mark.parametrize("name", ["paper", "s-shape", "synthetic"])
def test_physical_box_contains_every_val_and_test_optimum_with_margin(name):
    task = get_task(name)
    assert task.box == "physical" and get_task(f"{name}-wide").box == "wide"
    half = task.bounds()[1]
    train = np.asarray(task.targets("train").optimum(task.K).coeffs)
    np.testing.assert_array_equal(half, physical_half_width(train.reshape(len(train), -1)))
    assert np.all(half <= 2 * np.pi) and np.all(half > 0)
    for split in ("val", "test"):
        c = np.asarray(task.targets(split).optimum(task.K).coeffs)
        assert np.all(np.abs(c.reshape(len(c), -1)) <= half / BOX_MARGIN), split


def test_box_rule_by_hand():
    c = np.array([[1.0, -0.0467, 0.2], [-1.6, 0.01, 0.0]])
    # 1.5 x max|c|: 2.4, 0.07005 -> 0.071 (two significant digits, rounded up), 0.3
    np.testing.assert_allclose(physical_half_width(c), [2.4, 0.071, 0.3])
    assert physical_half_width(np.array([[9.0]]))[0] == pytest.approx(2 * np.pi)


def test_protocol_1_tasks_keep_the_wide_box():
    for name, task in TASKS_V1.items():
        assert task.box == "wide" and task.protocol == 1, name
        np.testing.assert_array_equal(task.bounds()[1], np.full(2 * task.K, 2 * np.pi))
    assert set(TASKS) >= {f"{n}-wide" for n in TASKS_V1}


def test_noisy_task_senses_a_fixed_reading_and_is_scored_against_the_truth():
    task = get_task("noisy")
    shapes = task.targets("test")
    a, b = task.reading("test", 4), task.reading("test", 4)
    np.testing.assert_array_equal(a, b)
    noise = (a - shapes.division_points[4]) / shapes.length
    assert 0.003 < noise.std() < 0.03
    assert not np.array_equal(task.reading("test", 5) - shapes.division_points[5], a - b)
    res = run_trial(_spec("noisy", "gauss-newton", {}, 200, index=4))
    assert res.status == "ok", res.error
    truth = evaluate(np.array(res.coeffs), shapes.division_points[4], shapes.tcp[4],
                     shapes.length, K=3)  # fmt: skip
    assert res.mse1 == pytest.approx(float(truth.mse1), rel=1e-12)
    assert res.fitness == pytest.approx(float(truth.mse1 + truth.mse2), rel=1e-12)
    seen = evaluate(np.array(res.coeffs), a, shapes.tcp[4], shapes.length, K=3)
    assert float(seen.mse1) != pytest.approx(float(truth.mse1), rel=1e-3)


def test_the_papers_nsga2_runs_at_its_own_budget(tmp_path):
    cfg = tmp_path / "c.yaml"
    cfg.write_text(
        "name: t\ntask: paper\ntargets: 1\nrepeats: 1\nseed: 0\nbudgets: [20, 50, 200, 1000]\n"
        f"methods:\n  - {{config: {ROOT}/configs/methods/nsga2-paper.yaml}}\n"
        f"  - {{config: {ROOT}/configs/methods/nsga2.yaml}}\n"
    )
    budgets = {s.method: s.budget for s in plan_trials(load_benchmark_config(cfg))}
    assert budgets == {"nsga2-paper": 200, "nsga2": 1000}
    v1 = load_benchmark_config(ROOT / "configs" / "benchmark" / "paper.yaml")
    assert {s.budget for s in plan_trials(v1) if s.method == "nsga2-paper"} == {200}
