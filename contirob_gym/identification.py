"""``contirob_gym.identify``: the Chebyshev coefficients of backbone shapes, batched.

Given ideal division points ``q_i`` (at ``s_i = i L / 8``) and TCP vectors, :func:`identify`
minimises ``MSE1 + MSE2 = |r(c)|^2`` over the coefficients (docs/design.md §2) by
Levenberg-Marquardt on the 27 residuals ``r = ((p(s_i) - q_i) / (L sqrt 8), t(L) - t_ideal)``
with the analytic Jacobian of the compiled Magnus integrator
(:func:`contirob_gym.kinematics.division_poses_jacobian`), from the straight rod (or a given
guess). The solver is one compiled, batched kernel: blocks of shapes iterate in lockstep, each
with its own damping, and every shape's result is independent of the batch it is in.

Algorithm (Marquardt, SIAM J. Appl. Math. 11(2), 1963; Nielsen's damping update, IMM-REP-1999-05,
reduced to fixed factors):

- at ``c``: ``r``, ``J = dr/dc`` (charged :data:`~contirob_gym.kinematics.JACOBIAN_COST`
  evaluations), ``H = J^T J``, ``g = J^T r``;
- step ``(H + lambda diag(H)) d = -g`` by Cholesky; the trial ``c + d`` costs one evaluation;
- accepted if it lowers the fitness (``lambda /= 3``), else ``lambda *= 4`` and a new step;
- stop when the fitness falls by at most ``ftol`` relative, the step is below ``xtol``
  relative, no damping gives a descent step, or the evaluation budget is spent.

**Fallback.** With the fallback on, the first start may use half of the budget. A shape whose
first run has not converged (budget spent, or a non-finite value), has
converged outside the physical range ``|c| <= 2 pi`` (a coefficient that winds the backbone more
than a full turn: the outer local minima of the landscape), or, when ``refit_above`` is given, has
converged to a fitness above it, is restarted from a small deterministic set of starts,
:data:`FALLBACK_STARTS` (first-mode bends of +-pi/2 and +-pi about either axis), sharing the
remaining budget; the best result wins and all evaluations are counted. Steps are at most 1 rad
long (a trust radius in coefficient space), so large bends are approached gradually.

**Partial sensing.** ``mask`` selects the sensed division points. The residual then covers the
``m`` sensed points with weight ``1 / (L sqrt m)`` (so ``MSE1`` is the mean over the sensed points)
plus the TCP vector; unsensed points are ignored and may be NaN.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from contirob_gym.kinematics import (
    DEFAULT_SEGMENTS,
    JACOBIAN_COST,
    N_DIVISIONS,
    _check_length,
    _check_positive_int,
    _kernels,
    as_coefficients,
    evaluate,
    sum_of_squares,
)

if TYPE_CHECKING:
    from contirob_gym.datasets import ShapeSet
    from contirob_gym.measurements import Measurements
    from contirob_gym.priors import Prior

#: Default evaluation budget per shape (forward evaluations plus ``JACOBIAN_COST`` per Jacobian).
DEFAULT_BUDGET = 1000
#: Coefficients beyond this (radians) wind the backbone more than a full turn: a converged fit out
#: there is taken for one of the landscape's outer local minima and refitted.
PHYSICAL_RANGE = 2.0 * np.pi
#: Fallback starts ``(c_x0, c_y0)``, radians: bends of the whole backbone about x or y.
FALLBACK_STARTS = (
    (np.pi / 2, 0.0),
    (-np.pi / 2, 0.0),
    (0.0, np.pi / 2),
    (0.0, -np.pi / 2),
    (np.pi, 0.0),
    (-np.pi, 0.0),
    (0.0, np.pi),
    (0.0, -np.pi),
)


@dataclass(frozen=True)
class Identification:
    """Result of :func:`identify` for a batch of shapes (leading shape ``...``).

    Attributes
    ----------
    coeffs : ndarray, shape (..., 2, K)
        Identified coefficients.
    mse1, mse2, fitness : ndarray, shape (...)
        The objectives at ``coeffs`` (``MSE1`` over the sensed points when a mask was given).
    evaluations : ndarray of int, shape (...)
        Model evaluations used: one per forward evaluation, ``JACOBIAN_COST`` per Jacobian.
    iterations : ndarray of int, shape (...)
        Accepted-or-rejected LM steps over all starts.
    converged : ndarray of bool, shape (...)
        Whether a stopping test other than the budget ended the best start.
    starts : ndarray of int, shape (...)
        Starts run (1, or ``1 + len(FALLBACK_STARTS)`` after the fallback).
    """

    coeffs: np.ndarray
    mse1: np.ndarray
    mse2: np.ndarray
    fitness: np.ndarray
    evaluations: np.ndarray
    iterations: np.ndarray
    converged: np.ndarray
    starts: np.ndarray


def _mask(mask: np.typing.ArrayLike | None, batch_shape: tuple[int, ...]) -> np.ndarray:
    if mask is None:
        return np.ones((*batch_shape, N_DIVISIONS), dtype=bool)
    arr = np.asarray(mask)
    if arr.dtype != np.bool_:
        raise ValueError(
            f"mask must be a boolean array of shape (..., {N_DIVISIONS}), got {arr.dtype}"
        )
    if arr.ndim < 1 or arr.shape[-1] != N_DIVISIONS:
        raise ValueError(f"mask must have shape (..., {N_DIVISIONS}), got {arr.shape}")
    try:
        arr = np.broadcast_to(arr, (*batch_shape, N_DIVISIONS))
    except ValueError:
        raise ValueError(
            f"mask of shape {arr.shape} does not broadcast to the batch {batch_shape}"
        ) from None
    if not arr.any(axis=-1).all():
        raise ValueError("mask must select at least one division point of every shape")
    return arr


def _run(
    x: np.ndarray,
    q: np.ndarray,
    t: np.ndarray,
    w: np.ndarray,
    length: float,
    total: int,
    per: int,
    budget: int,
    ftol: float,
    xtol: float,
    jac_cost: int = JACOBIAN_COST,
    solver: Callable[..., None] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    n = x.shape[0]
    out_f = np.empty(n)
    out_e = np.empty(n, dtype=np.int64)
    out_i = np.empty(n, dtype=np.int64)
    out_c = np.empty(n, dtype=np.bool_)
    K = x.shape[1] // 2
    (_kernels._lm_solve if solver is None else solver)(
        x, q, t, w, length, total, per, _kernels.gauss_basis(total, K),
        _kernels.magnus_basis(total, K), int(budget), int(jac_cost), float(ftol),
        float(xtol), out_f, out_e, out_i, out_c,
    )  # fmt: skip
    return out_f, out_e, out_i, out_c


@dataclass(frozen=True)
class WarmStart:
    """An amortised warm start for :func:`identify`: the nearest of a table of optima.

    For a reading ``(q, t)`` the start is the table's coefficient vector whose model shape has
    the lowest fitness on that reading (the straight rod ``c = 0`` is always in the table). The
    table stores each entry's features, its model division points and TCP vector in the
    residual's scaling, ``f(c) = (p_i(c) / (L sqrt 8), t(c))`` (27,), so that for a reading with
    the features ``f_r`` the fitness of entry ``c`` is exactly ``|f(c) - f_r|^2`` (and with a
    mask the weighted sum over the sensed points): the look-up is a brute-force nearest
    neighbour (one matrix product), no model evaluation.

    Attributes
    ----------
    coeffs : ndarray, shape (n, 2K)
        Table entries, flat.
    features : ndarray, shape (n, 27)
    length : float
        The backbone length the features were computed at.
    evaluations : int
        Forward evaluations spent building the table (one per entry; the labels' own cost, the
        reference optima, is the dataset's).
    """

    coeffs: np.ndarray
    features: np.ndarray
    length: float
    evaluations: int

    @property
    def K(self) -> int:
        """Modes per axis of the table."""
        return int(self.coeffs.shape[1] // 2)

    @classmethod
    def from_coefficients(
        cls, coeffs: np.typing.ArrayLike, length: float, K: int | None = None
    ) -> WarmStart:
        """A table of the given coefficients ``(n, 2, K)`` or ``(n, 2K)`` (plus ``c = 0``)."""
        from contirob_gym.kinematics import division_poses

        c = as_coefficients(coeffs, K)
        c = c.reshape(-1, 2, c.shape[-1])
        c = np.concatenate([np.zeros((1, *c.shape[1:])), c])
        length = _check_length(length)
        p, t = division_poses(c, length)
        feats = np.concatenate(
            [p.reshape(len(c), 3 * N_DIVISIONS) / (length * np.sqrt(N_DIVISIONS)), t], axis=1
        )
        flat = np.ascontiguousarray(c.reshape(len(c), -1))
        return cls(coeffs=flat, features=feats, length=length, evaluations=len(c))

    @classmethod
    def from_shapes(cls, shapes: ShapeSet, K: int) -> WarmStart:
        """The table of a split's reference optima at ``K``, e.g. of
        ``load("v0", "train", robot)``."""
        return cls.from_coefficients(shapes.optimum(K).coeffs, shapes.length, K)

    def starts(self, q: np.ndarray, t: np.ndarray, w: np.ndarray) -> np.ndarray:
        """Starts ``(B, 2K)`` for readings ``q (B, 8, 3)``, ``t (B, 3)`` with point weights
        ``w (B, 8)`` (``1 / (L sqrt m)`` on the ``m`` sensed points, else 0)."""
        n = q.shape[0]
        # per residual component weights: the features carry 1 / (L sqrt 8) already
        scale = np.sqrt(N_DIVISIONS) * self.length * np.repeat(w, 3, axis=1)  # (B, 24)
        wr = np.concatenate([scale, np.ones((n, 3))], axis=1) ** 2  # (B, 27)
        reading = np.concatenate(
            [q.reshape(n, 3 * N_DIVISIONS) / (self.length * np.sqrt(N_DIVISIONS)), t], axis=1
        )
        f = self.features
        d2 = (
            wr @ (f * f).T
            - 2.0 * (wr * reading) @ f.T
            + (wr * reading * reading).sum(axis=1)[:, None]
        )
        return self.coeffs[np.argmin(d2, axis=1)].copy()


def _nearly_square(
    mask: np.typing.ArrayLike | None,
    K: int,
    points: np.typing.ArrayLike,
    tcp: np.typing.ArrayLike | None,
) -> bool:
    """Whether a valid mask leaves some shape at most one residual more than coefficients
    (``3 m + 3 <= 2 K + 1``, ``m`` sensed points): the general path's case in ``method="auto"``.
    An invalid mask (or inputs) gives False, so that the fast path raises its own error."""
    if mask is None or tcp is None:
        return False
    try:
        q, t = np.shape(points), np.shape(tcp)
        m = _mask(mask, np.broadcast_shapes(q[:-2], t[:-1]))
    except ValueError:
        return False
    return bool(np.any(3 * m.sum(axis=-1) + 3 <= 2 * K + 1))


def _check_fast_inputs(q: np.ndarray, t: np.ndarray, m: np.ndarray, length: float) -> None:
    """Sanity checks of the 8-point form: unit tangents and points in the length's units."""
    from contirob_gym.measurements import UNIT_RATIO, UNIT_TOLERANCE

    norm = np.linalg.norm(t, axis=-1)
    dev = np.abs(norm - 1.0)
    if np.any(dev > UNIT_TOLERANCE):
        i = [int(k) for k in np.argwhere(dev > UNIT_TOLERANCE)[0]]
        raise ValueError(
            f"ideal_tcp{i} has norm {float(norm[tuple(i)]):.6g}: the TCP vector must be the unit "
            f"tip tangent (|t| within {UNIT_TOLERANCE:g} of 1); normalise it, t / |t|"
        )
    # every point of an inextensible backbone of length L based at the origin is within L of it
    reach = np.sqrt(np.where(m, np.einsum("...ij,...ij->...i", q, q), 0.0).max(axis=-1))
    if np.any(reach > UNIT_RATIO * length):
        i = [int(k) for k in np.argwhere(reach > UNIT_RATIO * length)[0]]
        raise ValueError(
            f"ideal_points{i} reach {float(reach[tuple(i)]):.4g} from the base, "
            f"{float(reach[tuple(i)]) / length:.0f} times the length {length:.4g}: points in mm "
            "with the length in m? Give every quantity in metres"
        )
    if np.any(reach * UNIT_RATIO**2 < length):
        i = [int(k) for k in np.argwhere(reach * UNIT_RATIO**2 < length)[0]]
        raise ValueError(
            f"ideal_points{i} lie within {float(reach[tuple(i)]):.4g} of the base, a backbone of "
            f"length {length:.4g} cannot: points in m with the length in mm? Give every "
            "quantity in metres"
        )


def _prior_fit(meas: Measurements, K: int, prior: Prior, kw: dict) -> Identification:
    """The general path with a prior: :func:`contirob_gym.priors.map_fit`."""
    from contirob_gym.priors import map_fit

    return map_fit(meas, K, prior, **kw)


def identify(
    ideal_points: np.typing.ArrayLike | ShapeSet | Measurements,
    ideal_tcp: np.typing.ArrayLike | None = None,
    *,
    K: int = 3,
    length: float | None = None,
    initial: np.typing.ArrayLike | None = None,
    budget: int = DEFAULT_BUDGET,
    mask: np.typing.ArrayLike | None = None,
    fallback: bool = True,
    refit_above: float | None = None,
    ftol: float = 1e-15,
    xtol: float = 1e-12,
    n_segments: int = DEFAULT_SEGMENTS,
    s: np.typing.ArrayLike | None = None,
    method: str = "auto",
    prior: Prior | None = None,
    warm_start: WarmStart | None = None,
) -> Identification:
    """Identify the Chebyshev coefficients of a batch of backbone shapes.

    Two solvers sit behind this function; which one runs is decided by the inputs alone:

    - **The fast path** (the benchmark's, unchanged bit for bit): ``ideal_points`` of shape
      ``(..., 8, 3)`` (or a ShapeSet) *and* ``ideal_tcp`` given, no ``s``, and either no
      ``mask`` or a mask that leaves every shape at least two residuals more than coefficients
      (``3 m + 3 >= 2 K + 2``, ``m`` sensed points). The compiled batched Levenberg-Marquardt of
      the module docstring.
    - **The general path** (:func:`contirob_gym.measurements.fit`: ``scipy.optimize.least_squares``
      TRF per shape with the analytic Jacobian), for everything else: a
      :class:`~contirob_gym.measurements.Measurements` (points at any arc lengths, markers with
      offsets, tangents or orientations anywhere, weights, covariances, base pose, length,
      prior); no tip tangent (``ideal_tcp=None``); points at arc lengths ``s``; a nearly square
      masked fit (``3 m + 3 <= 2 K + 1`` on some shape, for example K = 7 with 4 points, where
      the fast path's LM stalls); a ``prior``; or ``method="general"``. It returns a
      :class:`~contirob_gym.measurements.MeasurementFit` (an ``Identification`` with the base
      pose, the length and the RMS point error).

    Parameters
    ----------
    ideal_points : array_like, shape (..., 8, 3) or (..., M, 3), ShapeSet, or Measurements
        Ideal division points ``p(s_i)``, ``s_i = i L / 8``, ``i = 1..8`` (the base excluded), or
        ``M`` points at the arc lengths ``s``. A :class:`~contirob_gym.datasets.ShapeSet`
        supplies points, TCP vectors and length; a ``Measurements`` everything (then
        ``ideal_tcp``, ``mask`` and ``s`` must be None and ``length`` None or its length).
    ideal_tcp : array_like, shape (..., 3), optional
        Ideal unit tip tangents; None when no tangent is measured (general path).
    K : int
        Chebyshev modes per axis of the model.
    length : float, optional
        Backbone length ``L > 0`` (default 1, or the ShapeSet's).
    initial : array_like, shape (..., 2, K) or (..., 2K), optional
        Start of the fit (broadcast over the batch); default the straight rod ``c = 0``.
    budget : int
        Evaluations per shape, all starts together (a Jacobian costs ``JACOBIAN_COST``); with
        ``fallback`` the first start may use half of it.
    mask : array_like of bool, shape (..., 8), optional
        Sensed division points (see the module docstring); default all eight.
    fallback : bool
        Restart shapes that did not converge, or converged above ``refit_above``, from
        :data:`FALLBACK_STARTS`.
    refit_above : float, optional
        Fitness above which a converged first run is also refitted (a task-specific level: the
        physical optima of dataset v0 lie between about 1e-12 and 1e-4).
    ftol, xtol : float
        Relative fitness-reduction and step tolerances.
    n_segments : int
        Integration resolution of the model.
    s : array_like, shape (M,), optional
        Arc lengths (m) of the ``M`` rows of ``ideal_points`` (general path); ``ideal_tcp`` is
        then the tangent at ``s = L``.
    method : {"auto", "fast", "general", "tangent"}
        ``"auto"`` chooses as above; ``"fast"`` insists on the fast path (for nearly square masks
        too; ``ValueError`` without a TCP vector or with ``s``); ``"general"`` always takes the
        general path. ``"tangent"`` (benchmark protocol 3) is the fast path's algorithm on the
        protocol-3 kernels of :mod:`contirob_gym.kinematics._tangent`: the fused Jacobian
        (charged :data:`contirob_gym.protocols.protocol3.costs.JACOBIAN_COST_BY_K` ``[K]``
        evaluations, the published ``JACOBIAN_COST`` at a K the table lacks), blocks as wide as
        the instruction set suits and a scalar path for the shapes that do not fill a block, so
        one shape per call runs no idle lanes; its numbers differ from ``"fast"`` in the last
        bits of the Jacobian and in the evaluation count.
    prior : Prior, optional
        A Gaussian prior over the coefficients (:class:`contirob_gym.priors.Prior`, e.g.
        :func:`~contirob_gym.priors.learn_prior`): the general path then fits the MAP
        ``|r|^2 + lambda |U^{-1}(c - mu)|^2`` (:func:`contirob_gym.priors.map_fit`, starting
        from the prior mean unless ``initial`` is given). None (default): no prior, every path
        as above.
    warm_start : WarmStart, optional
        With ``method="tangent"`` and no ``initial``: start every shape from its nearest table
        entry (:class:`WarmStart`, e.g. ``WarmStart.from_shapes(load("v0", "train", robot),
        K)``), an amortised start that needs no model evaluation.

    Returns
    -------
    Identification
        (A :class:`~contirob_gym.measurements.MeasurementFit` from the general path.)

    Raises
    ------
    ValueError
        Wrong shapes, NaN or infinite sensed inputs, ``length <= 0``, a bad mask, budget or K; a
        TCP vector that is not a unit vector; points in other units than the length (a likely
        mm/m mix-up); too few measurements for K (general path).

    Examples
    --------
    >>> import numpy as np, contirob_gym as cg
    >>> c = np.array([[0.8, -0.1, 0.02], [0.3, 0.05, 0.0]])
    >>> p, t = cg.kinematics.division_poses(c, 0.2)
    >>> res = cg.identify(p, t, K=3, length=0.2)
    >>> bool(np.allclose(res.coeffs, c, atol=1e-9)), bool(res.fitness < 1e-20)
    (True, True)
    """
    from contirob_gym.datasets import ShapeSet
    from contirob_gym.measurements import Measurements, fit

    if method not in ("auto", "fast", "general", "tangent"):
        raise ValueError(f"method must be 'auto', 'fast', 'general' or 'tangent', got {method!r}")
    if warm_start is not None and method != "tangent":
        raise ValueError("warm_start needs method='tangent'")
    general_kw = {"initial": initial, "budget": budget, "fallback": fallback,
                  "refit_above": refit_above, "ftol": ftol, "xtol": xtol,
                  "n_segments": n_segments}  # fmt: skip
    if isinstance(ideal_points, Measurements):
        if ideal_tcp is not None or mask is not None or s is not None:
            raise ValueError("with a Measurements, ideal_tcp, mask and s must be None")
        if length is not None and float(length) != ideal_points.length:
            raise ValueError(
                f"length={length!r} disagrees with the Measurements' {ideal_points.length}"
            )
        if method in ("fast", "tangent"):
            raise ValueError(
                f"method={method!r} takes (..., 8, 3) points and a TCP vector, not a Measurements"
            )
        if prior is not None:
            return _prior_fit(ideal_points, K, prior, general_kw)
        return fit(ideal_points, K, **general_kw)  # type: ignore[arg-type]
    if isinstance(ideal_points, ShapeSet):
        shapes = ideal_points
        if ideal_tcp is not None:
            raise ValueError("ideal_tcp must be None when ideal_points is a ShapeSet")
        if length is not None and float(length) != float(shapes.length):
            raise ValueError(f"length={length!r} disagrees with the ShapeSet's {shapes.length}")
        ideal_points, ideal_tcp, length = shapes.division_points, shapes.tcp, shapes.length
    K = _check_positive_int(K, "K")
    length = _check_length(1.0 if length is None else length)
    general = (
        method == "general"
        or prior is not None
        or ideal_tcp is None
        or s is not None
        or (method == "auto" and _nearly_square(mask, K, ideal_points, ideal_tcp))
    )
    if general:
        if method in ("fast", "tangent"):
            if prior is not None:
                raise ValueError(f"method={method!r} has no prior term: drop prior= or the method")
            raise ValueError(
                f"method={method!r} needs (..., 8, 3) points and a TCP vector, without s"
            )
        pts = np.asarray(ideal_points, dtype=np.float64)
        if s is not None:
            if mask is not None:
                raise ValueError("mask selects among s = i L / 8; with s, give NaN rows instead")
            tcp = (
                None if ideal_tcp is None else np.asarray(ideal_tcp, dtype=np.float64)[..., None, :]
            )
            meas = Measurements(length=length, s=np.asarray(s), points=pts, tangents=tcp)
        else:
            if pts.ndim < 2 or pts.shape[-2:] != (N_DIVISIONS, 3):
                raise ValueError(
                    f"ideal_points must have shape (..., {N_DIVISIONS}, 3) at s = i L / 8, got "
                    f"{pts.shape}; for points at other arc lengths pass s= (m) or a Measurements"
                )
            meas = Measurements.from_division_points(pts, ideal_tcp, length, mask=mask)
        if prior is not None:
            return _prior_fit(meas, K, prior, general_kw)
        return fit(meas, K, **general_kw)  # type: ignore[arg-type]
    assert ideal_tcp is not None
    n_segments = _check_positive_int(n_segments, "n_segments")
    if isinstance(budget, bool) or not isinstance(budget, int | np.integer):
        raise ValueError(f"budget must be an integer, got {budget!r}")
    jac_cost, solver = JACOBIAN_COST, None
    if method == "tangent":
        from contirob_gym.kinematics import _tangent
        from contirob_gym.protocols.protocol3.costs import JACOBIAN_COST_BY_K

        jac_cost, solver = JACOBIAN_COST_BY_K.get(K, JACOBIAN_COST), _tangent._lm_solve
        if warm_start is not None and (warm_start.K != K or warm_start.length != length):
            raise ValueError(
                f"warm_start was built for K={warm_start.K}, L={warm_start.length:g}, "
                f"not K={K}, L={length:g}"
            )
    if budget < jac_cost + 1:
        raise ValueError(f"budget must be >= {jac_cost + 1} (one LM step), got {budget}")
    limits = [("ftol", ftol), ("xtol", xtol)]
    if refit_above is not None:
        limits.append(("refit_above", refit_above))
    for name, tol in limits:
        try:
            ok = bool(np.isfinite(float(tol)) and float(tol) >= 0.0)
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise ValueError(f"{name} must be a finite number >= 0, got {tol!r}")
    q = np.asarray(ideal_points, dtype=np.float64)
    t = np.asarray(ideal_tcp, dtype=np.float64)
    if q.ndim < 2 or q.shape[-2:] != (N_DIVISIONS, 3):
        raise ValueError(
            f"ideal_points must have shape (..., {N_DIVISIONS}, 3) at s = i L / 8, got "
            f"{q.shape}; for points at other arc lengths pass s= (m) or a Measurements"
        )
    if t.ndim < 1 or t.shape[-1] != 3:
        raise ValueError(f"ideal_tcp must have shape (..., 3), got {t.shape}")
    try:
        batch_shape = np.broadcast_shapes(q.shape[:-2], t.shape[:-1])
    except ValueError:
        raise ValueError(
            f"ideal_points {q.shape} and ideal_tcp {t.shape} have incompatible batch shapes"
        ) from None
    if initial is not None:
        try:
            c0 = as_coefficients(initial, K)
        except ValueError as exc:
            raise ValueError(str(exc).replace("coeffs ", "initial ", 1)) from None
        try:
            batch_shape = np.broadcast_shapes(batch_shape, c0.shape[:-2])
        except ValueError:
            raise ValueError(f"initial {c0.shape} does not broadcast to the batch") from None
    m = _mask(mask, batch_shape)
    q = np.broadcast_to(q, (*batch_shape, N_DIVISIONS, 3))
    t = np.broadcast_to(t, (*batch_shape, 3))
    if not np.all(np.isfinite(t)):
        raise ValueError("ideal_tcp must be finite, got NaN or infinity")
    if not np.all(np.isfinite(q[m])):
        raise ValueError("ideal_points must be finite at the sensed points, got NaN or infinity")
    _check_fast_inputs(q, t, m, length)
    n = int(np.prod(batch_shape, dtype=np.int64))
    qf = np.ascontiguousarray(np.where(m[..., None], q, 0.0).reshape(n, N_DIVISIONS, 3))
    tf = np.ascontiguousarray(t.reshape(n, 3))
    mf = m.reshape(n, N_DIVISIONS)
    w = np.ascontiguousarray(
        np.where(mf, 1.0 / (length * np.sqrt(mf.sum(axis=1, keepdims=True))), 0.0)
    )
    x = np.zeros((n, 2 * K))
    if initial is not None:
        x[:] = np.broadcast_to(c0, (*batch_shape, 2, K)).reshape(n, 2 * K)
    elif warm_start is not None:
        x[:] = warm_start.starts(qf, tf, w)
    per = -(-n_segments // N_DIVISIONS)
    total = per * N_DIVISIONS
    # with the fallback on, the first start gets half of the budget, so that a shape it does not
    # solve has the other half for the restarts
    first = budget // 2 if fallback else budget
    first = max(first, jac_cost + 1)
    f, evals, iters, conv = _run(
        x, qf, tf, w, length, total, per, first, ftol, xtol, jac_cost, solver
    )
    conv &= np.isfinite(f)
    starts = np.ones(n, dtype=np.int64)
    wild = np.abs(x).max(axis=1) > PHYSICAL_RANGE
    high = f > (np.inf if refit_above is None else refit_above)
    redo = np.flatnonzero(~conv | ~np.isfinite(f) | wild | high)
    if fallback and redo.size:
        n_s = len(FALLBACK_STARTS)
        share = (budget - evals[redo]) // n_s
        fits = share >= jac_cost + 1
        redo, share = redo[fits], share[fits]
        if redo.size:
            xs: np.ndarray = np.zeros((redo.size, n_s, 2 * K))
            for j, (bx, by) in enumerate(FALLBACK_STARTS):
                xs[:, j, 0] = bx
                xs[:, j, K] = by
            xs = xs.reshape(-1, 2 * K)
            rep = np.repeat(redo, n_s)
            # one kernel call per distinct share keeps every start's budget exact
            fs: np.ndarray = np.empty(rep.size)
            es = np.empty(rep.size, dtype=np.int64)
            its = np.empty(rep.size, dtype=np.int64)
            cs = np.empty(rep.size, dtype=np.bool_)
            shares = np.repeat(share, n_s)
            for b in np.unique(shares):
                sel = np.flatnonzero(shares == b)
                sub = np.ascontiguousarray(xs[sel])
                r = rep[sel]
                fs[sel], es[sel], its[sel], cs[sel] = _run(
                    sub,
                    qf[r],
                    tf[r],
                    w[r],
                    length,
                    total,
                    per,
                    int(b),
                    ftol,
                    xtol,
                    jac_cost,
                    solver,
                )
                xs[sel] = sub
            fs = np.where(np.isfinite(fs), fs, np.inf).reshape(redo.size, n_s)
            best = np.argmin(fs, axis=1)
            rows = np.arange(redo.size)
            better = fs[rows, best] < np.where(np.isfinite(f[redo]), f[redo], np.inf)
            xs = xs.reshape(redo.size, n_s, 2 * K)
            evals[redo] += es.reshape(redo.size, n_s).sum(axis=1)
            iters[redo] += its.reshape(redo.size, n_s).sum(axis=1)
            starts[redo] += n_s
            tgt = redo[better]
            x[tgt] = xs[rows[better], best[better]]
            conv[tgt] = cs.reshape(redo.size, n_s)[rows[better], best[better]]
    coeffs = x.reshape(*batch_shape, 2, K)
    q0 = np.where(m[..., None], q, 0.0)
    ev = evaluate(coeffs, q0, t, length, n_segments, K=K)
    if mask is None:
        mse1 = ev.mse1
    else:
        d = (ev.points - q0) * m[..., None]
        mse1 = sum_of_squares(d.reshape(*batch_shape, 3 * N_DIVISIONS)) / (
            m.sum(axis=-1) * length * length
        )
    return Identification(
        coeffs=coeffs,
        mse1=mse1,
        mse2=ev.mse2,
        fitness=mse1 + ev.mse2,
        evaluations=evals.reshape(batch_shape),
        iterations=iters.reshape(batch_shape),
        converged=conv.reshape(batch_shape),
        starts=starts.reshape(batch_shape),
    )
