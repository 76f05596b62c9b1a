"""Reference optima: the best ``MSE1 + MSE2`` the model reaches at ``K`` (DESIGN.md section 3).

The fitness is a sum of squares of the stacked residual vector

    r(c) = [ (p(s_i; c) - p_ideal(s_i)) / (L sqrt(8)) for i = 1..8 ,  t(L; c) - t_ideal ]  (27,)

so ``|r|^2 = MSE1 + MSE2`` and the optimum is found by nonlinear least squares
(``scipy.optimize.least_squares``, Levenberg-Marquardt, MINPACK) from many starts. The Jacobian
is formed by central differences evaluated as one batched kinematics call. Starts are drawn until
the best value has been reached ``required_hits`` times (at least ``min_starts``, at most
``max_starts``); how often it was reached is recorded, as evidence that it is the global optimum.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from contirob_gym.kinematics import N_DIVISIONS, evaluate

#: Relative step of the central-difference Jacobian (cube root of machine epsilon, scaled).
_FD_STEP = 1e-6


@dataclass(frozen=True)
class OptimumResult:
    """Best fit of one ideal shape at ``K`` modes.

    Attributes
    ----------
    fitness, mse1, mse2 : float
        Best ``MSE1 + MSE2`` and its terms.
    coeffs : ndarray, shape (2, K)
        Coefficients reaching it.
    hits : int
        Number of starts that reached the best value (within tolerance).
    starts : int
        Number of starts run.
    """

    fitness: float
    mse1: float
    mse2: float
    coeffs: np.ndarray
    hits: int
    starts: int


class _Residuals:
    """Stacked residuals and their batched central-difference Jacobian for one target."""

    def __init__(self, ideal_points: np.ndarray, ideal_tcp: np.ndarray, length: float, K: int):
        self.q = np.asarray(ideal_points, float).reshape(N_DIVISIONS, 3)
        self.t = np.asarray(ideal_tcp, float).reshape(3)
        self.length = float(length)
        self.K = K
        n = 2 * K
        self._steps = np.concatenate([np.eye(n), -np.eye(n)]) * _FD_STEP

    def batch(self, c: np.ndarray) -> np.ndarray:
        """Residuals of a batch of flat coefficient vectors, shape ``(B, 27)``."""
        return evaluate(c, self.q, self.t, self.length, K=self.K).residuals

    def __call__(self, c: np.ndarray) -> np.ndarray:
        return self.batch(c[None])[0]

    def jac(self, c: np.ndarray) -> np.ndarray:
        r = self.batch(c[None] + self._steps)
        n = 2 * self.K
        return ((r[:n] - r[n:]) / (2.0 * _FD_STEP)).T


def reference_optimum(
    ideal_points: np.ndarray,
    ideal_tcp: np.ndarray,
    length: float,
    K: int,
    rng: np.random.Generator,
    *,
    initial: list[np.ndarray] | None = None,
    start_scale: float = np.pi,
    min_starts: int = 6,
    max_starts: int = 32,
    required_hits: int = 3,
) -> OptimumResult:
    """Multi-start least-squares optimum of ``MSE1 + MSE2`` for one ideal shape.

    Parameters
    ----------
    ideal_points : ndarray, shape (8, 3)
        Ideal division points.
    ideal_tcp : ndarray, shape (3,)
        Ideal TCP vector.
    length : float
        Backbone length.
    K : int
        Modes per axis.
    rng : numpy.random.Generator
        Draws the random starts.
    initial : list of ndarray, optional
        Extra deterministic starts (flat ``(2K,)``), tried after the zero start (for example the
        optimum at a smaller ``K`` padded with zeros).
    start_scale : float
        Random starts are uniform in ``[-start_scale / (i + 1), start_scale / (i + 1)]`` for mode
        ``i``.
    min_starts, max_starts : int
        Bounds on the number of starts.
    required_hits : int
        Stop once the best value has been reached this many times (after ``min_starts``).

    Returns
    -------
    OptimumResult
    """
    if not isinstance(rng, np.random.Generator):
        raise ValueError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    if not 1 <= min_starts <= max_starts:
        raise ValueError(f"need 1 <= min_starts <= max_starts, got {min_starts}, {max_starts}")
    res = _Residuals(ideal_points, ideal_tcp, length, K)
    n = 2 * K
    fixed = [np.zeros(n)] + [np.asarray(x, float).reshape(n) for x in (initial or [])]
    limits = np.tile(start_scale / (np.arange(K) + 1.0), 2)
    values: list[float] = []
    best_x = fixed[0]
    best_f = np.inf
    for i in range(max_starts):
        x0 = fixed[i] if i < len(fixed) else rng.uniform(-limits, limits)
        sol = least_squares(res, x0, jac=res.jac, method="lm", xtol=1e-12, ftol=1e-14, gtol=1e-14)
        f = float(sol.fun @ sol.fun)
        values.append(f)
        if f < best_f:
            best_f, best_x = f, sol.x
        hits = _count_hits(values, best_f)
        if i + 1 >= min_starts and hits >= required_hits:
            break
    r = res(best_x)
    m1 = float(r[:-3] @ r[:-3])
    m2 = float(r[-3:] @ r[-3:])
    return OptimumResult(
        fitness=m1 + m2,
        mse1=m1,
        mse2=m2,
        coeffs=best_x.reshape(2, K),
        hits=_count_hits(values, best_f),
        starts=len(values),
    )


def _count_hits(values: list[float], best: float) -> int:
    """Starts whose value is within ``1e-10 + 1e-6 * best`` of the best."""
    tol = 1e-10 + 1e-6 * best
    return int(sum(v <= best + tol for v in values))
