"""Reference optima: the best ``MSE1 + MSE2`` the model reaches at ``K`` (docs/design.md §3).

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
    evaluations : int
        Model evaluations used, every start together: one per residual vector, the
        central-difference Jacobian's included (``4K`` per Jacobian).
    """

    fitness: float
    mse1: float
    mse2: float
    coeffs: np.ndarray
    hits: int
    starts: int
    evaluations: int = 0


class _Residuals:
    """Stacked residuals and their batched central-difference Jacobian for one target."""

    def __init__(self, ideal_points: np.ndarray, ideal_tcp: np.ndarray, length: float, K: int):
        self.q = np.asarray(ideal_points, float).reshape(N_DIVISIONS, 3)
        self.t = np.asarray(ideal_tcp, float).reshape(3)
        self.length = float(length)
        self.K = K
        n = 2 * K
        self._steps = np.concatenate([np.eye(n), -np.eye(n)]) * _FD_STEP
        #: Residual vectors evaluated so far (the label cost of the fit).
        self.evaluations = 0

    def batch(self, c: np.ndarray) -> np.ndarray:
        """Residuals of a batch of flat coefficient vectors, shape ``(B, 27)``."""
        self.evaluations += c.shape[0]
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
        evaluations=res.evaluations - 1,  # the final re-evaluation above is bookkeeping
    )


def _count_hits(values: list[float], best: float) -> int:
    """Starts whose value is within ``1e-10 + 1e-6 * best`` of the best."""
    tol = 1e-10 + 1e-6 * best
    return int(sum(v <= best + tol for v in values))


#: Relative tolerance within which a start counts as reaching the best value (batch_optimum).
HIT_RTOL = 1e-6


def batch_optimum(
    ideal_points: np.ndarray,
    ideal_tcp: np.ndarray,
    length: float,
    K: int,
    starts: np.ndarray,
    *,
    extra: np.ndarray | None = None,
    chain: bool = False,
    budget: int = 1000,
    counts: bool = False,
) -> dict[str, np.ndarray]:
    """Reference optima of a batch of shapes by :func:`contirob_gym.identify` from many starts.

    Every shape is fitted by Levenberg-Marquardt with the analytic Jacobian from the straight
    rod (with :func:`~contirob_gym.identify`'s fallback starts), from each of the common
    ``starts``, and from its own ``extra`` start (e.g. the optimum at a smaller ``K``, padded);
    the best fit wins. With ``chain`` the shapes are the frames of one trajectory in time order:
    every frame ``k >= 1`` is also fitted from frame ``k - 1``'s best coefficients, in order, so
    that a better basin found at one frame is carried forward.

    Parameters
    ----------
    ideal_points : ndarray, shape (N, 8, 3)
        Ideal division points.
    ideal_tcp : ndarray, shape (N, 3)
        Ideal TCP vectors.
    length : float
        Backbone length.
    K : int
        Modes per axis.
    starts : ndarray, shape (S, 2, K)
        Common starts (e.g. uniform random draws from the caller's seed).
    extra : ndarray, shape (N, 2, K), optional
        One more start per shape.
    chain : bool
        Also fit every frame from its predecessor's optimum (see above).
    budget : int
        Evaluations per fit.
    counts : bool
        Also return what the fits cost (their label cost): ``forward`` ``(N,)``, the forward
        evaluations, and ``jacobians`` ``(N,)``, the analytic Jacobians, of every fit of the
        shape together.

    Returns
    -------
    dict of str to ndarray
        ``fitness``, ``mse1``, ``mse2`` ``(N,)``, ``coeffs`` ``(N, 2, K)``, ``hits`` ``(N,)``
        (fits within :data:`HIT_RTOL` of the best, the chained one included), ``starts`` ``(N,)``
        (fits run) and ``chain_improved`` ``(N,)`` (1 where the predecessor's start won by more
        than the tolerance).
    """
    from contirob_gym.identification import identify

    q = np.asarray(ideal_points, dtype=np.float64)
    t = np.asarray(ideal_tcp, dtype=np.float64)
    n = q.shape[0]
    starts = np.asarray(starts, dtype=np.float64).reshape(-1, 2, K)
    fits = [identify(q, t, K=K, length=length, budget=budget)]
    if starts.shape[0]:
        s = starts.shape[0]
        multi = identify(
            np.broadcast_to(q, (s, *q.shape)).copy(),
            np.broadcast_to(t, (s, *t.shape)).copy(),
            K=K,
            length=length,
            initial=starts[:, None],
            budget=budget,
            fallback=False,
        )
        fits.extend(
            type(multi)(**{f: getattr(multi, f)[i] for f in multi.__dataclass_fields__})
            for i in range(s)
        )
    if extra is not None:
        fits.append(
            identify(q, t, K=K, length=length, initial=extra, budget=budget, fallback=False)
        )
    fitness = np.stack([f.fitness for f in fits])  # (C, N)
    best = np.argmin(fitness, axis=0)
    cols = np.arange(n)
    out = {
        "fitness": fitness[best, cols].copy(),
        "mse1": np.stack([f.mse1 for f in fits])[best, cols],
        "mse2": np.stack([f.mse2 for f in fits])[best, cols],
        "coeffs": np.stack([f.coeffs for f in fits])[best, cols],
    }
    n_fits = np.full(n, len(fits), dtype=np.int64)
    improved = np.zeros(n, dtype=np.int64)
    chained = np.full(n, np.inf)
    chain_cost = np.zeros((2, n), dtype=np.int64)
    if chain:
        for k in range(1, n):
            r = identify(q[k], t[k], K=K, length=length, initial=out["coeffs"][k - 1],
                         budget=budget, fallback=False)  # fmt: skip
            chained[k] = r.fitness
            chain_cost[:, k] = r.evaluations, r.iterations
            n_fits[k] += 1
            if r.fitness < out["fitness"][k]:
                if r.fitness < out["fitness"][k] * (1.0 - HIT_RTOL):
                    improved[k] = 1
                out["fitness"][k] = r.fitness
                out["mse1"][k] = r.mse1
                out["mse2"][k] = r.mse2
                out["coeffs"][k] = r.coeffs
    level = out["fitness"] * (1.0 + HIT_RTOL) + 1e-300
    hits = (fitness <= level).sum(axis=0) + (chained <= level)
    out["hits"] = hits.astype(np.int64)
    out["starts"] = n_fits
    out["chain_improved"] = improved
    if counts:
        from contirob_gym.kinematics import JACOBIAN_COST

        # identify charges one evaluation per LM step (a forward evaluation) and JACOBIAN_COST
        # per Jacobian, so the two counts are recovered from its totals
        used = np.sum([f.evaluations for f in fits], axis=0) + chain_cost[0]
        steps = np.sum([f.iterations for f in fits], axis=0) + chain_cost[1]
        jacobians, rest = np.divmod(used - steps, JACOBIAN_COST)
        if np.any(rest):
            raise RuntimeError(
                "identify's evaluation count is not steps + JACOBIAN_COST x Jacobians"
            )
        out["forward"] = steps.astype(np.int64)
        out["jacobians"] = jacobians.astype(np.int64)
    return out
