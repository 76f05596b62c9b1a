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
from collections.abc import Callable

import numba
import numpy as np
from numba import types
from numba.extending import intrinsic

_SQRT15 = math.sqrt(15.0)


def _float3_intrinsic(defn: Callable[..., object]) -> Callable[[float, float, float], float]:
    """``numba.extending.intrinsic``, typed as jitted code calls the result: three floats in,
    one out (numba's own typing keeps the definition's ``typingctx`` parameter)."""
    return intrinsic(defn)


@_float3_intrinsic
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


@numba.njit(cache=True, fastmath=_FLAGS, inline="always")
def _moments(h, c_a2, c_a3, u0, u1, u2, u3, u4, u5):
    """The xy-parts ``w1, w2, w3`` of the Magnus moments ``a1, a2, a3`` of one segment."""
    w1x = -h * u2
    w1y = -h * u3
    w2x = -c_a2 * (u4 - u0)
    w2y = -c_a2 * (u5 - u1)
    w3x = -c_a3 * (u4 - 2.0 * u2 + u0)
    w3y = -c_a3 * (u5 - 2.0 * u3 + u1)
    return w1x, w1y, w2x, w2y, w3x, w3y


@numba.njit(cache=True, fastmath=_FLAGS, inline="always")
def _omega(h, c_a2, c_a3, u0, u1, u2, u3, u4, u5):
    """Sixth-order Magnus exponent ``Omega = (w, v)`` of one segment (right-invariant form).

    ``u0, u1`` / ``u2, u3`` / ``u4, u5`` are ``(u_x, u_y)`` at the three Gauss points; ``h`` is
    the segment length, ``c_a2 = sqrt(15) h / 3`` and ``c_a3 = 10 h / 3``.
    """
    # Left-form Magnus moments of B = -A, with A = (u, e3) the body twist:
    # a1 = (w1, -h e3), a2 = (w2, 0), a3 = (w3, 0), all w in the xy-plane.
    w1x, w1y, w2x, w2y, w3x, w3y = _moments(h, c_a2, c_a3, u0, u1, u2, u3, u4, u5)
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
    return wx, wy, wz, -(b3 * _R240), -(b4 * _R240), -(-h + b5 * _R240)


@numba.njit(cache=True, fastmath=_FLAGS, inline="always")
def _advance_pose(st, tw, j):
    """``g <- g exp(Omega)`` for lane ``j``: pose ``st[:, j]`` (R row-major, then p), exponent and
    its coefficients ``tw[:, j]`` = (w, v, sin t / t, (1 - cos t) / t^2, (t - sin t) / t^3)."""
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
    tx = fma(fma(cb, wy, cc * w02), vz, fma(fma(-cb, wz, cc * w01), vy, fma(cc, w00, 1.0) * vx))
    ty = fma(fma(-cb, wx, cc * w12), vz, fma(fma(cc, w11, 1.0), vy, fma(cb, wz, cc * w01) * vx))
    tz = fma(fma(cc, w22, 1.0), vz, fma(fma(cb, wx, cc * w12), vy, fma(-cb, wy, cc * w02) * vx))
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


@numba.njit(cache=True, fastmath=_FLAGS, inline="always")
def _strains(k, n_modes, width, basis, inv_l, cxl, cyl, ub):
    """Fill ``ub (6, width)`` with ``(u_x, u_y)`` at the three Gauss points of segment ``k``."""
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
        _strains(k, n_modes, width, basis, inv_l, cxl, cyl, ub)
        for j in range(width):
            wx, wy, wz, vx, vy, vz = _omega(
                h, c_a2, c_a3, ub[0, j], ub[1, j], ub[2, j], ub[3, j], ub[4, j], ub[5, j]
            )
            th2 = fma(wz, wz, fma(wy, wy, wx * wx))
            tw[0, j] = wx
            tw[1, j] = wy
            tw[2, j] = wz
            tw[3, j] = vx
            tw[4, j] = vy
            tw[5, j] = vz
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
            _advance_pose(st, tw, j)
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


@numba.njit(cache=True)
def row_sums(a):
    """``out[i] = ((a[i, 0] + a[i, 1]) + a[i, 2]) + ...``: each row summed strictly left to right.

    No fast-math flags: the additions are neither reassociated nor vectorised along a row, so the
    sum is the one a Python loop over the columns computes, for any number of rows.

    Parameters
    ----------
    a : ndarray, shape (n, m), C-contiguous

    Returns
    -------
    ndarray, shape (n,)
    """
    n, m = a.shape
    out = np.empty(n)
    for i in range(n):
        acc = a[i, 0]
        for j in range(1, m):
            acc += a[i, j]
        out[i] = acc
    return out


# --- analytic Jacobian: forward sensitivities of the Magnus steps ---------------------------------
#
# A perturbation dc of the coefficients perturbs every segment's exponent by dOmega_k and the pose
# by dg(s) = hat(zeta(s)) g(s), with the spatial twist (Murray, Li & Sastry 1994, section 2.4)
#
#     zeta_k = zeta_{k-1} + Ad_{g_{k-1}} J_l(Omega_k) dOmega_k,      zeta_0 = 0,
#
# because g_k = g_{k-1} exp(Omega_k) and d exp(Omega) exp(-Omega) = hat(J_l(Omega) dOmega). J_l is
# the left Jacobian of SE(3) for twists ordered (w, v) (Barfoot & Furgale, IEEE T-RO 30(3), 2014,
# eq. 102, rewritten with hat(w) hat(v) = v w^T - (w.v) I):
#
#     J_l = [[A, 0], [Q, A]],  A = I + b W + c W^2,
#     Q = (1/2 - d theta^2) V + (2 d - c)(w.v) W + c (v w^T + w v^T) - 2 e (w.v) w w^T
#         + 2 (w.v)(e theta^2 - c) I,
#
# W = hat(w), V = hat(v), b = (1 - cos t)/t^2, c = (t - sin t)/t^3, d = (t^2 + 2 cos t - 2)/(2 t^4)
# and e = (2 t - 3 sin t + t cos t)/(2 t^5). dOmega_k is linear in the Magnus moments' inputs
# (w1, w2, w3) of the segment, which are linear in the coefficients (a fixed, per-segment basis).
# The derivative of a point is dp = zeta_w x p + zeta_v and of the tangent dt = zeta_w x t.

#: Taylor coefficients of d(t) = (t^2 + 2 cos t - 2)/(2 t^4) and e(t) = (2 t - 3 sin t +
#: t cos t)/(2 t^5) in t^2: (-1)^m / (2m + 4)! and (-1)^m (m + 1) / (2m + 5)!, m = 0..7.
_Q2_C = tuple((-1) ** m / math.factorial(2 * m + 4) for m in range(8))
_Q3_C = tuple((-1) ** m * (m + 1) / math.factorial(2 * m + 5) for m in range(8))


@numba.njit(cache=True, fastmath=_FLAGS, inline="always")
def _cross(ax, ay, az, bx, by, bz):
    return ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx


@numba.njit(cache=True, fastmath=_FLAGS, inline="always")
def _bracket_operands(h, w1x, w1y, w2x, w2y, w3x, w3y):
    """The operands ``left = -20 a1 - a3 + C1`` and ``right = a2 + C2`` of :func:`_omega`'s bracket
    (unfused, as :func:`_omega_tangent` differentiates them) and ``z12``; computed once per lane
    and segment and shared by the six tangent columns."""
    z12 = w1x * w2y - w1y * w2x
    z13 = w1x * w3y - w1y * w3x
    d12 = w1x * w2x + w1y * w2y
    lwx = -20.0 * w1x - w3x
    lwy = -20.0 * w1y - w3y
    lvx = h * w2y
    lvy = -h * w2x
    rwx = w2x - w1y * z12 * _R60
    rwy = w2y + w1x * z12 * _R60
    rwz = -z13 * _R30
    rvx = -h * w3y * _R30
    rvy = h * w3x * _R30
    rvz = h * d12 * _R60
    return z12, lwx, lwy, lvx, lvy, rwx, rwy, rwz, rvx, rvy, rvz


@numba.njit(cache=True, fastmath=_FLAGS, inline="always")
def _omega_tangent(h, w, lr, d1x, d1y, d2x, d2y, d3x, d3y):
    """Directional derivative of :func:`_omega`'s exponent in the direction ``dw = (d1, d2, d3)``
    of the Magnus inputs ``w = (w1x, .., w3y)`` (product rule through the same formulas), with
    the bracket operands ``lr`` of :func:`_bracket_operands`. Called with literal unit directions,
    so the compiler folds the zero terms away."""
    w1x, w1y, w2x, w2y, w3x, w3y = w
    z12, lwx, lwy, lvx, lvy, rwx, rwy, rwz, rvx, rvy, rvz = lr
    lwz = z12
    lvz = 20.0 * h
    dz12 = d1x * w2y + w1x * d2y - d1y * w2x - w1y * d2x
    dz13 = d1x * w3y + w1x * d3y - d1y * w3x - w1y * d3x
    dd12 = d1x * w2x + w1x * d2x + d1y * w2y + w1y * d2y
    dlwx = -20.0 * d1x - d3x
    dlwy = -20.0 * d1y - d3y
    dlwz = dz12
    dlvx = h * d2y
    dlvy = -h * d2x
    drwx = d2x - (d1y * z12 + w1y * dz12) * _R60
    drwy = d2y + (d1x * z12 + w1x * dz12) * _R60
    drwz = -dz13 * _R30
    drvx = -h * d3y * _R30
    drvy = h * d3x * _R30
    drvz = h * dd12 * _R60
    # d[l, r] = [dl, r] + [l, dr], [l, r] = (lw x rw, lw x rv - rw x lv)
    a0, a1, a2 = _cross(dlwx, dlwy, dlwz, rwx, rwy, rwz)
    b0, b1, b2 = _cross(lwx, lwy, lwz, drwx, drwy, drwz)
    c0, c1, c2 = _cross(dlwx, dlwy, dlwz, rvx, rvy, rvz)
    e0, e1, e2 = _cross(lwx, lwy, lwz, drvx, drvy, drvz)
    f0, f1, f2 = _cross(drwx, drwy, drwz, lvx, lvy, lvz)
    g0, g1, g2 = _cross(rwx, rwy, rwz, dlvx, dlvy, 0.0)
    return (
        -(d1x + d3x * _R12 + (a0 + b0) * _R240),
        -(d1y + d3y * _R12 + (a1 + b1) * _R240),
        -((a2 + b2) * _R240),
        -((c0 + e0 - f0 - g0) * _R240),
        -((c1 + e1 - f1 - g1) * _R240),
        -((c2 + e2 - f2 - g2) * _R240),
    )


@numba.njit(cache=True, fastmath=_FLAGS, inline="always")
def _jac_lanes(
    lo, width, cx, cy, length, n_segments, stride, basis, wbasis, out_p, out_r, out_dp, out_dt
):
    """:func:`_run_lanes` plus the forward sensitivities of the stored nodes (see the section
    comment above); the pose arithmetic is :func:`_run_lanes`' own, so the poses are bit-identical
    to it.

    Reads coefficient columns ``lo .. lo + width - 1``; writes block-local, lane-innermost outputs:
    ``out_p (n_out, 3, width)``, ``out_r (n_out, 9, width)``, ``out_dp (n_out, 3 * 2K, width)``
    (``d p_d / d c_q`` at row ``2K d + q``) and ``out_dt``, the tangent derivatives likewise, of
    every stored node when it has ``n_out`` rows, of the last node only (in row 0) when it has
    one. Node 0 (the base) is not written."""
    n_modes = cx.shape[0]
    n_par = 2 * n_modes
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
    st = np.zeros((12, width))
    ub = np.empty((6, width))
    tw = np.empty((12, width))  # as _run_lanes, then the Q coefficients d, e
    aq = np.empty((18, width))  # the blocks of P = Ad_g J_l(Omega), row-major
    mw = np.empty((36, width))  # M = Ad_g J_l dOmega/dw: rows (zeta_w, zeta_v), cols (w1, w2, w3)
    zeta = np.zeros((6 * n_par, width))  # zeta[6 * q + r]: component r for parameter q
    n_out = out_p.shape[0]
    all_tangents = out_dt.shape[0] == n_out
    for j in range(width):
        st[0, j] = 1.0
        st[4, j] = 1.0
        st[8, j] = 1.0
    count = 0
    j_out = 0
    for k in range(n_segments):
        _strains(k, n_modes, width, basis, inv_l, cxl, cyl, ub)
        for j in range(width):
            u0, u1, u2, u3, u4, u5 = ub[0, j], ub[1, j], ub[2, j], ub[3, j], ub[4, j], ub[5, j]
            wx, wy, wz, vx, vy, vz = _omega(h, c_a2, c_a3, u0, u1, u2, u3, u4, u5)
            th2 = fma(wz, wz, fma(wy, wy, wx * wx))
            tw[0, j] = wx
            tw[1, j] = wy
            tw[2, j] = wz
            tw[3, j] = vx
            tw[4, j] = vy
            tw[5, j] = vz
            tw[6, j] = _series(th2, _SIN_C)
            tw[7, j] = _series(th2, _COS_C)
            tw[8, j] = _series(th2, _TSIN_C)
            tw[9, j] = th2
        for j in range(width):  # a loop of its own: one loop with all five would not vectorise
            th2 = tw[9, j]
            tw[10, j] = _series(th2, _Q2_C)
            tw[11, j] = _series(th2, _Q3_C)
        big = 0.0
        for j in range(width):
            big = max(big, tw[9, j])
        if big >= 0.36:
            for j in range(width):
                th2 = tw[9, j]
                if th2 >= 0.36:
                    th = math.sqrt(th2)
                    sn = math.sin(th)
                    cs = math.cos(th)
                    tw[6, j] = sn / th
                    tw[7, j] = (1.0 - cs) / th2
                    tw[8, j] = (th - sn) / (th2 * th)
                    tw[10, j] = (th2 + 2.0 * cs - 2.0) / (2.0 * th2 * th2)
                    tw[11, j] = (2.0 * th - 3.0 * sn + th * cs) / (2.0 * th2 * th2 * th)
        for j in range(width):
            _jl_blocks(tw, st, aq, j)
        # M = Ad_g J_l dOmega/dw, the six columns of a lane together: the Magnus inputs and the
        # bracket operands are computed once, the literal unit directions fold away
        for j in range(width):
            u0, u1, u2, u3, u4, u5 = ub[0, j], ub[1, j], ub[2, j], ub[3, j], ub[4, j], ub[5, j]
            w = _moments(h, c_a2, c_a3, u0, u1, u2, u3, u4, u5)
            lr = _bracket_operands(h, w[0], w[1], w[2], w[3], w[4], w[5])
            _column(aq, mw, j, 0, _omega_tangent(h, w, lr, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0))
            _column(aq, mw, j, 1, _omega_tangent(h, w, lr, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0))
            _column(aq, mw, j, 2, _omega_tangent(h, w, lr, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0))
            _column(aq, mw, j, 3, _omega_tangent(h, w, lr, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0))
            _column(aq, mw, j, 4, _omega_tangent(h, w, lr, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0))
            _column(aq, mw, j, 5, _omega_tangent(h, w, lr, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0))
        # zeta += M dw for every parameter: dw of (axis a, mode i) is wbasis[k, :, i] on axis a
        for a in range(2):
            for i in range(n_modes):
                q = 6 * (a * n_modes + i)
                b1 = wbasis[k, 0, i]
                b2 = wbasis[k, 1, i]
                b3 = wbasis[k, 2, i]
                for j in range(width):
                    for r in range(6):
                        row = 6 * r + a
                        zeta[q + r, j] += fma(
                            mw[row + 4, j], b3, fma(mw[row + 2, j], b2, mw[row, j] * b1)
                        )
        count += 1
        store = count == stride
        if store:
            count = 0
            j_out += 1
        for j in range(width):
            _advance_pose(st, tw, j)
        if store:
            for m in range(9):
                for j in range(width):
                    out_r[j_out, m, j] = st[m, j]
            for m in range(3):
                for j in range(width):
                    out_p[j_out, m, j] = st[9 + m, j]
            for q in range(n_par):
                for j in range(width):
                    zx = zeta[6 * q, j]
                    zy = zeta[6 * q + 1, j]
                    zz = zeta[6 * q + 2, j]
                    dx, dy, dz = _cross(zx, zy, zz, st[9, j], st[10, j], st[11, j])
                    out_dp[j_out, q, j] = dx + zeta[6 * q + 3, j]
                    out_dp[j_out, n_par + q, j] = dy + zeta[6 * q + 4, j]
                    out_dp[j_out, 2 * n_par + q, j] = dz + zeta[6 * q + 5, j]
            t_row = j_out if all_tangents else 0
            if all_tangents or j_out == n_out - 1:
                for q in range(n_par):
                    for j in range(width):
                        zx = zeta[6 * q, j]
                        zy = zeta[6 * q + 1, j]
                        zz = zeta[6 * q + 2, j]
                        tx, ty, tz = _cross(zx, zy, zz, st[2, j], st[5, j], st[8, j])
                        out_dt[t_row, q, j] = tx
                        out_dt[t_row, n_par + q, j] = ty
                        out_dt[t_row, 2 * n_par + q, j] = tz


@numba.njit(cache=True, fastmath=_FLAGS, inline="always")
def _jl_blocks(tw, st, aq, j):
    """``P = Ad_{g_{k-1}} J_l(Omega_k)`` of lane ``j`` from the exponent and its coefficients in
    ``tw[:, j]`` and the pose ``st[:, j]``: ``aq[0:9] = R A`` and ``aq[9:18] = hat(p) R A + R Q``
    (row-major), the two distinct blocks of ``P = [[R A, 0], [hat(p) R A + R Q, R A]]``."""
    wx, wy, wz, vx, vy, vz = tw[0, j], tw[1, j], tw[2, j], tw[3, j], tw[4, j], tw[5, j]
    cb, cc, th2, cd, ce = tw[7, j], tw[8, j], tw[9, j], tw[10, j], tw[11, j]
    # A = (1 - c t^2) I + b W + c w w^T
    a_d = 1.0 - cc * th2
    a00 = a_d + cc * wx * wx
    a11 = a_d + cc * wy * wy
    a22 = a_d + cc * wz * wz
    s01 = cc * wx * wy
    s02 = cc * wx * wz
    s12 = cc * wy * wz
    a01 = s01 - cb * wz
    a10 = s01 + cb * wz
    a02 = s02 + cb * wy
    a20 = s02 - cb * wy
    a12 = s12 - cb * wx
    a21 = s12 + cb * wx
    # Q = al V + be W + c (v w^T + w v^T) - ga w w^T + de I
    wv = wx * vx + wy * vy + wz * vz
    al = 0.5 - cd * th2
    be = (2.0 * cd - cc) * wv
    ga = 2.0 * ce * wv
    de = 2.0 * wv * (ce * th2 - cc)
    q00 = 2.0 * cc * vx * wx - ga * wx * wx + de
    q11 = 2.0 * cc * vy * wy - ga * wy * wy + de
    q22 = 2.0 * cc * vz * wz - ga * wz * wz + de
    t01 = cc * (vx * wy + wx * vy) - ga * wx * wy
    t02 = cc * (vx * wz + wx * vz) - ga * wx * wz
    t12 = cc * (vy * wz + wy * vz) - ga * wy * wz
    k2 = al * vz + be * wz
    k1 = al * vy + be * wy
    k0 = al * vx + be * wx
    q01 = t01 - k2
    q10 = t01 + k2
    q02 = t02 + k1
    q20 = t02 - k1
    q12 = t12 - k0
    q21 = t12 + k0
    # P = Ad_g J_l = [[R A, 0], [hat(p) R A + R Q, R A]]: aq[0:9] = R A, aq[9:18] = lower left
    r00, r01, r02 = st[0, j], st[1, j], st[2, j]
    r10, r11, r12 = st[3, j], st[4, j], st[5, j]
    r20, r21, r22 = st[6, j], st[7, j], st[8, j]
    px, py, pz = st[9, j], st[10, j], st[11, j]
    for c in range(3):
        if c == 0:
            ac0, ac1, ac2, qc0, qc1, qc2 = a00, a10, a20, q00, q10, q20
        elif c == 1:
            ac0, ac1, ac2, qc0, qc1, qc2 = a01, a11, a21, q01, q11, q21
        else:
            ac0, ac1, ac2, qc0, qc1, qc2 = a02, a12, a22, q02, q12, q22
        ra0 = r00 * ac0 + r01 * ac1 + r02 * ac2
        ra1 = r10 * ac0 + r11 * ac1 + r12 * ac2
        ra2 = r20 * ac0 + r21 * ac1 + r22 * ac2
        x0, x1, x2 = _cross(px, py, pz, ra0, ra1, ra2)
        aq[c, j] = ra0
        aq[3 + c, j] = ra1
        aq[6 + c, j] = ra2
        aq[9 + c, j] = x0 + r00 * qc0 + r01 * qc1 + r02 * qc2
        aq[12 + c, j] = x1 + r10 * qc0 + r11 * qc1 + r12 * qc2
        aq[15 + c, j] = x2 + r20 * qc0 + r21 * qc1 + r22 * qc2


@numba.njit(cache=True, fastmath=_FLAGS, inline="always")
def _column(aq, mw, j, col, tangent):
    """Column ``col`` of ``M = Ad_{g_{k-1}} J_l(Omega_k) dOmega_k/dw`` for lane ``j``: the spatial
    twist that a unit change of one Magnus input adds (``mw[6 r + col]``, rows ``zeta_w`` then
    ``zeta_v``), from that input's exponent tangent ``(o, n)`` (:func:`_omega_tangent`)."""
    ox, oy, oz, nx, ny, nz = tangent
    # P dOmega = (R A o, (hat(p) R A + R Q) o + R A n)
    mw[col, j] = aq[0, j] * ox + aq[1, j] * oy + aq[2, j] * oz
    mw[6 + col, j] = aq[3, j] * ox + aq[4, j] * oy + aq[5, j] * oz
    mw[12 + col, j] = aq[6, j] * ox + aq[7, j] * oy + aq[8, j] * oz
    fx = aq[9, j] * ox + aq[10, j] * oy + aq[11, j] * oz
    fy = aq[12, j] * ox + aq[13, j] * oy + aq[14, j] * oz
    fz = aq[15, j] * ox + aq[16, j] * oy + aq[17, j] * oz
    mw[18 + col, j] = fx + aq[0, j] * nx + aq[1, j] * ny + aq[2, j] * nz
    mw[24 + col, j] = fy + aq[3, j] * nx + aq[4, j] * ny + aq[5, j] * nz
    mw[30 + col, j] = fz + aq[6, j] * nx + aq[7, j] * ny + aq[8, j] * nz


@numba.njit(cache=True, fastmath=_FLAGS)
def _integrate_jacobian(
    cx, cy, length, n_segments, stride, basis, wbasis, out_p, out_r, out_dp, out_dt
):
    """:func:`_integrate` plus the exact derivatives of the stored nodes.

    Parameters
    ----------
    cx, cy, length, n_segments, stride, basis, out_p, out_r
        As :func:`_integrate` (``out_p``, ``out_r`` come out bit-identical to it).
    wbasis : ndarray, shape (n_segments, 3, K)
        Derivatives of the Magnus inputs ``(w1, w2, w3)`` of every segment with respect to a
        coefficient of their axis (:func:`magnus_basis`).
    out_dp : ndarray, shape (B, n_segments // stride + 1, 3 * 2K)
        ``d p_d / d c_q`` at the stored nodes, ``[shape, node, 2K d + q]`` (written; batch-major,
        the layout of a Jacobian, so callers need no transpose).
    out_dt : ndarray, shape (B, n_segments // stride + 1, 3 * 2K)
        ``d (R e3)_d / d c_q`` at the stored nodes, likewise (written).
    """
    n_batch = cx.shape[1]
    n_modes = cx.shape[0]
    n_out = out_p.shape[0]
    n_row = out_dp.shape[2]
    out_p[0] = 0.0
    out_r[0] = 0.0
    out_r[0, 0] = 1.0
    out_r[0, 4] = 1.0
    out_r[0, 8] = 1.0
    out_dp[:, 0] = 0.0
    out_dt[:, 0] = 0.0
    pb = np.empty((n_out, 3, _LANES))
    rb = np.empty((n_out, 9, _LANES))
    dpb = np.empty((n_out, n_row, _LANES))
    dtb = np.empty((n_out, n_row, _LANES))
    cxp = np.empty((n_modes, _LANES))
    cyp = np.empty((n_modes, _LANES))
    lo = 0
    while lo < n_batch:
        rem = _jac_block_from(
            lo, cx, cy, length, n_segments, stride, basis, wbasis, cxp, cyp, pb, rb, dpb, dtb
        )
        for k in range(1, n_out):
            for m in range(3):
                for j in range(rem):
                    out_p[k, m, lo + j] = pb[k, m, j]
            for m in range(9):
                for j in range(rem):
                    out_r[k, m, lo + j] = rb[k, m, j]
            for j in range(rem):
                for m in range(n_row):
                    out_dp[lo + j, k, m] = dpb[k, m, j]
                    out_dt[lo + j, k, m] = dtb[k, m, j]
        lo += _LANES


@numba.njit(cache=True, fastmath=_FLAGS)
def _jac_block(lo, cx, cy, length, n_segments, stride, basis, wbasis, out_p, out_r, out_dp, out_dt):
    """:func:`_jac_lanes` on the :data:`_LANES` shapes from column ``lo`` into block-local outputs
    (not inlined: compiled once for every caller)."""
    _jac_lanes(
        lo, _LANES, cx, cy, length, n_segments, stride, basis, wbasis, out_p, out_r, out_dp, out_dt
    )


@numba.njit(cache=True, fastmath=_FLAGS, inline="always")
def _jac_block_from(
    lo, cx, cy, length, n_segments, stride, basis, wbasis, cxp, cyp, pb, rb, dpb, dtb
):  # fmt: skip
    """:func:`_jac_block` on the shapes from column ``lo`` into the block buffers ``pb, rb, dpb,
    dtb``; returns how many of its lanes are real shapes.

    A full block reads ``cx, cy`` in place. The tail runs as one padded block in ``cxp, cyp``
    ``(K, _LANES)`` (copies of its last shape): the same lane code for every shape, so results
    do not depend on the batch.
    """
    rem = min(_LANES, cx.shape[1] - lo)
    if rem == _LANES:
        _jac_block(lo, cx, cy, length, n_segments, stride, basis, wbasis, pb, rb, dpb, dtb)
    else:
        for i in range(cx.shape[0]):
            for j in range(_LANES):
                src = lo + min(j, rem - 1)
                cxp[i, j] = cx[i, src]
                cyp[i, j] = cy[i, src]
        _jac_block(0, cxp, cyp, length, n_segments, stride, basis, wbasis, pb, rb, dpb, dtb)
    return rem


@numba.njit(cache=True, fastmath=_FLAGS)
def _residual_jacobian(
    cx, cy, q, t, length, scale, n_segments, stride, basis, wbasis,
    out_res, out_jac, out_pts, out_tcp, out_s1, out_s2,
):  # fmt: skip
    """The 27 residuals of docs/design.md §5 and their Jacobian in one pass (``evaluate``).

    The same lane code as :func:`_integrate_jacobian`; each block's nodes go straight from its
    local buffers into the residual layout, and only the tip's tangent derivatives are formed.
    Every output equals what :func:`~contirob_gym.kinematics.evaluate` computes from
    :func:`integrate_jacobian` with numpy, bit for bit: ``r = (p_i - q_i) scale`` and
    ``t(L) - t_ideal``, ``dr/dc = (dp_i/dc) scale`` and ``dt/dc``, and the sums of squares
    accumulated left to right (:func:`row_sums`).

    Parameters
    ----------
    cx, cy : ndarray, shape (K, B)
        Coefficients, as :func:`_integrate`.
    q : ndarray, shape (B, 8, 3)
        Ideal division points.
    t : ndarray, shape (B, 3)
        Ideal TCP vectors.
    length, scale : float
        ``L`` and the point weight ``1 / (L sqrt 8)``.
    n_segments, stride, basis, wbasis
        As :func:`_integrate_jacobian` (``n_segments // stride = 8``).
    out_res : ndarray, shape (B, 27)
    out_jac : ndarray, shape (B, 27, 2K)
    out_pts : ndarray, shape (B, 8, 3)
    out_tcp : ndarray, shape (B, 3)
    out_s1, out_s2 : ndarray, shape (B,)
        ``sum_i |p_i - q_i|^2`` and ``|t(L) - t_ideal|^2`` (all written).
    """
    n_batch = cx.shape[1]
    n_modes = cx.shape[0]
    n_par = 2 * n_modes
    n_out = n_segments // stride + 1
    n_div = n_out - 1
    pb = np.empty((n_out, 3, _LANES))
    rb = np.empty((n_out, 9, _LANES))
    dpb = np.empty((n_out, 3 * n_par, _LANES))
    dtb = np.empty((1, 3 * n_par, _LANES))
    cxp = np.empty((n_modes, _LANES))
    cyp = np.empty((n_modes, _LANES))
    lo = 0
    while lo < n_batch:
        rem = _jac_block_from(
            lo, cx, cy, length, n_segments, stride, basis, wbasis, cxp, cyp, pb, rb, dpb, dtb
        )
        for j in range(rem):
            b = lo + j
            s1 = 0.0
            for i in range(n_div):
                for d in range(3):
                    pv = pb[i + 1, d, j]
                    dv = pv - q[b, i, d]
                    out_pts[b, i, d] = pv
                    out_res[b, 3 * i + d] = dv * scale
                    sq = dv * dv
                    s1 = sq if i == 0 and d == 0 else s1 + sq
                    for c in range(n_par):
                        out_jac[b, 3 * i + d, c] = dpb[i + 1, d * n_par + c, j] * scale
            s2 = 0.0
            for d in range(3):
                tv = rb[n_div, 3 * d + 2, j]
                dv = tv - t[b, d]
                out_tcp[b, d] = tv
                out_res[b, 3 * n_div + d] = dv
                sq = dv * dv
                s2 = sq if d == 0 else s2 + sq
                for c in range(n_par):
                    out_jac[b, 3 * n_div + d, c] = dtb[0, d * n_par + c, j]
            out_s1[b] = s1
            out_s2[b] = s2
        lo += _LANES


@numba.njit(cache=True, fastmath=_FLAGS)
def _fwd_block(lo, cx, cy, length, n_segments, stride, basis, out_p, out_r):
    """:func:`_run_lanes` on the :data:`_LANES` shapes from column ``lo`` (not inlined)."""
    _run_lanes(lo, _LANES, cx, cy, length, n_segments, stride, basis, out_p, out_r)


# --- batched Levenberg-Marquardt on the 27 residuals (contirob_gym.identify) ----------------------

#: Largest LM step (Euclidean norm in coefficient space, radians): a damped step longer than this
#: is shortened to it, so a far-off shape is approached in bends of at most 1 rad instead of one
#: wild Gauss-Newton jump into the landscape's outer local minima.
_LM_MAX_STEP = 1.0


@numba.njit(cache=True, fastmath=_FLAGS, inline="always")
def _lm_residuals(width, n_par, n_div, out_p, out_r, out_dp, out_dt, q, t, w, lo, res, jac):
    """Residuals ``res (27, width)`` and, when ``jac`` has rows, ``jac (27 n_par, width)`` of the
    block's stored nodes against targets ``q (B, 8, 3)``, ``t (B, 3)`` with per-point weights
    ``w (B, 8)`` (``1 / (L sqrt(n_sensed))`` for a sensed point, 0 otherwise)."""
    for i in range(n_div):
        node = i + 1
        for d in range(3):
            row = 3 * i + d
            for j in range(width):
                res[row, j] = (out_p[node, d, j] - q[lo + j, i, d]) * w[lo + j, i]
    node = n_div
    for d in range(3):
        for j in range(width):
            res[3 * n_div + d, j] = out_r[node, 3 * d + 2, j] - t[lo + j, d]
    if jac.shape[0] > 0:
        for i in range(n_div):
            node = i + 1
            for d in range(3):
                row = 3 * i + d
                for c in range(n_par):
                    for j in range(width):
                        jac[row * n_par + c, j] = out_dp[node, d * n_par + c, j] * w[lo + j, i]
        for d in range(3):
            row = 3 * n_div + d
            for c in range(n_par):
                for j in range(width):
                    jac[row * n_par + c, j] = out_dt[0, d * n_par + c, j]


@numba.njit(cache=True)
def _cholesky_solve(a, b, n):
    """Solve ``a x = b`` in place (``b`` becomes ``x``) for a symmetric positive definite ``a``
    (n x n, overwritten by its Cholesky factor); False if ``a`` is not positive definite."""
    for i in range(n):
        for k in range(i + 1):
            s = a[i, k]
            for m in range(k):
                s -= a[i, m] * a[k, m]
            if i == k:
                if not s > 0.0:
                    return False
                a[i, i] = math.sqrt(s)
            else:
                a[i, k] = s / a[k, k]
    for i in range(n):
        s = b[i]
        for m in range(i):
            s -= a[i, m] * b[m]
        b[i] = s / a[i, i]
    for i in range(n - 1, -1, -1):
        s = b[i]
        for m in range(i + 1, n):
            s -= a[m, i] * b[m]
        b[i] = s / a[i, i]
    return True


@numba.njit(cache=True)
def _lm_block(
    lo, x, q, t, w, length, n_segments, stride, basis, wbasis, max_evals, jac_cost,
    ftol, xtol, out_f, out_evals, out_iters, out_conv,
):  # fmt: skip
    """Levenberg-Marquardt (Marquardt's diagonal scaling, Nielsen's damping updates reduced to
    x1/3 on success and x4 on failure) for the :data:`_LANES` shapes from row ``lo``, in lockstep;
    each lane's arithmetic is its own, so results do not depend on the batch."""
    width = _LANES
    n_par = x.shape[1]
    n_modes = n_par // 2
    n_div = q.shape[1]
    n_out = n_segments // stride + 1
    cx = np.empty((n_modes, width))
    cy = np.empty((n_modes, width))
    p_ = np.empty((n_out, 3, width))
    r_ = np.empty((n_out, 9, width))
    dp = np.empty((n_out, 3 * n_par, width))
    dt = np.empty((1, 3 * n_par, width))  # the tip's tangent derivatives only
    res = np.empty((3 * n_div + 3, width))
    jac = np.empty(((3 * n_div + 3) * n_par, width))
    none = np.empty((0, width))
    xs = np.empty((width, n_par))
    xt = np.empty((width, n_par))
    grad = np.empty((width, n_par))
    hess = np.empty((width, n_par, n_par))
    a = np.empty((n_par, n_par))
    step = np.empty(n_par)
    f = np.empty(width)
    lam = np.full(width, 1e-3)
    active = np.ones(width, dtype=np.bool_)
    need_jac = np.ones(width, dtype=np.bool_)
    evals = np.zeros(width, dtype=np.int64)
    iters = np.zeros(width, dtype=np.int64)
    conv = np.zeros(width, dtype=np.bool_)
    n_res = 3 * n_div + 3
    for j in range(width):
        for c in range(n_par):
            xs[j, c] = x[lo + j, c]
    first = True
    while True:
        # 1. residuals and Jacobian at the current points of the lanes that need them
        any_jac = False
        for j in range(width):
            if active[j] and need_jac[j]:
                if evals[j] + jac_cost > max_evals:
                    active[j] = False
                else:
                    any_jac = True
        if any_jac:
            for j in range(width):
                for i in range(n_modes):
                    cx[i, j] = xs[j, i]
                    cy[i, j] = xs[j, n_modes + i]
            _jac_block(0, cx, cy, length, n_segments, stride, basis, wbasis, p_, r_, dp, dt)
            _lm_residuals(width, n_par, n_div, p_, r_, dp, dt, q, t, w, lo, res, jac)
            for j in range(width):
                if not (active[j] and need_jac[j]):
                    continue
                evals[j] += jac_cost
                need_jac[j] = False
                s = 0.0
                for m in range(n_res):
                    s += res[m, j] * res[m, j]
                if first:
                    f[j] = s
                for c in range(n_par):
                    g = 0.0
                    for m in range(n_res):
                        g += jac[m * n_par + c, j] * res[m, j]
                    grad[j, c] = g
                    for e in range(c + 1):
                        hcc = 0.0
                        for m in range(n_res):
                            hcc += jac[m * n_par + c, j] * jac[m * n_par + e, j]
                        hess[j, c, e] = hcc
                        hess[j, e, c] = hcc
        first = False
        # 2. damped Gauss-Newton step of every active lane
        any_active = False
        for j in range(width):
            if not active[j]:
                continue
            if f[j] <= 1e-300 or evals[j] + 1 > max_evals:
                active[j] = False
                conv[j] = conv[j] or f[j] <= 1e-300
                continue
            dmax = 0.0
            for c in range(n_par):
                dmax = max(dmax, hess[j, c, c])
            solved = False
            while not solved:
                for c in range(n_par):
                    for e in range(n_par):
                        a[c, e] = hess[j, c, e]
                    a[c, c] += lam[j] * max(hess[j, c, c], 1e-12 * dmax + 1e-300)
                    step[c] = -grad[j, c]
                solved = _cholesky_solve(a, step, n_par)
                if not solved:
                    lam[j] *= 4.0
                    if lam[j] > 1e20:
                        break
            if not solved:
                active[j] = False
                conv[j] = math.isfinite(f[j])  # no descent step is left: a stationary point
                continue
            snorm = 0.0
            xnorm = 0.0
            for c in range(n_par):
                snorm += step[c] * step[c]
                xnorm += xs[j, c] * xs[j, c]
            shrink = 1.0
            if snorm > _LM_MAX_STEP * _LM_MAX_STEP:  # a trust radius in coefficient space
                shrink = _LM_MAX_STEP / math.sqrt(snorm)
                snorm = _LM_MAX_STEP * _LM_MAX_STEP
            for c in range(n_par):
                xt[j, c] = xs[j, c] + shrink * step[c]
            if math.sqrt(snorm) <= xtol * (math.sqrt(xnorm) + xtol):
                active[j] = False
                conv[j] = True
                continue
            any_active = True
        if not any_active:
            break
        # 3. residuals at the trial points (one evaluation each)
        for j in range(width):
            src = xt if active[j] else xs
            for i in range(n_modes):
                cx[i, j] = src[j, i]
                cy[i, j] = src[j, n_modes + i]
        _fwd_block(0, cx, cy, length, n_segments, stride, basis, p_, r_)
        _lm_residuals(width, n_par, n_div, p_, r_, dp, dt, q, t, w, lo, res, none)
        for j in range(width):
            if not active[j]:
                continue
            evals[j] += 1
            iters[j] += 1
            s = 0.0
            for m in range(n_res):
                s += res[m, j] * res[m, j]
            if s < f[j]:
                reduction = f[j] - s
                for c in range(n_par):
                    xs[j, c] = xt[j, c]
                f[j] = s
                lam[j] = max(lam[j] / 3.0, 1e-12)
                need_jac[j] = True
                if reduction <= ftol * s:
                    active[j] = False
                    conv[j] = True
            else:
                lam[j] *= 4.0
                if lam[j] > 1e20:
                    active[j] = False
                    conv[j] = True
    for j in range(width):
        for c in range(n_par):
            x[lo + j, c] = xs[j, c]
        out_f[lo + j] = f[j]
        out_evals[lo + j] = evals[j]
        out_iters[lo + j] = iters[j]
        out_conv[lo + j] = conv[j]


@numba.njit(cache=True)
def _lm_solve(
    x, q, t, w, length, n_segments, stride, basis, wbasis, max_evals, jac_cost, ftol, xtol,
    out_f, out_evals, out_iters, out_conv,
):  # fmt: skip
    """Batched Levenberg-Marquardt from the starts ``x (B, 2K)`` (overwritten by the solutions).

    Blocks of :data:`_LANES` shapes (the tail padded with copies of its last shape);
    ``stride = n_segments / 8``, so the stored nodes are the division points.
    """
    n_batch = x.shape[0]
    lo = 0
    while lo + _LANES <= n_batch:
        _lm_block(
            lo, x, q, t, w, length, n_segments, stride, basis, wbasis, max_evals, jac_cost,
            ftol, xtol, out_f, out_evals, out_iters, out_conv,
        )  # fmt: skip
        lo += _LANES
    rem = n_batch - lo
    if rem > 0:  # one padded block of copies of the last shape, as in _integrate_jacobian
        idx = np.empty(_LANES, dtype=np.int64)
        for j in range(_LANES):
            idx[j] = lo + min(j, rem - 1)
        xp = np.ascontiguousarray(x[idx])
        fp = np.empty(_LANES)
        ep = np.empty(_LANES, dtype=np.int64)
        ip = np.empty(_LANES, dtype=np.int64)
        cp = np.empty(_LANES, dtype=np.bool_)
        _lm_block(
            0, xp, np.ascontiguousarray(q[idx]), np.ascontiguousarray(t[idx]),
            np.ascontiguousarray(w[idx]), length, n_segments, stride, basis, wbasis, max_evals,
            jac_cost, ftol, xtol, fp, ep, ip, cp,
        )  # fmt: skip
        for j in range(rem):
            x[lo + j] = xp[j]
            out_f[lo + j] = fp[j]
            out_evals[lo + j] = ep[j]
            out_iters[lo + j] = ip[j]
            out_conv[lo + j] = cp[j]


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


@functools.lru_cache(maxsize=64)
def magnus_basis(n_segments: int, n_modes: int) -> np.ndarray:
    """Derivatives of the Magnus inputs of every segment with respect to one coefficient.

    With ``h = L / n`` and ``T_q = T_i`` at the segment's Gauss points (:func:`gauss_basis`),
    ``w1 = -h u(x_2)``, ``w2 = -(sqrt(15) h / 3)(u(x_3) - u(x_1))`` and
    ``w3 = -(10 h / 3)(u(x_3) - 2 u(x_2) + u(x_1))`` on the coefficient's axis, and ``u`` carries
    ``1 / L``, so the derivatives do not depend on ``L``.

    Returns
    -------
    ndarray, shape (n_segments, 3, n_modes)
        ``d (w1, w2, w3) / d c_i`` (read-only, cached).
    """
    t = gauss_basis(n_segments, n_modes)
    out = np.empty((n_segments, 3, n_modes))
    out[:, 0] = -t[:, 1] / n_segments
    out[:, 1] = -(_SQRT15 / 3.0) * (t[:, 2] - t[:, 0]) / n_segments
    out[:, 2] = -(10.0 / 3.0) * (t[:, 2] - 2.0 * t[:, 1] + t[:, 0]) / n_segments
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


# --- fused environment step (called by contirob_gym.envs) ---
#
# The compiled step of ContinuumFitEnv and ContinuumFitVectorEnv (contirob_gym.envs._core.Batch):
# update the coefficients, integrate with _integrate above and write the objectives, the
# observation and (vector env) the rewards and episode flags, all in one compiled call. They live
# in this file, not in contirob_gym.envs, because numba's disk cache (cache=True) checks only the
# source file of the cached function itself: a cached kernel that calls _integrate from another
# file would keep running stale machine code after _integrate changes. Here any edit of the file
# invalidates every cached kernel together. The env reaches them through the public
# contirob_gym.kinematics.fused (never through this private module).

#: Division points of the objectives (``contirob_gym.kinematics.N_DIVISIONS``; asserted equal in
#: :mod:`contirob_gym.kinematics.fused`).
_ENV_N_DIVISIONS = 8


@numba.njit(cache=True)
def _env_check_actions(actions, act):
    """First bad action entry of an acting row: ``(kind, row, index)``, kind 0 ok / 1 NaN-inf / 2
    outside [-1, 1]."""
    for b in range(actions.shape[0]):
        if act[b]:
            for j in range(actions.shape[1]):
                x = actions[b, j]
                if not math.isfinite(x):
                    return 1, b, j
                if x < -1.0 or x > 1.0:
                    return 2, b, j
    return 0, 0, 0


@numba.njit(cache=True, inline="always")
def _env_chunk(
    c, per, coeffs, actions, act, max_step, box, length, n_segments, stride, basis,
    seen, true, tcp, cxs, cys, out_p, out_r, state, evals, success, obs,
):  # fmt: skip
    """Advance rows ``[c * per, c * per + per)`` (chunk ``c``): update, integrate, finish.

    ``cxs[c]``, ``cys[c]`` ``(K, per)`` are the chunk's structure-of-arrays coefficients and
    ``out_p[c]`` ``(9, 3, per)``, ``out_r[c]`` ``(9, 9, per)`` its division-node poses.
    """
    n_modes = coeffs.shape[2]
    lo = c * per
    hi = min(coeffs.shape[0], lo + per)
    # c <- clip(c + max_step * a, lo, hi) for the acting rows
    for b in range(lo, hi):
        if act[b]:
            for a in range(2):
                for k in range(n_modes):
                    j = a * n_modes + k
                    x = coeffs[b, a, k] + max_step * actions[b, j]
                    if x < box[0, j]:
                        x = box[0, j]
                    elif x > box[1, j]:
                        x = box[1, j]
                    coeffs[b, a, k] = x
        for k in range(n_modes):
            cxs[c, k, b - lo] = coeffs[b, 0, k]
            cys[c, k, b - lo] = coeffs[b, 1, k]
    _integrate(cxs[c], cys[c], length, n_segments, stride, basis, out_p[c], out_r[c])
    pos = out_p[c]
    rot = out_r[c]
    scale = 1.0 / (_ENV_N_DIVISIONS * length * length)
    inv_l = 1.0 / length  # the observation scales by multiplication: no divisions per step
    n_div = seen.shape[1]
    for b in range(lo, hi):
        col = b - lo
        s_seen = 0.0
        s_true = 0.0
        for i in range(n_div):
            for d in range(3):
                p = pos[i + 1, d, col]
                e = p - seen[b, i, d]
                s_seen += e * e
                e = p - true[b, i, d]
                s_true += e * e
                obs[b, 3 * i + d] = seen[b, i, d] * inv_l
                obs[b, 3 * n_div + 3 * i + d] = p * inv_l
        s_tcp = 0.0
        for d in range(3):
            t = rot[n_div, 3 * d + 2, col]  # t = R(L) e3, column 2 of the row-major R
            e = t - tcp[b, d]
            s_tcp += e * e
            obs[b, 6 * n_div + d] = tcp[b, d]
            obs[b, 6 * n_div + 3 + d] = t
        for a in range(2):
            for k in range(n_modes):
                j = a * n_modes + k
                obs[b, 6 * n_div + 6 + j] = (coeffs[b, a, k] - box[2, j]) * box[4, j]
        fit = s_true * scale + s_tcp
        state[b, 0] = s_seen * scale
        state[b, 1] = s_tcp
        state[b, 2] = fit
        if act[b]:
            evals[b] += 1
            if fit < state[b, 3]:
                state[b, 3] = fit
            success[b] = fit <= state[b, 4]


@numba.njit(cache=True)
def _env_advance(
    coeffs, actions, act, max_step, box, length, n_segments, stride, basis,
    seen, true, tcp, cxs, cys, out_p, out_r, state, evals, success, obs,
):  # fmt: skip
    """Serial step kernel: every chunk in turn (one chunk for the single env)."""
    per = cxs.shape[2]
    for c in range(cxs.shape[0]):
        _env_chunk(
            c, per, coeffs, actions, act, max_step, box, length, n_segments, stride, basis,
            seen, true, tcp, cxs, cys, out_p, out_r, state, evals, success, obs,
        )  # fmt: skip


# Not cached: numba's cache of parallel functions can race (numba #10128), and no cached function
# may call this one (numba #8578), so the vector env calls it from Python, never from a kernel.
@numba.njit(parallel=True)
def _env_advance_parallel(
    coeffs, actions, act, max_step, box, length, n_segments, stride, basis,
    seen, true, tcp, cxs, cys, out_p, out_r, state, evals, success, obs,
):  # fmt: skip
    """:func:`_env_advance` with the chunks run in parallel threads.

    A row's arithmetic does not depend on its chunk or lane, so results are bit-identical.
    """
    per = cxs.shape[2]
    for c in numba.prange(cxs.shape[0]):
        _env_chunk(
            c, per, coeffs, actions, act, max_step, box, length, n_segments, stride, basis,
            seen, true, tcp, cxs, cys, out_p, out_r, state, evals, success, obs,
        )  # fmt: skip


@numba.njit(cache=True)
def _env_vector_finish(
    act, state, success, evals, target, coeffs, elapsed, max_steps, autoreset,
    floats, flags, ints, coeffs_out,
):  # fmt: skip
    """Rewards ``-(MSE1 + MSE2)`` (0 for autoreset rows), step counts, termination on success,
    truncation at ``max_steps`` (``TimeLimit``'s rule) and the next step's autoreset flags, with
    the info columns. Outputs: ``floats`` ``(6, n)`` rewards, mse1, mse2, fitness, best fitness,
    optimum; ``flags`` ``(3, n)`` terminated, truncated, success; ``ints`` ``(2, n)`` evaluations,
    target ids; ``coeffs_out`` ``(n, 2K)`` coefficients. Returns whether any row autoresets."""
    n_modes = coeffs.shape[2]
    pending = False
    for b in range(act.shape[0]):
        if act[b]:
            floats[0, b] = -(state[b, 0] + state[b, 1])
            elapsed[b] += 1
            terminated = success[b]
            truncated = elapsed[b] >= max_steps
        else:
            floats[0, b] = 0.0
            elapsed[b] = 0
            terminated = False
            truncated = False
        flags[0, b] = terminated
        flags[1, b] = truncated
        flags[2, b] = success[b]
        autoreset[b] = terminated or truncated
        pending = pending or autoreset[b]
        floats[1, b] = state[b, 0]
        floats[2, b] = state[b, 1]
        floats[3, b] = state[b, 2]
        floats[4, b] = state[b, 3]
        floats[5, b] = state[b, 5]
        ints[0, b] = evals[b]
        ints[1, b] = target[b]
        for a in range(2):
            for k in range(n_modes):
                coeffs_out[b, a * n_modes + k] = coeffs[b, a, k]
    return pending


@numba.njit(cache=True)
def _env_vector_start(actions, autoreset, act):
    """Set ``act = ~autoreset`` and return :func:`_env_check_actions`'s finding."""
    for b in range(act.shape[0]):
        act[b] = not autoreset[b]
    return _env_check_actions(actions, act)


@numba.njit(cache=True)
def _env_vector_step(
    actions, autoreset, elapsed, max_steps, coeffs, act, max_step, box, length, n_segments,
    stride, basis, seen, true, tcp, cxs, cys, out_p, out_r, state, evals, success, target, obs,
    floats, flags, ints, coeffs_out,
):  # fmt: skip
    """One single-thread vector step in one call: :func:`_env_vector_start` (the rows not
    autoresetting act, their actions are checked), the single env's kernel :func:`_env_advance`
    on every row, then :func:`_env_vector_finish`.

    Returns ``(0, 0, 0, pending)`` with ``pending`` 1 when a row autoresets at the next step, or
    before changing any state :func:`_env_check_actions`'s finding and 0.
    """
    kind, bad_row, bad_col = _env_vector_start(actions, autoreset, act)
    if kind:
        return kind, bad_row, bad_col, 0
    _env_advance(
        coeffs, actions, act, max_step, box, length, n_segments, stride, basis,
        seen, true, tcp, cxs, cys, out_p, out_r, state, evals, success, obs,
    )  # fmt: skip
    pending = _env_vector_finish(
        act, state, success, evals, target, coeffs, elapsed, max_steps, autoreset,
        floats, flags, ints, coeffs_out,
    )  # fmt: skip
    return 0, 0, 0, int(pending)


def integrate_jacobian(
    coeffs: np.ndarray, length: float, n_segments: int, stride: int = 1
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Run :func:`_integrate_jacobian` on validated ``(B, 2, K)`` float64 coefficients.

    Returns
    -------
    positions : ndarray, shape (B, n_out, 3)
    rotations : ndarray, shape (B, n_out, 3, 3)
        As :func:`integrate` (bit-identical), ``n_out = n_segments // stride + 1``.
    d_positions : ndarray, shape (B, n_out, 3, 2K)
        ``d p(s_k) / d c`` in the flat coefficient order.
    d_tangents : ndarray, shape (B, n_out, 3, 2K)
        ``d (R(s_k) e3) / d c``.
    """
    batch, _, n_modes = coeffs.shape
    n_par = 2 * n_modes
    cx = np.ascontiguousarray(coeffs[:, 0, :].T)
    cy = np.ascontiguousarray(coeffs[:, 1, :].T)
    n_out = n_segments // stride + 1
    out_p = np.empty((n_out, 3, batch))
    out_r = np.empty((n_out, 9, batch))
    out_dp = np.empty((batch, n_out, 3 * n_par))
    out_dt = np.empty((batch, n_out, 3 * n_par))
    basis = gauss_basis(int(n_segments), int(n_modes))
    wbasis = magnus_basis(int(n_segments), int(n_modes))
    _integrate_jacobian(
        cx, cy, float(length), int(n_segments), int(stride), basis, wbasis,
        out_p, out_r, out_dp, out_dt,
    )  # fmt: skip
    positions = out_p.transpose(2, 0, 1)
    rotations = out_r.transpose(2, 0, 1).reshape(batch, n_out, 3, 3)
    d_positions = out_dp.reshape(batch, n_out, 3, n_par)
    d_tangents = out_dt.reshape(batch, n_out, 3, n_par)
    return positions, rotations, d_positions, d_tangents


def residual_jacobian(
    coeffs: np.ndarray,
    ideal_points: np.ndarray,
    ideal_tcp: np.ndarray,
    length: float,
    n_segments: int,
    stride: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Run :func:`_residual_jacobian` on validated float64 arrays of one batch ``B``.

    Parameters
    ----------
    coeffs : ndarray, shape (B, 2, K)
    ideal_points : ndarray, shape (B, n, 3), ``n = n_segments // stride``
    ideal_tcp : ndarray, shape (B, 3)

    Returns
    -------
    residuals : ndarray, shape (B, 3 n + 3)
    jacobian : ndarray, shape (B, 3 n + 3, 2K)
    points : ndarray, shape (B, n, 3)
    tcp : ndarray, shape (B, 3)
    s1, s2 : ndarray, shape (B,)
        Unweighted sums of squares of the point and the TCP differences.
    """
    batch, _, n_modes = coeffs.shape
    n_div = n_segments // stride
    n_res = 3 * n_div + 3
    cx = np.ascontiguousarray(coeffs[:, 0, :].T)
    cy = np.ascontiguousarray(coeffs[:, 1, :].T)
    out_res = np.empty((batch, n_res))
    out_jac = np.empty((batch, n_res, 2 * n_modes))
    out_pts = np.empty((batch, n_div, 3))
    out_tcp = np.empty((batch, 3))
    out_s1 = np.empty(batch)
    out_s2 = np.empty(batch)
    scale = 1.0 / (length * np.sqrt(n_div))
    _residual_jacobian(
        cx, cy, np.ascontiguousarray(ideal_points), np.ascontiguousarray(ideal_tcp),
        float(length), float(scale), int(n_segments), int(stride),
        gauss_basis(int(n_segments), int(n_modes)), magnus_basis(int(n_segments), int(n_modes)),
        out_res, out_jac, out_pts, out_tcp, out_s1, out_s2,
    )  # fmt: skip
    return out_res, out_jac, out_pts, out_tcp, out_s1, out_s2
