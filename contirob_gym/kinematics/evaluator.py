"""The one batched evaluator of the objectives: residuals, MSE1, MSE2 and their Jacobian.

For coefficients ``c`` and an ideal shape (division points ``q_i`` at ``s_i = i L / 8`` and the TCP
vector ``t_ideal``), the stacked residual of the protocol (docs/design.md §§2 and 5) is

    r(c) = ( (p(s_i; c) - q_i) / (L sqrt 8), i = 1..8 ;  t(L; c) - t_ideal )      (27,)

so that ``|r|^2 = MSE1 + MSE2``, ``MSE1 = (1/8) sum_i |p(s_i) - q_i|^2 / L^2`` and
``MSE2 = |t(L) - t_ideal|^2``. :func:`evaluate` returns all of them for a batch, and with
``jacobian=True`` also ``dr/dc`` from the analytic forward sensitivities of the compiled Magnus
integrator (:func:`division_poses_jacobian`): the exact derivative of what
:func:`~contirob_gym.kinematics.forward_kinematics` computes, not a finite difference.

The metrics, the reference optima, the benchmark problem and :func:`~contirob_gym.identify` score
coefficients through this module (``identify``'s compiled solver and the trackers' per-frame LM
still form their residuals in their kernels); its sums run in a fixed order
(:func:`sum_of_squares`), so a value never depends on the batch it is computed in.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from contirob_gym.kinematics import (
    DEFAULT_SEGMENTS,
    N_DIVISIONS,
    _check_length,
    _division_grid,
    _kernels,
    check_array,
    division_poses,
)

#: Length of the residual vector: 8 division points x 3 coordinates, then the 3 TCP components.
N_RESIDUALS = 3 * N_DIVISIONS + 3

#: Cost of one residual Jacobian in model evaluations (benchmark protocol version 2,
#: docs/design.md §5): the batched ratio (Jacobian time / forward time) that ``contirob bench
#: kinematics`` measured when the protocol was published (4.4-5.9), rounded up, frozen with the
#: protocol version. The fused Jacobian pass measures about 3.8-4.2 since; the frozen charge is
#: conservative and stays. Finite differences cost ``2K + 1``.
JACOBIAN_COST = 6


def sum_of_squares(d: np.ndarray) -> np.ndarray:
    """``sum_j d[..., j]**2`` accumulated left to right over the last axis.

    A fixed order of elementwise additions, so a value never depends on the batch it is computed
    in (``np.einsum`` and ``np.sum`` reductions can differ in the last bit between batch shapes).
    The squares are numpy's; the additions run in a compiled loop (:func:`_kernels.row_sums`), the
    same additions in the same order as a Python loop over the columns, without its overhead.

    Parameters
    ----------
    d : ndarray, shape (..., m)

    Returns
    -------
    ndarray, shape (...)
    """
    sq = d * d
    flat = np.ascontiguousarray(sq.reshape(-1, sq.shape[-1]))
    return _kernels.row_sums(flat).reshape(sq.shape[:-1])


def division_poses_jacobian(
    coeffs: np.typing.ArrayLike,
    length: float = 1.0,
    n: int = N_DIVISIONS,
    n_segments: int = DEFAULT_SEGMENTS,
    *,
    K: int | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Division points, tip tangent and their exact derivatives with respect to the coefficients.

    The forward sensitivities of the sixth-order Magnus steps and the SE(3) exponential (see
    :mod:`contirob_gym.kinematics._kernels`): a perturbation ``dc`` moves the pose by
    ``dg = hat(zeta) g`` with the spatial twist ``zeta_k = zeta_{k-1} + Ad_{g_{k-1}} J_l(Omega_k)
    dOmega_k``, so ``dp = zeta_w x p + zeta_v`` and ``dt = zeta_w x t``.

    Parameters
    ----------
    coeffs : array_like, shape (..., 2, K) or (..., 2K)
        Dimensionless Chebyshev coefficients.
    length : float
        Backbone length ``L > 0``.
    n : int
        Number of division points.
    n_segments : int
        Requested integration resolution (rounded up to a multiple of ``n``).
    K : int, optional
        Modes per axis, to disambiguate flat input.

    Returns
    -------
    points : ndarray, shape (..., n, 3)
        ``p(s_i)``, bit-identical to :func:`~contirob_gym.kinematics.division_poses`.
    tcp : ndarray, shape (..., 3)
        ``t = R(L) e3``, bit-identical to it.
    d_points : ndarray, shape (..., n, 3, 2K)
        ``dp(s_i) / dc`` in the flat coefficient order ``(c_x0, .., c_y{K-1})``.
    d_tcp : ndarray, shape (..., 3, 2K)
        ``dt / dc``.
    """
    c, length, per, total = _division_grid(coeffs, length, n, n_segments, K)
    batch_shape = c.shape[:-2]
    flat = np.ascontiguousarray(c.reshape(-1, 2, c.shape[-1]))
    p, r, dp, dt = _kernels.integrate_jacobian(flat, length, total, per)
    n_par = 2 * c.shape[-1]
    return (
        p[:, 1:].reshape(*batch_shape, n, 3),
        r[:, -1, :, 2].reshape(*batch_shape, 3),
        dp[:, 1:].reshape(*batch_shape, n, 3, n_par),
        dt[:, -1].reshape(*batch_shape, 3, n_par),
    )


@dataclass(frozen=True)
class Evaluation:
    """Objectives of a batch of coefficient vectors against ideal shapes.

    Attributes
    ----------
    mse1, mse2 : ndarray, shape (...)
        The two objectives of docs/design.md §2.
    residuals : ndarray, shape (..., 27)
        ``r`` with ``sum(r**2) = MSE1 + MSE2`` (up to rounding).
    jacobian : ndarray, shape (..., 27, 2K), or None
        ``dr / dc`` when requested.
    points : ndarray, shape (..., 8, 3)
        The model's division points.
    tcp : ndarray, shape (..., 3)
        The model's TCP vector.
    """

    mse1: np.ndarray
    mse2: np.ndarray
    residuals: np.ndarray
    jacobian: np.ndarray | None
    points: np.ndarray
    tcp: np.ndarray

    @property
    def F(self) -> np.ndarray:
        """Objective matrix ``[MSE1, MSE2]``, shape ``(..., 2)``."""
        return np.stack([self.mse1, self.mse2], axis=-1)

    @property
    def fitness(self) -> np.ndarray:
        """Scalar fitness ``MSE1 + MSE2``, shape ``(...)``."""
        return self.mse1 + self.mse2

    def __len__(self) -> int:
        return int(self.mse1.shape[0]) if self.mse1.ndim else 1


def evaluate(
    coeffs: np.typing.ArrayLike,
    ideal_points: np.typing.ArrayLike,
    ideal_tcp: np.typing.ArrayLike,
    length: float = 1.0,
    n_segments: int = DEFAULT_SEGMENTS,
    *,
    K: int | None = None,
    jacobian: bool = False,
    mask: np.typing.ArrayLike | None = None,
) -> Evaluation:
    """MSE1, MSE2, the 27 residuals and optionally their Jacobian for a batch of coefficients.

    Parameters
    ----------
    coeffs : array_like, shape (..., 2, K) or (..., 2K)
        Model coefficients.
    ideal_points : array_like, shape (..., 8, 3)
        Ideal division points (broadcast against the coefficient batch).
    ideal_tcp : array_like, shape (..., 3)
        Ideal TCP vectors (broadcast likewise).
    length : float
        Backbone length ``L``.
    n_segments : int
        Integration resolution of the model.
    K : int, optional
        Modes per axis, to disambiguate flat input.
    jacobian : bool
        Also return ``dr/dc`` (the analytic Jacobian, about :data:`JACOBIAN_COST` times the cost of
        the residuals alone).
    mask : array_like of bool, shape (8,), optional
        Sensed division points (partial sensing): ``MSE1`` is the mean over the ``m`` sensed
        points, their residuals are weighted ``1 / (L sqrt m)`` and the unsensed points' residuals
        (and Jacobian rows) are 0, so ``sum(r**2) = MSE1 + MSE2`` still holds. The ideal points
        may be anything (NaN included) where unsensed. Default: all eight.

    Returns
    -------
    Evaluation
        Arrays over the broadcast batch shape.
    """
    if mask is not None:
        return _evaluate_masked(coeffs, ideal_points, ideal_tcp, length, n_segments, K, jacobian,
                                mask)  # fmt: skip
    q = check_array(ideal_points, "ideal_points", (N_DIVISIONS, 3))
    t_ideal = check_array(ideal_tcp, "ideal_tcp", (3,))
    length = _check_length(length)
    if jacobian:
        fused = _evaluate_fused(coeffs, q, t_ideal, length, n_segments, K)
        if fused is not None:
            return fused
        points, tcp, d_points, d_tcp = division_poses_jacobian(
            coeffs, length, N_DIVISIONS, n_segments, K=K
        )
    else:
        points, tcp = division_poses(coeffs, length, N_DIVISIONS, n_segments, K=K)
    d = points - q  # broadcasts both ways: the batch of the coefficients or of the shapes
    d_t = tcp - t_ideal
    flat_d = d.reshape(*d.shape[:-2], 3 * N_DIVISIONS)
    scale = 1.0 / (length * np.sqrt(N_DIVISIONS))
    residuals = np.concatenate([flat_d * scale, d_t], axis=-1)
    jac = None
    if jacobian:
        n_par = d_tcp.shape[-1]
        jac = np.empty((*residuals.shape, n_par))
        np.multiply(d_points.reshape(*d_points.shape[:-3], -1, n_par), scale, out=jac[..., :-3, :])
        jac[..., -3:, :] = d_tcp
    return Evaluation(
        mse1=sum_of_squares(flat_d) / (N_DIVISIONS * length * length),
        mse2=sum_of_squares(d_t),
        residuals=residuals,
        jacobian=jac,
        points=points,
        tcp=tcp,
    )


def _evaluate_fused(
    coeffs: np.typing.ArrayLike,
    q: np.ndarray,
    t_ideal: np.ndarray,
    length: float,
    n_segments: int,
    K: int | None,
) -> Evaluation | None:
    """:func:`evaluate` with ``jacobian=True`` in one compiled pass
    (:func:`_kernels.residual_jacobian`), when the ideal shapes broadcast to the coefficients'
    batch shape; ``None`` otherwise (one coefficient vector against many shapes is left to the
    broadcasting path, which integrates it once). The values are those of the broadcasting path,
    bit for bit (tested)."""
    c, length, per, total = _division_grid(coeffs, length, N_DIVISIONS, n_segments, K)
    batch_shape = c.shape[:-2]
    try:
        if np.broadcast_shapes(batch_shape, q.shape[:-2], t_ideal.shape[:-1]) != batch_shape:
            return None
    except ValueError:
        return None  # the broadcasting path raises numpy's error for incompatible batches
    flat = np.ascontiguousarray(c.reshape(-1, 2, c.shape[-1]))
    n_batch = flat.shape[0]
    qb = np.broadcast_to(q, (*batch_shape, N_DIVISIONS, 3)).reshape(n_batch, N_DIVISIONS, 3)
    tb = np.broadcast_to(t_ideal, (*batch_shape, 3)).reshape(n_batch, 3)
    res, jac, points, tcp, s1, s2 = _kernels.residual_jacobian(flat, qb, tb, length, total, per)
    n_par = jac.shape[-1]
    return Evaluation(
        mse1=s1.reshape(batch_shape) / (N_DIVISIONS * length * length),
        mse2=s2.reshape(batch_shape),
        residuals=res.reshape(*batch_shape, N_RESIDUALS),
        jacobian=jac.reshape(*batch_shape, N_RESIDUALS, n_par),
        points=points.reshape(*batch_shape, N_DIVISIONS, 3),
        tcp=tcp.reshape(*batch_shape, 3),
    )


def residual_jacobian_unchecked(
    coeffs: np.ndarray, ideal_points: np.ndarray, ideal_tcp: np.ndarray, length: float,
    total: int, per: int,
) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """The residuals ``(B, 27)`` and Jacobian ``(B, 27, 2K)`` of the compiled pass behind
    :func:`evaluate` with ``jacobian=True``, without its input checks, for real-time loops.

    The caller guarantees what :func:`evaluate` would check: C-contiguous float64
    ``coeffs (B, 2, K)``, ``ideal_points (B, 8, 3)`` and ``ideal_tcp (B, 3)``, a length ``> 0``,
    and the grid ``total = per * 8`` segments (``per`` per division) that :func:`evaluate` uses
    for its ``n_segments``. The values equal :func:`evaluate`'s bit for bit.
    """
    res, jac = _kernels.residual_jacobian(coeffs, ideal_points, ideal_tcp, length, total, per)[:2]
    return res, jac


def _evaluate_masked(
    coeffs: np.typing.ArrayLike,
    ideal_points: np.typing.ArrayLike,
    ideal_tcp: np.typing.ArrayLike,
    length: float,
    n_segments: int,
    K: int | None,
    jacobian: bool,
    mask: np.typing.ArrayLike,
) -> Evaluation:
    """:func:`evaluate` with a mask over the division points (see there)."""
    m = np.asarray(mask)
    if m.dtype != np.bool_ or m.shape != (N_DIVISIONS,) or not m.any():
        raise ValueError(
            f"mask must be a boolean array of shape ({N_DIVISIONS},) selecting at least one "
            f"point, got {m.dtype} {m.shape}"
        )
    q = np.where(m[:, None], np.asarray(ideal_points, dtype=np.float64), 0.0)
    full = evaluate(coeffs, q, ideal_tcp, length, n_segments, K=K, jacobian=jacobian)
    length = float(length)
    n_sensed = int(m.sum())
    d = (full.points - q) * m[:, None]
    flat_d = d.reshape(*d.shape[:-2], 3 * N_DIVISIONS)
    ratio = np.sqrt(N_DIVISIONS / n_sensed)  # 1/(L sqrt m) over the full evaluation's 1/(L sqrt 8)
    rows = np.repeat(m, 3)
    residuals = full.residuals.copy()
    residuals[..., :-3] = np.where(rows, full.residuals[..., :-3] * ratio, 0.0)
    jac = None
    if full.jacobian is not None:
        jac = full.jacobian.copy()
        jac[..., :-3, :] = np.where(rows[:, None], full.jacobian[..., :-3, :] * ratio, 0.0)
    return Evaluation(
        mse1=sum_of_squares(flat_d) / (n_sensed * length * length),
        mse2=full.mse2,
        residuals=residuals,
        jacobian=jac,
        points=full.points,
        tcp=full.tcp,
    )


def bare_kernels(
    coeffs: np.ndarray,
    ideal_points: np.ndarray,
    ideal_tcp: np.ndarray,
    length: float = 1.0,
    n_segments: int = DEFAULT_SEGMENTS,
) -> dict[str, Callable[[], object]]:
    """The compiled kernels behind :func:`evaluate`, as zero-argument calls, for benchmarks.

    ``forward`` integrates the batch to the division points; ``jacobian`` is the one pass behind
    ``evaluate(..., jacobian=True)`` (residuals, their Jacobian and the sums of squares). Their
    time ratio is the cost of the Jacobian's arithmetic without any Python or numpy around it
    (``contirob bench kinematics``).

    Parameters
    ----------
    coeffs : ndarray, shape (B, 2, K)
    ideal_points : ndarray, shape (B, 8, 3)
    ideal_tcp : ndarray, shape (B, 3)
    length : float
    n_segments : int
        Requested resolution (rounded up to a multiple of 8, as everywhere).

    Returns
    -------
    dict
        ``{"forward": f, "jacobian": g}``.
    """
    c, length, per, total = _division_grid(coeffs, length, N_DIVISIONS, n_segments, None)
    c = np.ascontiguousarray(c)
    q = check_array(ideal_points, "ideal_points", (N_DIVISIONS, 3))
    t = check_array(ideal_tcp, "ideal_tcp", (3,))
    if c.ndim != 3 or q.shape != (c.shape[0], N_DIVISIONS, 3) or t.shape != (c.shape[0], 3):
        raise ValueError(
            f"bare_kernels takes one batch: coeffs (B, 2, K), ideal_points (B, 8, 3) and "
            f"ideal_tcp (B, 3), got {c.shape}, {q.shape}, {t.shape}"
        )
    return {
        "forward": lambda: _kernels.integrate(c, length, total, per),
        "jacobian": lambda: _kernels.residual_jacobian(c, q, t, length, total, per),
    }


def evaluate_tangent(
    coeffs: np.typing.ArrayLike,
    ideal_points: np.typing.ArrayLike,
    ideal_tcp: np.typing.ArrayLike,
    length: float = 1.0,
    n_segments: int = DEFAULT_SEGMENTS,
    *,
    K: int | None = None,
) -> Evaluation:
    """:func:`evaluate` with ``jacobian=True`` by the protocol-3 kernel (benchmark protocol 3).

    The residuals, points, TCP vectors, MSE1 and MSE2 equal :func:`evaluate`'s bit for bit; the
    Jacobian is the same exact derivative of the discrete Magnus map computed with fused
    multiply-adds and a lane width chosen for the instruction set
    (:mod:`contirob_gym.kinematics._tangent`), so its last bits differ from
    ``evaluate(..., jacobian=True)`` (about 1e-15 relative). Its cost in evaluations is
    :data:`contirob_gym.protocols.protocol3.costs.JACOBIAN_COST_BY_K`.

    Parameters
    ----------
    coeffs : array_like, shape (..., 2, K) or (..., 2K)
    ideal_points : array_like, shape (..., 8, 3)
    ideal_tcp : array_like, shape (..., 3)
        Broadcast against the coefficients' batch.
    length, n_segments, K
        As :func:`evaluate`.

    Returns
    -------
    Evaluation
        With ``jacobian`` of shape ``(..., 27, 2K)``.
    """
    from contirob_gym.kinematics import _tangent

    q = check_array(ideal_points, "ideal_points", (N_DIVISIONS, 3))
    t_ideal = check_array(ideal_tcp, "ideal_tcp", (3,))
    c, length, per, total = _division_grid(coeffs, length, N_DIVISIONS, n_segments, K)
    batch_shape = np.broadcast_shapes(c.shape[:-2], q.shape[:-2], t_ideal.shape[:-1])
    n_modes = c.shape[-1]
    n_batch = int(np.prod(batch_shape, dtype=np.int64))
    cb = np.broadcast_to(c, (*batch_shape, 2, n_modes)).reshape(n_batch, 2, n_modes)
    qb = np.ascontiguousarray(np.broadcast_to(q, (*batch_shape, N_DIVISIONS, 3)))
    tb = np.ascontiguousarray(np.broadcast_to(t_ideal, (*batch_shape, 3)))
    n_par = 2 * n_modes
    out_res = np.empty((n_batch, N_RESIDUALS))
    out_jac = np.empty((n_batch, N_RESIDUALS, n_par))
    out_pts = np.empty((n_batch, N_DIVISIONS, 3))
    out_tcp = np.empty((n_batch, 3))
    out_s1 = np.empty(n_batch)
    out_s2 = np.empty(n_batch)
    weight = np.full((n_batch, N_DIVISIONS), 1.0 / (length * np.sqrt(N_DIVISIONS)))
    _tangent._tangent_residual_jacobian(
        np.ascontiguousarray(cb[:, 0, :].T), np.ascontiguousarray(cb[:, 1, :].T),
        qb.reshape(n_batch, N_DIVISIONS, 3), tb.reshape(n_batch, 3),
        weight, length, total, per,
        _kernels.gauss_basis(total, n_modes), _kernels.magnus_basis(total, n_modes),
        out_res, out_jac, out_pts, out_tcp, out_s1, out_s2,
    )  # fmt: skip
    return Evaluation(
        mse1=out_s1.reshape(batch_shape) / (N_DIVISIONS * length * length),
        mse2=out_s2.reshape(batch_shape),
        residuals=out_res.reshape(*batch_shape, N_RESIDUALS),
        jacobian=out_jac.reshape(*batch_shape, N_RESIDUALS, n_par),
        points=out_pts.reshape(*batch_shape, N_DIVISIONS, 3),
        tcp=out_tcp.reshape(*batch_shape, 3),
    )
