"""The gradient class in the runner: Jacobians are charged through the one counter and cut at the
budget, only class ``gradient`` may ask for them, and the gradient methods solve v0 shapes."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from contirob_gym.benchmark.observer import BudgetExceeded, CountedProblem
from contirob_gym.benchmark.problem import SearchSpace, ShapeFitProblem
from contirob_gym.benchmark.protocol import REGISTRY, Optimizer, Query, get_method
from contirob_gym.benchmark.runner import TrialSpec, _drive_ask_tell, _targets, run_trial
from contirob_gym.kinematics import JACOBIAN_COST, division_poses

GRADIENT = ("gauss-newton", "adam", "lbfgs")


def _problem(K: int = 3) -> ShapeFitProblem:
    c = np.array([0.7, -0.05, 0.01, 0.3, 0.02, -0.004])
    p, t = division_poses(c, 0.2, K=K)
    space = SearchSpace(np.full(2 * K, -np.pi), np.full(2 * K, np.pi))
    return ShapeFitProblem(p, t, 0.2, space)


class _Greedy(Optimizer):
    """Asks for Jacobians of a batch of 4 points forever (a method that would overspend)."""

    information = "gradient"

    def ask(self):
        return Query(np.zeros((4, self.space.dim)), jacobian=True)

    def tell(self, X, evaluation):
        assert evaluation.jacobian.shape == (X.shape[0], 27, self.space.dim)


class _Sneaky(_Greedy):
    """A scalar-class method asking for a Jacobian."""

    information = "scalar"


@pytest.mark.parametrize(
    ("extra", "used"),
    [
        (2, 2),  # no Jacobian fits: 2 of the 4 rows are evaluated plainly
        (JACOBIAN_COST + 3, JACOBIAN_COST + 3),  # one Jacobian row, then 3 plain rows
        (2 * JACOBIAN_COST + 5, 2 * JACOBIAN_COST + 2),  # two Jacobians, the 2 rows left plainly
    ],
)
def test_jacobian_is_charged_and_cut_at_the_budget(extra, used):
    budget = 3 * 4 * JACOBIAN_COST + extra  # three full batches, then the cut one
    counted = CountedProblem(_problem(), budget)
    opt = _Greedy(counted.problem.space, budget, np.random.SeedSequence(0), None)
    _drive_ask_tell(opt, counted)
    assert counted.used == 3 * 4 * JACOBIAN_COST + used <= budget
    if counted.used == budget:
        with pytest.raises(BudgetExceeded):
            counted.evaluate(np.zeros((1, 6)))


def test_counter_refuses_a_jacobian_that_does_not_fit():
    counted = CountedProblem(_problem(), JACOBIAN_COST + 1)
    counted.evaluate(np.zeros((1, 6)), jacobian=True)
    assert counted.used == JACOBIAN_COST
    with pytest.raises(BudgetExceeded):
        counted.evaluate(np.zeros((1, 6)), jacobian=True)
    assert counted.used == JACOBIAN_COST  # nothing was charged or evaluated
    ev = counted.evaluate(np.zeros((1, 6)))
    assert ev.jacobian is None and counted.used == JACOBIAN_COST + 1


def test_curve_index_counts_the_jacobian_charge():
    counted = CountedProblem(_problem(), None)
    counted.evaluate(np.zeros((2, 6)), jacobian=True)
    assert counted.curve[0][0] == JACOBIAN_COST and counted.used == 2 * JACOBIAN_COST


def test_only_the_gradient_class_may_ask_for_a_jacobian():
    counted = CountedProblem(_problem(), 100)
    opt = _Sneaky(counted.problem.space, 100, np.random.SeedSequence(0), None)
    with pytest.raises(PermissionError, match="information class 'scalar'"):
        _drive_ask_tell(opt, counted)
    assert counted.used == 0


def test_every_method_declares_a_known_information_class():
    import contirob_gym.benchmark.methods  # noqa: F401

    assert {REGISTRY[n].information for n in GRADIENT} == {"gradient"}
    assert REGISTRY["least-squares"].information == "residual"
    assert REGISTRY["cmaes"].information == "scalar"
    assert REGISTRY["nsga2"].information == "objectives"


def _spec(name: str, index: int, budget: int) -> TrialSpec:
    target = str(_targets("paper", "test").ids[index].item())
    settings = dataclasses.asdict(get_method(name).settings_cls())
    return TrialSpec(
        name, name, settings, "paper", "test", index, target, 0, budget, (0, 1, 2, 0), "t"
    )


@pytest.mark.parametrize("index", [0, 7, 42])
def test_gauss_newton_reaches_the_v0_optimum_within_200(index):
    res = run_trial(_spec("gauss-newton", index, 200))
    assert res.status == "ok", res.error
    assert res.fitness <= 2 * res.optimum + 1e-9
    assert res.evaluations <= 200
    # the stored best re-evaluates to the stored fitness (best_x is the best candidate)
    problem = ShapeFitProblem.from_task(
        __import__("contirob_gym.tasks").tasks.get_task("paper"), "test", index
    )
    assert problem.evaluate_batch(np.array([res.coeffs])).fitness[0] == res.fitness


@pytest.mark.parametrize("name", GRADIENT)
def test_gradient_methods_improve_on_the_straight_rod(name):
    res = run_trial(_spec(name, 3, 200))
    assert res.status == "ok", res.error
    straight = run_trial(_spec("gauss-newton", 3, JACOBIAN_COST)).fitness  # the rod itself
    assert res.fitness < straight
    assert res.curve[0][0] == JACOBIAN_COST  # the first value is known after one Jacobian
