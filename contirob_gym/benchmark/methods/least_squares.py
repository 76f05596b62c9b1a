"""Multi-start least squares: the unbudgeted reference row (DESIGN.md sections 3 and 5).

``scipy.optimize.least_squares`` (trust-region reflective, box bounds) on the 27 residuals whose
squared sum is ``MSE1 + MSE2`` (:class:`~contirob_gym.benchmark.problem.Evaluation`), from the
straight rod and ``n_starts - 1`` uniform starts, each run to convergence. It has no budget limit:
its evaluations (finite-difference Jacobians included) are counted and reported, and the row is
a reference beside the leaderboard, not ranked at the budget.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from contirob_gym.benchmark.methods._recast import RecastOptimizer
from contirob_gym.benchmark.protocol import register


@dataclass(frozen=True)
class LeastSquaresSettings:
    """Settings of multi-start least squares.

    Attributes
    ----------
    n_starts : int
        Number of starts (the first is the straight rod, the others uniform in the box).
    tol : float
        ``ftol = xtol = gtol`` of scipy.
    max_nfev : int
        Evaluation cap per start (scipy's; a safety net, not a benchmark budget).
    """

    n_starts: int = 8
    tol: float = 1e-12
    max_nfev: int = 2000

    def __post_init__(self) -> None:
        if self.n_starts < 1:
            raise ValueError(f"n_starts must be >= 1, got {self.n_starts}")


@register("least-squares", "multi-start scipy least_squares, unbudgeted reference")
class MultiStartLeastSquares(RecastOptimizer):
    """Multi-start trust-region least squares on the residual vector."""

    Settings = LeastSquaresSettings
    information = "residual"
    budgeted = False

    def run(self, objective) -> None:
        s = self.settings
        rng = np.random.default_rng(self.seed)
        lo, hi = self.space.lower, self.space.upper
        starts = np.vstack([(lo + hi)[None, :] / 2, self.space.uniform(rng, s.n_starts - 1)])
        for x0 in starts:
            least_squares(
                lambda x: objective(x[None, :]).residuals[0],
                x0,
                bounds=(lo, hi),
                method="trf",
                ftol=s.tol,
                xtol=s.tol,
                gtol=s.tol,
                max_nfev=s.max_nfev,
            )
