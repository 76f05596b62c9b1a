"""Compiled kernels of the Chebyshev/SE(3) backbone model.

The kernels integrate the Cosserat kinematics ``g' = g * hat(xi(s))`` with ``xi = (u(s), e3)`` over
``[0, L]`` by a sixth-order Magnus integrator on SE(3): on each segment of length ``h`` the body
twist ``A_j`` is sampled at the three Gauss-Legendre points, and the sixth-order Magnus exponent is
formed from the moments ``a1 = h A_2``, ``a2 = (sqrt(15) h / 3)(A_3 - A_1)``,
``a3 = (10 h / 3)(A_3 - 2 A_2 + A_1)`` as ``C1 = [a1, a2]``, ``C2 = -[a1, 2 a3 + C1] / 60``,
``Omega = a1 + a3 / 12 + [-20 a1 - a3 + C1, a2 + C2] / 240`` (Blanes, Casas, Oteo & Ros, "The
Magnus expansion and some of its applications", Physics Reports 470, 2009, section 5.3; Blanes,
Casas & Ros, BIT 40(3), 2000). The pose is advanced by the exact SE(3) exponential
``g_{k+1} = g_k exp(Omega)`` (Murray, Li & Sastry, "A Mathematical Introduction to Robotic
Manipulation", 1994, section 2.4). SoRoSim (Mathew et al., 2023) uses the fourth-order,
two-point variant of the same scheme; the sixth-order one reaches 1e-8 accuracy with 64 segments
where the fourth-order one needs about 256.

The Magnus formulas are usually stated for ``Y' = A Y``; for the right-invariant form
``g' = g A`` we use ``Omega_right(A) = -Omega_left(-A)``. Products that are summed are fused
multiply-adds with one rounding each instead of two (:func:`fma`), which is faster and is the
same operation on every lane path and every CPU.

These functions are private: :mod:`contirob_gym.kinematics` validates inputs and calls them.
"""

from __future__ import annotations

import functools
import math

import numba
import numpy as np
from numba import types
from numba.extending import intrinsic

_SQRT15 = math.sqrt(15.0)


@intrinsic
def fma(typingctx, a, b, c):
    """``a * b + c`` with a single rounding (IEEE 754 fusedMultiplyAdd, LLVM ``llvm.fma``).

    Explicit rather than left to the compiler's contraction, so the vectorised and the scalar lane
    paths round identically and the operation does not depend on the CPU (without FMA hardware
    ``llvm.fma`` calls the correctly rounded libm ``fma``).
    """
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        return builder.fma(*args)

    return sig, codegen


#: LLVM fast-math flags: assume finite values and ignore the sign of zero (inputs are checked
#: finite). No reassociation or implicit contraction, so results keep the written evaluation
#: order; multiply-adds are fused explicitly with :func:`fma`.
_FLAGS = {"nnan", "ninf", "nsz"}
_R12, _R30, _R60, _R240 = 1.0 / 12.0, 1.0 / 30.0, 1.0 / 60.0, 1.0 / 240.0
#: Taylor coefficients (-1)^m / (2m + j)! of sin(t)/t (j=1), (1-cos t)/t^2 (j=2) and
#: (t-sin t)/t^3 (j=3), m = 0..7. On the series branch t^2 < 0.36, where the first omitted term
#: is below 8e-19 of the sum (sin(t)/t; smaller for the others), far under half an ulp.
_SIN_C = tuple((-1) ** m / math.factorial(2 * m + 1) for m in range(8))
_COS_C = tuple((-1) ** m / math.factorial(2 * m + 2) for m in range(8))
_TSIN_C = tuple((-1) ** m / math.factorial(2 * m + 3) for m in range(8))


@numba.njit(cache=True, inline="always")
def _series(x, c):
    """Evaluate ``sum_m c[m] x^m`` (eight terms) by Horner's rule with fused multiply-adds."""
    v = fma(x, c[7], c[6])
    v = fma(x, v, c[5])
    v = fma(x, v, c[4])
    v = fma(x, v, c[3])
    v = fma(x, v, c[2])
    v = fma(x, v, c[1])
    return fma(x, v, c[0])


#: Lanes per block of the vectorised path. Blocks keep their state in local arrays of this
#: compile-time width, so the compiler proves the rows independent and vectorises across lanes
#: without runtime alias checks (1.6-1.8x faster than batch-wide arrays, bit-identical results).
_LANES = 16


@numba.njit(cache=True, fastmath=_FLAGS, inline="always")
def _run_lanes(lo, width, cx, cy, length, n_segments, stride, basis, out_p, out_r):
    """Integrate lanes ``lo .. lo + width - 1`` of the batch (``width`` a compile-time constant).

    The lanes are the innermost loop of every stage, so the compiler vectorises across shapes;
    only the composition ``g_{k+1} = g_k exp(Omega_k)`` is sequential along the backbone.
    """
    n_modes = cx.shape[0]
    h = length / n_segments
    inv_l = 1.0 / length
    c_a2 = _SQRT15 * h / 3.0
    c_a3 = 10.0 * h / 3.0
    cxl = np.empty((n_modes, width))
    cyl = np.empty((n_modes, width))
    for i in range(n_modes):
        for j in range(width):
            cxl[i, j] = cx[i, lo + j]
            cyl[i, j] = cy[i, lo + j]
    st = np.zeros((12, width))  # R row-major (0..8) and p (9..11)
    ub = np.empty((6, width))  # u_x, u_y at the three Gauss points
    tw = np.empty((10, width))  # Omega = (w, v), the exp coefficients ca, cb, cc, theta^2
    for j in range(width):
        st[0, j] = 1.0
        st[4, j] = 1.0
        st[8, j] = 1.0
    count = 0
    j_out = 0
    for k in range(n_segments):
        # body angular strain u = (1/L) sum_i c_i T_i(2 s / L - 1) at the three Gauss points
        # (the first mode initialises ub: x * t equals fma(x, t, 0) exactly)
        t0 = basis[k, 0, 0] * inv_l
        t1 = basis[k, 1, 0] * inv_l
        t2 = basis[k, 2, 0] * inv_l
        for j in range(width):
            x = cxl[0, j]
            y = cyl[0, j]
            ub[0, j] = x * t0
            ub[1, j] = y * t0
            ub[2, j] = x * t1
            ub[3, j] = y * t1
            ub[4, j] = x * t2
            ub[5, j] = y * t2
        for i in range(1, n_modes):
            t0 = basis[k, 0, i] * inv_l
            t1 = basis[k, 1, i] * inv_l
            t2 = basis[k, 2, i] * inv_l
            for j in range(width):
                x = cxl[i, j]
                y = cyl[i, j]
                ub[0, j] = fma(x, t0, ub[0, j])
                ub[1, j] = fma(y, t0, ub[1, j])
                ub[2, j] = fma(x, t1, ub[2, j])
                ub[3, j] = fma(y, t1, ub[3, j])
                ub[4, j] = fma(x, t2, ub[4, j])
                ub[5, j] = fma(y, t2, ub[5, j])
        for j in range(width):
            # Left-form Magnus moments of B = -A, with A = (u, e3) the body twist:
            # a1 = (w1, -h e3), a2 = (w2, 0), a3 = (w3, 0), all w in the xy-plane.
            w1x = -h * ub[2, j]
            w1y = -h * ub[3, j]
            w2x = -c_a2 * (ub[4, j] - ub[0, j])
            w2y = -c_a2 * (ub[5, j] - ub[1, j])
            w3x = -c_a3 * (ub[4, j] - 2.0 * ub[2, j] + ub[0, j])
            w3y = -c_a3 * (ub[5, j] - 2.0 * ub[3, j] + ub[1, j])
            # The general formulas with these structural zeros expanded by hand:
            # C1 = [a1, a2] = (0, 0, z12; h w2y, -h w2x, 0)
            z12 = fma(w1x, w2y, -(w1y * w2x))
            z13 = fma(w1x, w3y, -(w1y * w3x))
            d12 = fma(w1x, w2x, w1y * w2y)
            # left = -20 a1 - a3 + C1
            lwx = fma(-20.0, w1x, -w3x)
            lwy = fma(-20.0, w1y, -w3y)
            lwz = z12
            lvx = h * w2y
            lvy = -h * w2x
            lvz = 20.0 * h
            # right = a2 + C2, C2 = -[a1, 2 a3 + C1] / 60
            rwx = fma(-w1y, z12 * _R60, w2x)
            rwy = fma(w1x, z12 * _R60, w2y)
            rwz = -z13 * _R30
            rvx = -h * w3y * _R30
            rvy = h * w3x * _R30
            rvz = h * d12 * _R60
            # se(3) bracket [left, right] = (lw x rw, lw x rv - rw x lv)
            b0 = fma(lwy, rwz, -(lwz * rwy))
            b1 = fma(lwz, rwx, -(lwx * rwz))
            b2 = fma(lwx, rwy, -(lwy * rwx))
            b3 = fma(lwy, rvz, -(lwz * rvy)) - fma(rwy, lvz, -(rwz * lvy))
            b4 = fma(lwz, rvx, -(lwx * rvz)) - fma(rwz, lvx, -(rwx * lvz))
            b5 = fma(lwx, rvy, -(lwy * rvx)) - fma(rwx, lvy, -(rwy * lvx))
            # Omega_left = a1 + a3 / 12 + [left, right] / 240, and Omega_right = -Omega_left
            wx = -fma(b0, _R240, fma(w3x, _R12, w1x))
            wy = -fma(b1, _R240, fma(w3y, _R12, w1y))
            wz = -(b2 * _R240)
            th2 = fma(wz, wz, fma(wy, wy, wx * wx))
            tw[0, j] = wx
            tw[1, j] = wy
            tw[2, j] = wz
            tw[3, j] = -(b3 * _R240)
            tw[4, j] = -(b4 * _R240)
            tw[5, j] = -(-h + b5 * _R240)
            # sin(t)/t, (1 - cos t)/t^2, (t - sin t)/t^3 by their series (|t| < 0.6) ...
            tw[6, j] = _series(th2, _SIN_C)
            tw[7, j] = _series(th2, _COS_C)
            tw[8, j] = _series(th2, _TSIN_C)
            tw[9, j] = th2
        big = 0.0  # largest theta^2 of the block: the scalar pass runs only when one needs it
        for j in range(width):
            big = max(big, tw[9, j])
        if big >= 0.36:
            for j in range(width):
                # ... and in closed form for the rare larger rotations (a separate, scalar pass)
                th2 = tw[9, j]
                if th2 >= 0.36:
                    th = math.sqrt(th2)
                    sn = math.sin(th)
                    tw[6, j] = sn / th
                    tw[7, j] = (1.0 - math.cos(th)) / th2
                    tw[8, j] = (th - sn) / (th2 * th)
        count += 1
        store = count == stride
        if store:
            count = 0
            j_out += 1
        for j in range(width):
            wx = tw[0, j]
            wy = tw[1, j]
            wz = tw[2, j]
            vx = tw[3, j]
            vy = tw[4, j]
            vz = tw[5, j]
            ca = tw[6, j]
            cb = tw[7, j]
            cc = tw[8, j]
            # exact SE(3) exponential: E = I + ca W + cb W^2, t = (I + cb W + cc W^2) v
            w00 = -(wy * wy + wz * wz)
            w11 = -(wx * wx + wz * wz)
            w22 = -(wx * wx + wy * wy)
            w01 = wx * wy
            w02 = wx * wz
            w12 = wy * wz
            e00 = fma(cb, w00, 1.0)
            e01 = fma(cb, w01, -ca * wz)
            e02 = fma(cb, w02, ca * wy)
            e10 = fma(cb, w01, ca * wz)
            e11 = fma(cb, w11, 1.0)
            e12 = fma(cb, w12, -ca * wx)
            e20 = fma(cb, w02, -ca * wy)
            e21 = fma(cb, w12, ca * wx)
            e22 = fma(cb, w22, 1.0)
            tx = fma(
                fma(cb, wy, cc * w02), vz, fma(fma(-cb, wz, cc * w01), vy, fma(cc, w00, 1.0) * vx)
            )
            ty = fma(
                fma(-cb, wx, cc * w12), vz, fma(fma(cc, w11, 1.0), vy, fma(cb, wz, cc * w01) * vx)
            )
            tz = fma(
                fma(cc, w22, 1.0), vz, fma(fma(cb, wx, cc * w12), vy, fma(-cb, wy, cc * w02) * vx)
            )
            # g <- g exp(Omega): p += R t, R <- R E
            r00 = st[0, j]
            r01 = st[1, j]
            r02 = st[2, j]
            r10 = st[3, j]
            r11 = st[4, j]
            r12 = st[5, j]
            r20 = st[6, j]
            r21 = st[7, j]
            r22 = st[8, j]
            st[9, j] = st[9, j] + fma(r02, tz, fma(r01, ty, r00 * tx))
            st[10, j] = st[10, j] + fma(r12, tz, fma(r11, ty, r10 * tx))
            st[11, j] = st[11, j] + fma(r22, tz, fma(r21, ty, r20 * tx))
            st[0, j] = fma(r02, e20, fma(r01, e10, r00 * e00))
            st[1, j] = fma(r02, e21, fma(r01, e11, r00 * e01))
            st[2, j] = fma(r02, e22, fma(r01, e12, r00 * e02))
            st[3, j] = fma(r12, e20, fma(r11, e10, r10 * e00))
            st[4, j] = fma(r12, e21, fma(r11, e11, r10 * e01))
            st[5, j] = fma(r12, e22, fma(r11, e12, r10 * e02))
            st[6, j] = fma(r22, e20, fma(r21, e10, r20 * e00))
            st[7, j] = fma(r22, e21, fma(r21, e11, r20 * e01))
            st[8, j] = fma(r22, e22, fma(r21, e12, r20 * e02))
        if store:
            for m in range(9):
                for j in range(width):
                    out_r[j_out, m, lo + j] = st[m, j]
            for m in range(3):
                for j in range(width):
                    out_p[j_out, m, lo + j] = st[9 + m, j]


@numba.njit(cache=True, fastmath=_FLAGS)
def _integrate(cx, cy, length, n_segments, stride, basis, out_p, out_r):
    """Integrate the backbones of a batch, structure-of-arrays layout, every ``stride``-th node.

    Full blocks of :data:`_LANES` shapes take the vectorised path, the rest blocks of 4 and then
    single lanes, all through the same code, so every shape gets bit-identical results whatever
    the batch it is in.

    Parameters
    ----------
    cx, cy : ndarray, shape (K, B)
        Chebyshev coefficients of ``u_x`` and ``u_y`` for ``B`` shapes.
    length : float
        Backbone length ``L``.
    n_segments : int
        Number of equal Magnus segments (a multiple of ``stride``).
    stride : int
        Store the pose after every ``stride`` segments (1 = every node).
    basis : ndarray, shape (n_segments, 3, K)
        ``T_i`` at the three Gauss points of every segment (:func:`gauss_basis`).
    out_p : ndarray, shape (n_segments // stride + 1, 3, B)
        Output positions (written).
    out_r : ndarray, shape (n_segments // stride + 1, 9, B)
        Output rotation matrices, row-major (written).
    """
    n_batch = cx.shape[1]
    out_p[0] = 0.0
    out_r[0] = 0.0
    out_r[0, 0] = 1.0
    out_r[0, 4] = 1.0
    out_r[0, 8] = 1.0
    lo = 0
    while lo + _LANES <= n_batch:
        _run_lanes(lo, _LANES, cx, cy, length, n_segments, stride, basis, out_p, out_r)
        lo += _LANES
    while lo + 4 <= n_batch:
        _run_lanes(lo, 4, cx, cy, length, n_segments, stride, basis, out_p, out_r)
        lo += 4
    while lo < n_batch:
        _run_lanes(lo, 1, cx, cy, length, n_segments, stride, basis, out_p, out_r)
        lo += 1


def chebyshev(x: np.ndarray, n_modes: int) -> np.ndarray:
    """``T_0(x) .. T_{n_modes-1}(x)``, shape ``(*x.shape, n_modes)``, by the recurrence
    ``T_0 = 1``, ``T_1 = x``, ``T_{i+1} = 2 x T_i - T_{i-1}`` (float64 ``x``, unchecked)."""
    out = np.empty((*x.shape, n_modes))
    out[..., 0] = 1.0
    if n_modes > 1:
        out[..., 1] = x
    for i in range(2, n_modes):
        out[..., i] = 2.0 * x * out[..., i - 1] - out[..., i - 2]
    return out


@functools.lru_cache(maxsize=64)
def gauss_basis(n_segments: int, n_modes: int) -> np.ndarray:
    """Chebyshev basis at the three Gauss-Legendre points of every segment.

    Returns
    -------
    ndarray, shape (n_segments, 3, n_modes)
        ``T_i(x)`` at ``x = 2 (k + c_q) / n - 1``, ``c_q = 1/2 + (q - 1) sqrt(15) / 10``
        (read-only, cached).
    """
    nodes = 0.5 + (np.arange(3) - 1) * _SQRT15 / 10.0
    x = 2.0 * (np.arange(n_segments)[:, None] + nodes[None, :]) / n_segments - 1.0
    out = chebyshev(x, n_modes)
    out.flags.writeable = False
    return out


def integrate(
    coeffs: np.ndarray, length: float, n_segments: int, stride: int = 1
) -> tuple[np.ndarray, np.ndarray]:
    """Run :func:`_integrate` on validated ``(B, 2, K)`` float64 coefficients.

    Returns
    -------
    positions : ndarray, shape (B, n_segments // stride + 1, 3)
    rotations : ndarray, shape (B, n_segments // stride + 1, 3, 3)
        Strided views of the structure-of-arrays outputs (no copy).
    """
    batch, _, n_modes = coeffs.shape
    cx = np.ascontiguousarray(coeffs[:, 0, :].T)
    cy = np.ascontiguousarray(coeffs[:, 1, :].T)
    n_out = n_segments // stride + 1
    out_p = np.empty((n_out, 3, batch))
    out_r = np.empty((n_out, 9, batch))
    basis = gauss_basis(int(n_segments), int(n_modes))
    _integrate(cx, cy, float(length), int(n_segments), int(stride), basis, out_p, out_r)
    positions = out_p.transpose(2, 0, 1)
    rotations = out_r.transpose(2, 0, 1).reshape(batch, n_out, 3, 3)
    return positions, rotations
