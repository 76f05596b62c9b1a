"""The Chebyshev/SE(3) backbone model (docs/design.md §1).

The backbone of length ``L`` has body-frame angular strain ``u(s) = (u_x(s), u_y(s), 0)`` and linear
strain ``v = e3`` (inextensible, unshearable). Its pose ``g(s) = (R(s), p(s))`` solves
``g' = g * hat(u, v)``, ``g(0) = I``, with the modal (Chebyshev, first kind) shape function of
SoRoSim (Mathew, Hmida, Armanini, Boyer & Renda, "SoRoSim: A MATLAB Toolbox for Hybrid Rigid-Soft
Robots Based on the Geometric Variable-Strain Approach", IEEE RA Magazine 30(3), 2023):

    u_a(s) = (1 / L) * sum_{i=0}^{K-1} c[a, i] * T_i(2 s / L - 1),   a in {x, y}.

Coefficients are dimensionless and are given either as ``(..., 2, K)`` or flat as ``(..., 2K)``
ordered ``(c_x0, ..., c_x{K-1}, c_y0, ..., c_y{K-1})``. See :func:`as_coefficients` for how the
two layouts are told apart.

The integration is a sixth-order Magnus method with the exact SE(3) exponential per segment
(:mod:`contirob_gym.kinematics._kernels`); the legacy semantics of the source paper's Grasshopper
script are kept separately as :func:`legacy_grasshopper_points`.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from contirob_gym.kinematics import _kernels

#: Default number of Magnus segments: positions and rotations within 3e-8 of a converged
#: reference for every K = 3 coefficient vector with all |c| <= 2 pi (see ``contirob bench
#: kinematics``). A multiple of 8, so the division points ``s_i = i L / 8`` are nodes.
DEFAULT_SEGMENTS = 48
#: Number of division points of the objectives (docs/design.md §2).
N_DIVISIONS = 8


def _check_length(length: float) -> float:
    try:
        value = float(length)
    except (TypeError, ValueError):
        raise ValueError(f"length must be a positive finite number, got {length!r}") from None
    if not np.isfinite(value) or value <= 0.0:
        raise ValueError(f"length must be a positive finite number, got {length!r}")
    return value


def check_array(x: np.typing.ArrayLike, name: str, tail: tuple[int, ...]) -> np.ndarray:
    """``x`` as a finite float64 array whose trailing axes are ``tail``; ``ValueError`` naming
    ``name`` otherwise."""
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim < len(tail) or arr.shape[arr.ndim - len(tail) :] != tail:
        want = ", ".join(["..."] + [str(t) for t in tail])
        raise ValueError(f"{name} must have shape ({want}), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got NaN or infinity")
    return arr


def _check_positive_int(value: int, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
        raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
    return int(value)


def as_coefficients(coeffs: np.typing.ArrayLike, K: int | None = None) -> np.ndarray:
    """Validate coefficients and return them as a float64 array of shape ``(..., 2, K)``.

    Parameters
    ----------
    coeffs : array_like, shape (..., 2, K) or (..., 2K)
        Dimensionless Chebyshev coefficients. Without ``K``, an array whose second-to-last axis
        has length 2 is read as ``(..., 2, K)``; any other array is read as flat ``(..., 2K)``. A
        batch of exactly two flat vectors, shape ``(2, 2K)``, is therefore ambiguous: pass ``K``.
    K : int, optional
        The number of modes per axis. When given, ``(..., 2, K)`` and ``(..., 2K)`` are both
        accepted and anything else is an error.

    Returns
    -------
    ndarray, shape (..., 2, K)
        A float64 copy-or-view of the coefficients.

    Raises
    ------
    ValueError
        If the shape fits neither layout, ``K < 1``, or any coefficient is not finite.
    """
    if K is not None:
        K = _check_positive_int(K, "K")
    arr = np.asarray(coeffs, dtype=np.float64)
    if arr.ndim == 0:
        raise ValueError("coeffs must have shape (..., 2, K) or (..., 2K), got a scalar")
    if K is not None:
        if arr.ndim >= 2 and arr.shape[-2:] == (2, K):
            out = arr
        elif arr.shape[-1] == 2 * K:
            out = arr.reshape(*arr.shape[:-1], 2, K)
        else:
            raise ValueError(
                f"coeffs must have shape (..., 2, {K}) or (..., {2 * K}) for K={K}, "
                f"got shape {arr.shape}"
            )
    elif arr.ndim >= 2 and arr.shape[-2] == 2:
        out = arr
    elif arr.shape[-1] >= 2 and arr.shape[-1] % 2 == 0:
        out = arr.reshape(*arr.shape[:-1], 2, arr.shape[-1] // 2)
    else:
        raise ValueError(
            f"coeffs must have shape (..., 2, K) or (..., 2K) with K >= 1, got shape {arr.shape}"
        )
    if out.shape[-1] < 1:
        raise ValueError(f"coeffs must have K >= 1 modes per axis, got shape {arr.shape}")
    if not np.isfinite(out).all():
        raise ValueError("coeffs must be finite, got NaN or infinity")
    return out


def chebyshev_basis(x: np.typing.ArrayLike, K: int) -> np.ndarray:
    """Chebyshev polynomials of the first kind ``T_0(x) .. T_{K-1}(x)``.

    Parameters
    ----------
    x : array_like, shape (...)
        Points, normally in ``[-1, 1]``.
    K : int
        Number of polynomials (``K >= 1``).

    Returns
    -------
    ndarray, shape (..., K)
        ``T_i(x)`` by the recurrence ``T_0 = 1``, ``T_1 = x``, ``T_{i+1} = 2 x T_i - T_{i-1}``.
    """
    K = _check_positive_int(K, "K")
    x = np.asarray(x, dtype=np.float64)
    if not np.all(np.isfinite(x)):
        raise ValueError("x must be finite, got NaN or infinity")
    return _kernels.chebyshev(x, K)


def curvature(
    coeffs: np.typing.ArrayLike, s: np.typing.ArrayLike, length: float = 1.0
) -> np.ndarray:
    """Body-frame angular strain ``u(s) = (u_x, u_y, 0)`` of the modal shape function.

    Parameters
    ----------
    coeffs : array_like, shape (..., 2, K) or (..., 2K)
        Dimensionless Chebyshev coefficients (see :func:`as_coefficients`).
    s : array_like, shape (M,)
        Arc lengths in ``[0, length]``.
    length : float
        Backbone length ``L > 0``.

    Returns
    -------
    ndarray, shape (..., M, 3)
        ``u_a(s) = (1/L) sum_i c[a, i] T_i(2 s / L - 1)`` (docs/design.md §1), ``u_z = 0``.
    """
    c = as_coefficients(coeffs)
    length = _check_length(length)
    s = np.atleast_1d(np.asarray(s, dtype=np.float64))
    if s.ndim != 1:
        raise ValueError(f"s must be a 1-D array of arc lengths, got shape {s.shape}")
    if not np.all(np.isfinite(s)) or np.any(s < 0.0) or np.any(s > length):
        raise ValueError(f"s must lie in [0, length={length}]")
    basis = chebyshev_basis(2.0 * s / length - 1.0, c.shape[-1])  # (M, K)
    u = np.zeros((*c.shape[:-2], s.shape[0], 3))
    u[..., :2] = np.einsum("...ak,mk->...ma", c, basis) / length
    return u


@dataclass(frozen=True)
class KinematicsResult:
    """Backbone poses returned by :func:`forward_kinematics`.

    Attributes
    ----------
    positions : ndarray, shape (..., n+1, 3)
        Backbone points ``p(s_k)``.
    rotations : ndarray, shape (..., n+1, 3, 3)
        Material frames ``R(s_k)``; the tangent is ``R(s_k) e3``.
    s : ndarray, shape (n+1,)
        Node arc lengths ``s_k = k L / n``.
    coeffs : ndarray, shape (..., 2, K)
        The coefficients that produced the shape.
    length : float
        Backbone length ``L``.
    """

    positions: np.ndarray
    rotations: np.ndarray
    s: np.ndarray
    coeffs: np.ndarray
    length: float

    @property
    def n_segments(self) -> int:
        """Number of integration segments ``n``."""
        return self.s.shape[0] - 1

    @property
    def tangents(self) -> np.ndarray:
        """Unit tangents ``R(s_k) e3``, shape ``(..., n+1, 3)``."""
        return self.rotations[..., :, 2]


@functools.lru_cache(maxsize=64)
def _node_grid(length: float, n_segments: int) -> np.ndarray:
    """Read-only node arc lengths ``s_k = k L / n``, shape ``(n+1,)``, cached per (L, n)."""
    s = np.linspace(0.0, length, n_segments + 1)
    s.flags.writeable = False
    return s


def _run(
    c: np.ndarray, length: float, n_segments: int, stride: int
) -> tuple[np.ndarray, np.ndarray]:
    batch_shape = c.shape[:-2]
    flat = np.ascontiguousarray(c.reshape(-1, 2, c.shape[-1]))
    p, r = _kernels.integrate(flat, length, n_segments, stride)
    n_out = p.shape[1]
    return p.reshape(*batch_shape, n_out, 3), r.reshape(*batch_shape, n_out, 3, 3)


def forward_kinematics(
    coeffs: np.typing.ArrayLike,
    length: float = 1.0,
    n_segments: int = DEFAULT_SEGMENTS,
    *,
    K: int | None = None,
) -> KinematicsResult:
    """Integrate the backbone ``g' = g hat(u, e3)``, ``g(0) = I``, for a batch of coefficients.

    Sixth-order Magnus integrator with three Gauss-Legendre points per segment and the exact SE(3)
    exponential (see :mod:`contirob_gym.kinematics._kernels`), compiled with numba.

    Parameters
    ----------
    coeffs : array_like, shape (..., 2, K) or (..., 2K)
        Dimensionless Chebyshev coefficients, any leading batch shape (see
        :func:`as_coefficients`).
    length : float
        Backbone length ``L > 0``.
    n_segments : int
        Number of equal integration segments ``n >= 1``.
    K : int, optional
        Number of modes per axis, to disambiguate flat input (see :func:`as_coefficients`).

    Returns
    -------
    KinematicsResult
        ``positions`` ``(..., n+1, 3)``, ``rotations`` ``(..., n+1, 3, 3)``, ``s`` ``(n+1,)``.

    Examples
    --------
    >>> import numpy as np
    >>> res = forward_kinematics([np.pi, 0, 0, 0, 0, 0])   # half circle about x
    >>> np.round(res.positions[-1], 6) + 0.0
    array([ 0.      , -0.63662 ,  0.      ])
    """
    c = as_coefficients(coeffs, K)
    length = _check_length(length)
    n_segments = _check_positive_int(n_segments, "n_segments")
    p, r = _run(c, length, n_segments, 1)
    return KinematicsResult(
        positions=p, rotations=r, s=_node_grid(length, n_segments), coeffs=c, length=length
    )


def division_poses(
    coeffs: np.typing.ArrayLike,
    length: float = 1.0,
    n: int = N_DIVISIONS,
    n_segments: int = DEFAULT_SEGMENTS,
    *,
    K: int | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Positions at ``s_i = i L / n`` (``i = 1..n``) and the tip tangent, without storing nodes.

    The fast path of the objectives: the same integrator as :func:`forward_kinematics` on
    ``n * ceil(n_segments / n)`` segments, storing only the division points, so the numbers are
    identical to ``division_points(forward_kinematics(...))``.

    Parameters
    ----------
    coeffs : array_like, shape (..., 2, K) or (..., 2K)
        Dimensionless Chebyshev coefficients.
    length : float
        Backbone length ``L > 0``.
    n : int
        Number of division points (docs/design.md §2 uses 8).
    n_segments : int
        Requested integration resolution (rounded up to a multiple of ``n``).
    K : int, optional
        Number of modes per axis, to disambiguate flat input.

    Returns
    -------
    points : ndarray, shape (..., n, 3)
        ``p(s_i)`` for ``i = 1..n`` (the base is excluded).
    tcp : ndarray, shape (..., 3)
        The tool-centre-point approach vector ``t = R(L) e3``.
    """
    c, length, per, total = _division_grid(coeffs, length, n, n_segments, K)
    p, r = _run(c, length, total, per)
    return p[..., 1:, :], r[..., -1, :, 2]


def _division_grid(
    coeffs: np.typing.ArrayLike, length: float, n: int, n_segments: int, K: int | None
) -> tuple[np.ndarray, float, int, int]:
    """Validated ``(coeffs (..., 2, K), L, per, total)`` of the division-point grid: ``total = n *
    ceil(n_segments / n)`` segments, a node every ``per`` of them."""
    c = as_coefficients(coeffs, K)
    length = _check_length(length)
    n = _check_positive_int(n, "n")
    n_segments = _check_positive_int(n_segments, "n_segments")
    per = -(-n_segments // n)
    return c, length, per, per * n


def division_points(result: KinematicsResult, n: int = N_DIVISIONS) -> np.ndarray:
    """Exact backbone points at ``s_i = i L / n``, ``i = 1..n`` (docs/design.md §2).

    When the result's segment count is a multiple of ``n`` the points are nodes of ``result``;
    otherwise the backbone is integrated again on a grid that contains them (never interpolated).

    Parameters
    ----------
    result : KinematicsResult
        Output of :func:`forward_kinematics`.
    n : int
        Number of division points.

    Returns
    -------
    ndarray, shape (..., n, 3)
    """
    n = _check_positive_int(n, "n")
    if result.n_segments % n == 0:
        stride = result.n_segments // n
        return result.positions[..., stride::stride, :]
    points, _ = division_poses(result.coeffs, result.length, n, result.n_segments)
    return points


def tcp_vector(result: KinematicsResult) -> np.ndarray:
    """Tool-centre-point approach vector ``t = R(L) e3`` (docs/design.md §2).

    Returns
    -------
    ndarray, shape (..., 3)
        Unit tangent at the tip.
    """
    return result.rotations[..., -1, :, 2]


def _rot_x(theta: np.ndarray) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    o, z = np.ones_like(theta), np.zeros_like(theta)
    return np.stack([o, z, z, z, c, -s, z, s, c], axis=-1).reshape(*theta.shape, 3, 3)


def _rot_y(theta: np.ndarray) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    o, z = np.ones_like(theta), np.zeros_like(theta)
    return np.stack([c, z, s, z, o, z, -s, z, c], axis=-1).reshape(*theta.shape, 3, 3)


def legacy_grasshopper_points(
    coeffs: np.typing.ArrayLike,
    length: float = 1.0,
    n_points: int = 101,
    *,
    K: int | None = None,
) -> np.ndarray:
    """Backbone points as the source paper's Grasshopper script computes them (legacy mode).

    .. warning::
       This is **not** a correct integration of ``g' = g hat(u, e3)``. It exists only to
       reproduce the paper's numbers (docs/design.md §1); use :func:`forward_kinematics`.

    The script samples ``n_points`` arc lengths ``s_j = j L / (n_points - 1)``, accumulates the
    incremental rotations of each step, ``R_j = R_{j-1} Rx(u_x(s_j) ds) Ry(u_y(s_j) ds)`` with
    ``R_0 = I`` and ``ds = L / (n_points - 1)``, and places the point by rotating the straight
    point ``(0, 0, s_j)`` as a whole: ``p_j = R_j (0, 0, s_j)``. A chord from the base is thus
    rotated instead of integrating the tangent: for constant curvature ``k`` about x the points
    ``s (0, -sin ks, cos ks)`` lie on a spiral of radius ``s`` rather than on the circle of radius
    ``1/k`` that the correct model gives.

    Parameters
    ----------
    coeffs : array_like, shape (..., 2, K) or (..., 2K)
        Dimensionless Chebyshev coefficients.
    length : float
        Backbone length ``L > 0``.
    n_points : int
        Number of sampled points including the base (``>= 2``); the paper uses 101.
    K : int, optional
        Number of modes per axis, to disambiguate flat input.

    Returns
    -------
    ndarray, shape (..., n_points, 3)
    """
    c = as_coefficients(coeffs, K)
    length = _check_length(length)
    n_points = _check_positive_int(n_points, "n_points")
    if n_points < 2:
        raise ValueError(f"n_points must be >= 2, got {n_points}")
    s = np.linspace(0.0, length, n_points)
    ds = length / (n_points - 1)
    u = curvature(c, s, length)  # (..., n_points, 3)
    steps = _rot_x(u[..., 1:, 0] * ds) @ _rot_y(u[..., 1:, 1] * ds)  # (..., n_points-1, 3, 3)
    rot = np.empty((*c.shape[:-2], n_points, 3, 3))
    rot[..., 0, :, :] = np.eye(3)
    for j in range(1, n_points):
        rot[..., j, :, :] = rot[..., j - 1, :, :] @ steps[..., j - 1, :, :]
    return rot[..., :, 2] * s[:, None]


from contirob_gym.kinematics.evaluator import (  # noqa: E402  (needs the names above)
    JACOBIAN_COST,
    N_RESIDUALS,
    Evaluation,
    bare_kernels,
    division_poses_jacobian,
    evaluate,
    evaluate_tangent,
    residual_jacobian_unchecked,
    sum_of_squares,
)
from contirob_gym.kinematics.subrod import sub_rod_map, sub_rod_poses  # noqa: E402

__all__ = [
    "DEFAULT_SEGMENTS",
    "JACOBIAN_COST",
    "N_DIVISIONS",
    "N_RESIDUALS",
    "Evaluation",
    "KinematicsResult",
    "as_coefficients",
    "bare_kernels",
    "chebyshev_basis",
    "check_array",
    "curvature",
    "division_points",
    "division_poses",
    "division_poses_jacobian",
    "evaluate",
    "evaluate_tangent",
    "forward_kinematics",
    "legacy_grasshopper_points",
    "residual_jacobian_unchecked",
    "sub_rod_map",
    "sub_rod_poses",
    "sum_of_squares",
    "tcp_vector",
]
