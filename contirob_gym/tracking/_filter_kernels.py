"""Compiled linear algebra of the temporal filters (:mod:`contirob_gym.tracking.filters`).

The filter's per-frame matrices are small (``4K <= 20`` states), so numpy's per-call dispatch
costs more than the arithmetic; these two kernels do a frame's prediction and one Gauss-Newton
update each in one compiled call. The equations are those of the filter's docstring.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["ekf_predict", "ekf_update"]


@numba.njit(cache=True)
def ekf_predict(
    x: np.ndarray,
    P: np.ndarray,
    F: np.ndarray,
    Q: np.ndarray,
    prior_info: np.ndarray,
    prior_shift: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Prediction in information form: ``x_bar = F x``, ``P_bar = F P F^T + Q``, and the
    prior information ``Y = P_bar^-1`` (plus the learned prior's ``Lambda`` on the coefficient
    block) with ``y = P_bar^-1 x_bar`` (plus ``Lambda mu``).

    Parameters
    ----------
    x : ndarray, shape (N,)
    P, F, Q : ndarray, shape (N, N)
    prior_info : ndarray, shape (n, n)
        ``Lambda`` (zeros without a prior), ``n = N / 2`` coefficients.
    prior_shift : ndarray, shape (n,)
        ``Lambda mu``.

    Returns
    -------
    x_bar : ndarray, shape (N,)
    Y : ndarray, shape (N, N)
    y : ndarray, shape (N,)
    """
    n = prior_shift.shape[0]
    x_bar = F @ x
    p_bar = F @ P @ F.T + Q
    info = np.linalg.inv(0.5 * (p_bar + p_bar.T))
    info_x = info @ x_bar
    info[:n, :n] += prior_info
    info_x[:n] += prior_shift
    return x_bar, info, info_x


@numba.njit(cache=True)
def ekf_update(
    info: np.ndarray, info_x: np.ndarray, x: np.ndarray, jac: np.ndarray, res: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """One Gauss-Newton step of the frame's MAP problem from the iterate ``x``.

    ``A = Y + H^T H``, ``x' = A^-1 (y + H^T (H x - r))``, ``P = A^-1``, with ``H = [J, 0]``.

    Parameters
    ----------
    info : ndarray, shape (N, N)
        ``Y`` of :func:`ekf_predict`.
    info_x : ndarray, shape (N,)
        ``y``.
    x : ndarray, shape (N,)
        Current iterate.
    jac : ndarray, shape (27, n)
        Whitened measurement Jacobian at ``x[:n]``.
    res : ndarray, shape (27,)
        Whitened residuals at ``x[:n]``.

    Returns
    -------
    x_new : ndarray, shape (N,)
    P : ndarray, shape (N, N)
    """
    n = jac.shape[1]
    a = info.copy()
    a[:n, :n] += jac.T @ jac
    b = info_x.copy()
    b[:n] += jac.T @ (jac @ x[:n] - res)
    p = np.linalg.inv(0.5 * (a + a.T))
    return p @ b, p


@numba.njit(cache=True)
def window_step(
    x: np.ndarray,
    jac: np.ndarray,
    res: np.ndarray,
    prior_h: np.ndarray,
    prior_g: np.ndarray,
    damping: float,
) -> np.ndarray:
    """One Gauss-Newton step of the fixed-lag window problem (:func:`~contirob_gym.tracking.
    filters.solve_window`): ``x' = x - H^-1 g`` with the block-diagonal data Hessian added to
    the prior's, ``H = P + blockdiag(J_k^T J_k)`` (diagonal scaled by ``1 + damping``), and
    ``g = P x + p + sum_k J_k^T r_k``.

    Parameters
    ----------
    x : ndarray, shape (n, m)
        The window's coefficients (frame-major).
    jac : ndarray, shape (n, 27, m)
        Whitened Jacobians at ``x``.
    res : ndarray, shape (n, 27)
        Whitened residuals at ``x``.
    prior_h : ndarray, shape (n m, n m)
        The prior's Hessian ``P``.
    prior_g : ndarray, shape (n m,)
        The prior gradient's constant ``p``.
    damping : float

    Returns
    -------
    ndarray, shape (n, m)
    """
    n, m = x.shape
    flat = x.copy().reshape(n * m)
    h = prior_h.copy()
    g = prior_h @ flat + prior_g
    for k in range(n):
        jk = jac[k]
        h[k * m : (k + 1) * m, k * m : (k + 1) * m] += jk.T @ jk
        g[k * m : (k + 1) * m] += jk.T @ res[k]
    for i in range(n * m):
        h[i, i] *= 1.0 + damping
    return (flat - np.linalg.solve(h, g)).reshape(n, m)
