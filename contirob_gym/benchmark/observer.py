"""The counter and observer: the one place where a trial's evaluations are counted and recorded.

:class:`CountedProblem` wraps a :class:`~contirob_gym.benchmark.problem.ShapeFitProblem` with a
budget. Every evaluation of a trial goes through :meth:`CountedProblem.evaluate`: an ask/tell
method's batches, and for an RL agent the coefficients of each env step, which the runner
evaluates here after the step (so one step is one counted evaluation). It

- refuses any evaluation past the budget (:class:`BudgetExceeded`),
- counts evaluations,
- keeps the best-so-far curve (each improvement of ``MSE1 + MSE2``, with the evaluation index)
  and, beside it, the fitness the method saw at each of its points
  (:attr:`CountedProblem.seen_curve`),
- keeps the best candidate (lowest ``MSE1 + MSE2``, earliest on ties): the trial's result,
- keeps every generation's population for population methods.

On a noisy task the method's problem is the sensed reading; the best candidate is chosen by what
the method sees, and the curve and result record its *true* ``MSE1``, ``MSE2`` and fitness
against the noise-free ``truth`` (docs/design.md §5: scored against the noise-free truth). The
seen fitness of every curve point is kept apart (:attr:`CountedProblem.seen_curve`): protocol 3
scores optimisation on it at every rung (:func:`contirob_gym.benchmark.runner.trial_result`);
protocols 1 and 2 do not record it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from contirob_gym.benchmark.problem import Evaluation, ShapeFitProblem
from contirob_gym.kinematics import JACOBIAN_COST


class BudgetExceeded(RuntimeError):
    """An evaluation was requested past the trial's budget."""


@dataclass
class Generation:
    """One generation's population: evaluations used so far, ``X (m, 2K)``, ``F (m, 2)``."""

    index: int
    evaluations: int
    X: np.ndarray
    F: np.ndarray


@dataclass
class CountedProblem:
    """A problem behind a budgeted counter and an observer.

    Parameters
    ----------
    problem : ShapeFitProblem
        The target's problem.
    budget : int or None
        Maximum number of evaluations (``None``: unlimited, for reference methods).
    truth : ShapeFitProblem or None
        The noise-free problem the trial is scored against (``None``: ``problem`` itself).

    Attributes
    ----------
    curve : list of (int, float, float, float)
        Best-so-far curve ``(evaluations, fitness, MSE1, MSE2)`` against the truth, one point per
        improvement of the fitness the method sees.
    seen_curve : list of float
        The fitness the method saw (``MSE1 + MSE2`` of ``problem``: the reading on a noisy task)
        at each point of :attr:`curve`, same length; non-increasing. On a noise-free task it
        equals the curve's fitness.
    """

    problem: ShapeFitProblem
    budget: int | None
    truth: ShapeFitProblem | None = None
    used: int = 0
    best_seen: float = np.inf
    best_fitness: float = np.inf
    best_x: np.ndarray | None = None
    best_mse: tuple[float, float] = (np.nan, np.nan)
    curve: list[tuple[int, float, float, float]] = field(default_factory=list)
    seen_curve: list[float] = field(default_factory=list)
    generations: list[Generation] = field(default_factory=list)
    #: Evaluations one residual Jacobian is charged: the protocol's constant (protocols 1 and 2:
    #: :data:`~contirob_gym.kinematics.JACOBIAN_COST`; protocol 3: per K,
    #: :data:`contirob_gym.protocols.protocol3.costs.JACOBIAN_COST_BY_K`).
    jacobian_cost: int = JACOBIAN_COST

    def __post_init__(self) -> None:
        if self.budget is not None and (isinstance(self.budget, bool) or int(self.budget) < 1):
            raise ValueError(f"budget must be a positive integer or None, got {self.budget!r}")

    @property
    def remaining(self) -> int | None:
        """Evaluations left (``None`` when unlimited)."""
        return None if self.budget is None else self.budget - self.used

    @property
    def exhausted(self) -> bool:
        """True once the budget is spent."""
        return self.budget is not None and self.used >= self.budget

    def evaluate(self, X: np.ndarray, *, jacobian: bool = False) -> Evaluation:
        """Evaluate a batch ``X (n, 2K)``, counting ``n`` evaluations, or ``n * jacobian_cost``
        with ``jacobian=True`` (the evaluation then carries the residual Jacobian).

        Raises
        ------
        BudgetExceeded
            If the charge exceeds the remaining budget (nothing is evaluated then).
        """
        X = self.problem.space.check(X)
        cost = self.jacobian_cost if jacobian else 1
        self._reserve(X.shape[0] * cost)
        ev = self.problem.evaluate_batch(X, jacobian=jacobian)
        self._observe(X, ev.mse1, ev.mse2, cost)
        return ev

    def _reserve(self, n: int) -> None:
        if n < 1:
            raise ValueError(f"a batch must hold at least one candidate, got {n}")
        if self.budget is not None and self.used + n > self.budget:
            raise BudgetExceeded(
                f"{n} evaluations requested with {self.budget - self.used} of {self.budget} left"
            )

    def _observe(self, X: np.ndarray, m1: np.ndarray, m2: np.ndarray, cost: int = 1) -> None:
        """Record a batch whose rows cost ``cost`` evaluations each (a row's value counts as
        reached once all of its charge is spent)."""
        fit = m1 + m2
        for i in range(X.shape[0]):
            if fit[i] < self.best_seen:
                self.best_seen = float(fit[i])
                self.best_x = X[i].copy()
                if self.truth is None:
                    t1, t2 = float(m1[i]), float(m2[i])
                else:
                    ev = self.truth.evaluate_batch(X[i : i + 1])
                    t1, t2 = float(ev.mse1[0]), float(ev.mse2[0])
                self.best_mse = (t1, t2)
                self.best_fitness = t1 + t2
                at = self.used + (i + 1) * cost
                self.curve.append((at, t1 + t2, t1, t2))
                self.seen_curve.append(self.best_seen)
        self.used += X.shape[0] * cost

    def add_generation(self, X: np.ndarray, F: np.ndarray | None = None) -> None:
        """Record the current generation's population ``X (m, 2K)``, ``F (m, 2)``.

        ``F = None`` (a method whose class does not see the objectives): the observer evaluates
        the population itself, uncounted, against the truth on a noisy task.
        """
        X = np.asarray(X, dtype=np.float64)
        if F is None:
            F = (self.truth or self.problem).evaluate_batch(X).F
        F = np.asarray(F, dtype=np.float64)
        if X.ndim != 2 or F.shape != (X.shape[0], 2):
            raise ValueError(f"population must be X (m, 2K) and F (m, 2), got {X.shape}, {F.shape}")
        self.generations.append(Generation(len(self.generations), self.used, X.copy(), F.copy()))
