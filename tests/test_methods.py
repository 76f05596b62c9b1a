"""Every registered method, looped over the registry with tiny budgets, so that a new method is
tested by registering it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from contirob_gym.benchmark import ShapeFitProblem, get_method, load_method_config, run_trial
from contirob_gym.benchmark.methods._policy import EVAL_TORCH_THREADS, load_policy
from contirob_gym.benchmark.methods._recast import RecastOptimizer
from contirob_gym.benchmark.observer import CountedProblem
from contirob_gym.benchmark.protocol import REGISTRY
from contirob_gym.benchmark.runner import TrialSpec, _drive_ask_tell, make_problem, trial_seed
from contirob_gym.kinematics import JACOBIAN_COST
from contirob_gym.tasks import get_task

ROOT = Path(__file__).resolve().parent.parent
#: The package's own methods. Test modules that run isolated protocol-3 trials register their
#: adapters at import (the isolated worker finds an adapter by importing its module), so the
#: registry may also hold those while the suite runs.
SHIPPED = {n: m for n, m in REGISTRY.items() if m.cls.__module__.startswith("contirob_gym.")}
BLACK_BOX = sorted(n for n, m in SHIPPED.items() if m.cls.kind == "ask-tell")
TINY = {
    "least-squares": {"n_starts": 2, "max_nfev": 60},
    # the amortised methods' base configs are the paper task's; these trials are synthetic
    "nearest-neighbour": {"task": "synthetic"},
    "regressor": {
        "task": "synthetic",
        "models": [f"regressor-synthetic.seed{i}.pt" for i in range(3)],
    },
}


def spec_for(name: str, budget: int = 30, repeat: int = 0) -> TrialSpec:
    entry = load_method_config(ROOT / "configs" / "methods" / f"{name}.yaml", TINY.get(name))
    target = str(get_task("synthetic").targets("test").ids[1].item())
    return TrialSpec(
        label=name, method=name, settings=entry.settings, task="synthetic", split="test",
        target_index=1, target_id=target, repeat=repeat,
        budget=budget if get_method(name).budgeted else None,
        entropy=trial_seed(7, name, target, repeat), config_hash="test",
    )  # fmt: skip


def test_registry_holds_exactly_the_shipped_methods():
    """The issue's methods are registered, and every package method is shipped with its config;
    any other registered adapter is a test module's (the isolation tests register theirs at
    import, for their workers to find)."""
    expected = {"random", "nsga2-paper", "nsga2", "cmaes", "nelder-mead",
                "differential-evolution", "least-squares"}  # fmt: skip
    assert expected <= set(SHIPPED)
    for name, info in REGISTRY.items():  # an adapter from outside the package is a test module's
        assert name in SHIPPED or info.cls.__module__.split(".")[-1].startswith("test_"), name
    for name in SHIPPED:
        path = ROOT / "configs" / "methods" / f"{name}.yaml"
        if not path.exists():  # a protocol-3-only method ships its configs per task there
            path = ROOT / "configs" / "methods" / "protocol3" / f"{name}-paper.yaml"
        assert path.exists(), name
        assert yaml.safe_load(path.read_text())["method"] == name


@pytest.mark.parametrize("name", BLACK_BOX)
def test_method_runs_within_budget_deterministically(name):
    spec = spec_for(name)
    a, b = run_trial(spec), run_trial(spec)
    assert a.status == "ok", a.error
    if get_method(name).information == "gradient":  # a Jacobian that does not fit is cut
        assert spec.budget - JACOBIAN_COST < a.evaluations <= spec.budget
    elif get_method(name).budgeted:
        assert a.evaluations == spec.budget  # every budgeted method uses exactly its budget
    else:
        assert a.evaluations > 0 and spec.budget is None
    assert (a.coeffs, a.fitness, a.curve, a.generations) == (b.coeffs, b.fitness, b.curve,
                                                              b.generations)  # fmt: skip
    problem = ShapeFitProblem.from_task(get_task("synthetic"), "test", 1)
    ev = problem.evaluate_batch(np.array([a.coeffs]))  # the stored result re-evaluates exactly
    assert (ev.mse1[0], ev.mse2[0]) == (a.mse1, a.mse2)
    assert a.curve[-1][1] == a.fitness and a.curve[-1][0] <= a.evaluations
    if get_method(name).budgeted:  # (least squares' first start is the straight rod)
        other = run_trial(spec_for(name, repeat=1))
        if get_method(name).cls.deterministic:
            assert other.coeffs == a.coeffs  # declared seed-independent, and it is
        else:
            assert other.coeffs != a.coeffs  # the repeat changes the seed


@pytest.mark.parametrize("name", [n for n in BLACK_BOX if get_method(n).budgeted])
def test_method_beats_nothing_worse_than_a_straight_rod_or_random(name):
    """With 200 evaluations every method gets below the straight rod's fitness on most shapes."""
    problem = ShapeFitProblem.from_task(get_task("synthetic"), "test", 1)
    straight = problem.evaluate_batch(np.zeros((1, 6))).fitness[0]
    res = run_trial(spec_for(name, budget=200))
    assert res.status == "ok", res.error
    assert res.fitness < straight


def test_ppo_changes_no_process_wide_torch_threads(monkeypatch):
    """Loading a PPO model sets no global thread count; a trial acts on one torch thread and
    gives the caller's count back after every action."""
    torch = pytest.importorskip("torch")
    pytest.importorskip("stable_baselines3")

    entry = load_method_config(ROOT / "configs" / "methods" / "ppo-synthetic.yaml")
    target = str(get_task("synthetic").targets("test").ids[1].item())
    spec = TrialSpec(
        label="ppo", method="ppo", settings=entry.settings, task="synthetic", split="test",
        target_index=1, target_id=target, repeat=0, budget=5,
        entropy=trial_seed(7, "ppo", target, 0), config_hash="test",
    )  # fmt: skip
    before = torch.get_num_threads()
    caller = 3 if before != 3 else 2
    seen: list[int] = []
    try:
        torch.set_num_threads(caller)
        load_policy.cache_clear()
        model = load_policy("PPO", entry.settings["model"], entry.settings["model_sha256"])
        assert torch.get_num_threads() == caller  # loading is side-effect free
        predict = type(model).predict

        def spy(self, *args, **kwargs):
            seen.append(torch.get_num_threads())
            return predict(self, *args, **kwargs)

        monkeypatch.setattr(type(model), "predict", spy)
        res = run_trial(spec)
        assert res.status == "ok", res.error
        assert seen == [EVAL_TORCH_THREADS] * 5  # measured on one thread, every step
        assert torch.get_num_threads() == caller  # and restored afterwards
    finally:
        torch.set_num_threads(before)
        load_policy.cache_clear()


RECAST = sorted(
    name
    for name, info in SHIPPED.items()
    if issubclass(info.cls, RecastOptimizer) and info.budgeted
)


@pytest.mark.parametrize("name", RECAST)
@pytest.mark.parametrize("budget", [7, 45])
def test_recast_methods_run_inline_as_through_their_worker_thread(name, budget):
    """The runner serves a callback-style library inline (``run_direct``); the threaded
    ask/tell path asks for the same batches, so every number is the same, bit for bit, also when
    the budget ends inside a batch."""
    assert RECAST  # nelder-mead, least-squares-fd, differential-evolution, lbfgs
    spec = spec_for(name, budget=budget)
    direct = run_trial(spec)
    problem, _, truth = make_problem(spec)
    info = get_method(name)
    counted = CountedProblem(problem, budget, truth=truth)
    opt = info.cls(problem.space, budget, np.random.SeedSequence(spec.entropy),
                   info.settings_cls(**spec.settings), repeat=0)  # fmt: skip
    try:
        _drive_ask_tell(opt, counted)
    finally:
        opt.close()
    assert direct.status == "ok", direct.error
    assert direct.evaluations == counted.used <= budget
    assert direct.fitness == counted.best_fitness
    assert direct.coeffs == counted.best_x.tolist()
    assert direct.curve == list(counted.curve)
