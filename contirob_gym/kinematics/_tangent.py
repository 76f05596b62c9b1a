"""Protocol-3 Jacobian kernel: forward tangents of the Magnus steps, every product fused.

The same mathematics as the published analytic Jacobian of :mod:`contirob_gym.kinematics._kernels`
(see its section "analytic Jacobian"): a perturbation ``dc`` of the coefficients perturbs every
segment's exponent by ``dOmega_k = (dOmega_k / dw_k) W_k dc`` (``w_k`` the segment's six Magnus
inputs, linear in the coefficients through the fixed basis ``W_k``, :func:`_kernels.magnus_basis`)
and the pose by ``dg(s) = hat(zeta(s)) g(s)``, with the spatial twist

    zeta_k = zeta_{k-1} + Ad_{g_{k-1}} J_l(Omega_k) dOmega_k,      zeta_0 = 0

(Murray, Li & Sastry 1994, section 2.4; ``J_l`` the left Jacobian of SE(3), Barfoot & Furgale,
IEEE T-RO 30(3), 2014, eq. 102), so that ``dp = zeta_w x p + zeta_v`` and ``dt = zeta_w x t``.

What differs from the published kernel is the arithmetic, not the method, so it is a new kernel
for benchmark protocol 3 (protocols 1 and 2 keep the published one bit for bit):

- every sum of products of the tangent part (the blocks of ``P = Ad_g J_l``, the columns of
  ``M = P dOmega/dw``, the exponent tangents) is a chain of explicit fused multiply-adds
  (:func:`_kernels.fma`, one rounding each, the same on every CPU), which halves the floating
  point instructions of the tangent part;
- the residuals and their Jacobian leave the lane loop in the residual layout directly (points
  weighted ``1 / (L sqrt 8)``, then the tip tangent), with no intermediate node buffers.

The poses are :func:`_kernels._run_lanes`' own arithmetic (the same inlined functions), so the
residuals equal :func:`contirob_gym.kinematics.evaluate`'s bit for bit; only the Jacobian's last
bits differ from the published kernel's (about 1e-15 relative, tested at 1e-10).

**numba's disk cache.** numba keys a cached function by its own source file only, and these
kernels inline functions of :mod:`._kernels`: an edit there would leave stale machine code here.
:func:`contirob_gym.kinematics._cache_guard.guard` (called at the end of this module) folds the
hash of every source file the kernels depend on into a stamp beside numba's index and discards
the cached entries of this module when the stamp differs; see that module.

These functions are private: :func:`contirob_gym.kinematics.tangent_evaluate` validates inputs
and calls them.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from contirob_gym.kinematics import _cache_guard, _kernels
from contirob_gym.kinematics._kernels import (
    _COS_C,
    _FLAGS,
    _Q2_C,
    _Q3_C,
    _R12,
    _R30,
    _R60,
    _R240,
    _SIN_C,
    _SQRT15,
    _TSIN_C,
    _advance_pose,
    _omega,
    _series,
    _strains,
    fma,
)


def _lane_width() -> int:
    """Lanes per block for numba's compile target: 16 with AVX-512 (the published kernels'
    width, two 8-wide vectors), else 32 (eight 4-wide AVX2 vectors per quantity: measured on an
    AMD EPYC (znver3) 8-10 % faster than 16, and 64 slower again, its working set exceeding the
    32 KB L1 cache). Each lane's arithmetic is the same at every width, so the width changes
    speed only, never a value (tested)."""
    cpu_name = getattr(numba.config, "CPU_NAME", None)
    features = getattr(numba.config, "CPU_FEATURES", None) or ""
    name = (cpu_name or "host").lower()
    if name == "host" or not features:
        import llvmlite.binding as ll  # type: ignore[import-untyped]

        if name == "host":
            name = ll.get_host_cpu_name().lower()
        if not features and cpu_name is None:
            features = ll.get_host_cpu_features().flatten()
    avx512 = "+avx512f" in features or (not features and "avx512" in name)
    return 16 if avx512 else 32


#: Lanes per block of the protocol-3 kernels (see :func:`_lane_width`): a compile-time constant.
LANES = _lane_width()


@numba.njit(cache=True, fastmath=_FLAGS, inline="always")
def _cross_f(ax, ay, az, bx, by, bz):
    """``a x b`` with each component one fused multiply-add."""
    return fma(ay, bz, -(az * by)), fma(az, bx, -(ax * bz)), fma(ax, by, -(ay * bx))


@numba.njit(cache=True, fastmath=_FLAGS, inline="always")
def _dot3(a0, a1, a2, b0, b1, b2):
    """``a . b`` as two fused multiply-adds."""
    return fma(a2, b2, fma(a1, b1, a0 * b0))


@numba.njit(cache=True, fastmath=_FLAGS, inline="always")
def _operands(h, w1x, w1y, w2x, w2y, w3x, w3y):
    """The bracket operands ``left = -20 a1 - a3 + C1`` and ``right = a2 + C2`` of the Magnus
    exponent (as in :func:`_kernels._omega`), fused; shared by the six tangent columns."""
    z12 = fma(w1x, w2y, -(w1y * w2x))
    z13 = fma(w1x, w3y, -(w1y * w3x))
    d12 = fma(w1x, w2x, w1y * w2y)
    lwx = fma(-20.0, w1x, -w3x)
    lwy = fma(-20.0, w1y, -w3y)
    lvx = h * w2y
    lvy = -h * w2x
    rwx = fma(-w1y, z12 * _R60, w2x)
    rwy = fma(w1x, z12 * _R60, w2y)
    rwz = -z13 * _R30
    rvx = -h * w3y * _R30
    rvy = h * w3x * _R30
    rvz = h * d12 * _R60
    return z12, lwx, lwy, lvx, lvy, rwx, rwy, rwz, rvx, rvy, rvz


@numba.njit(cache=True, fastmath=_FLAGS, inline="always")
def _exponent_tangent(h, w, lr, d1x, d1y, d2x, d2y, d3x, d3y):
    """Directional derivative ``dOmega`` of the exponent in the direction ``dw = (d1, d2, d3)``
    of the Magnus inputs (the product rule through :func:`_kernels._omega`'s formulas), with the
    operands ``lr`` of :func:`_operands`; called with literal unit directions, so the zero terms
    fold away at compile time."""
    w1x, w1y, w2x, w2y, w3x, w3y = w
    z12, lwx, lwy, lvx, lvy, rwx, rwy, rwz, rvx, rvy, rvz = lr
    lwz = z12
    lvz = 20.0 * h
    dz12 = fma(d1x, w2y, fma(w1x, d2y, -fma(d1y, w2x, w1y * d2x)))
    dz13 = fma(d1x, w3y, fma(w1x, d3y, -fma(d1y, w3x, w1y * d3x)))
    dd12 = fma(d1x, w2x, fma(w1x, d2x, fma(d1y, w2y, w1y * d2y)))
    dlwx = fma(-20.0, d1x, -d3x)
    dlwy = fma(-20.0, d1y, -d3y)
    dlwz = dz12
    dlvx = h * d2y
    dlvy = -h * d2x
    drwx = d2x - fma(d1y, z12, w1y * dz12) * _R60
    drwy = d2y + fma(d1x, z12, w1x * dz12) * _R60
    drwz = -dz13 * _R30
    drvx = -h * d3y * _R30
    drvy = h * d3x * _R30
    drvz = h * dd12 * _R60
    # d[l, r] = [dl, r] + [l, dr], [l, r] = (lw x rw, lw x rv - rw x lv)
    a0, a1, a2 = _cross_f(dlwx, dlwy, dlwz, rwx, rwy, rwz)
    b0, b1, b2 = _cross_f(lwx, lwy, lwz, drwx, drwy, drwz)
    c0, c1, c2 = _cross_f(dlwx, dlwy, dlwz, rvx, rvy, rvz)
    e0, e1, e2 = _cross_f(lwx, lwy, lwz, drvx, drvy, drvz)
    f0, f1, f2 = _cross_f(drwx, drwy, drwz, lvx, lvy, lvz)
    g0, g1, g2 = _cross_f(rwx, rwy, rwz, dlvx, dlvy, 0.0)
    return (
        -fma(a0 + b0, _R240, fma(d3x, _R12, d1x)),
        -fma(a1 + b1, _R240, fma(d3y, _R12, d1y)),
        -((a2 + b2) * _R240),
        -(((c0 + e0) - (f0 + g0)) * _R240),
        -(((c1 + e1) - (f1 + g1)) * _R240),
        -(((c2 + e2) - (f2 + g2)) * _R240),
    )


@numba.njit(cache=True, fastmath=_FLAGS, inline="always")
def _pose_jacobian_blocks(tw, st, aq, j):
    """``P = Ad_{g_{k-1}} J_l(Omega_k)`` of lane ``j``: ``aq[0:9] = R A`` and ``aq[9:18] =
    hat(p) R A + R Q`` (row-major), the two distinct blocks of ``[[R A, 0], [hat(p) R A + R Q,
    R A]]``, from the exponent and its coefficients ``tw[:, j]`` (as
    :func:`_kernels._jl_blocks`, fused)."""
    wx, wy, wz, vx, vy, vz = tw[0, j], tw[1, j], tw[2, j], tw[3, j], tw[4, j], tw[5, j]
    cb, cc, th2, cd, ce = tw[7, j], tw[8, j], tw[9, j], tw[10, j], tw[11, j]
    # A = (1 - c t^2) I + b W + c w w^T
    a_d = fma(-cc, th2, 1.0)
    cwx = cc * wx
    cwy = cc * wy
    cwz = cc * wz
    a00 = fma(cwx, wx, a_d)
    a11 = fma(cwy, wy, a_d)
    a22 = fma(cwz, wz, a_d)
    s01 = cwx * wy
    s02 = cwx * wz
    s12 = cwy * wz
    a01 = fma(-cb, wz, s01)
    a10 = fma(cb, wz, s01)
    a02 = fma(cb, wy, s02)
    a20 = fma(-cb, wy, s02)
    a12 = fma(-cb, wx, s12)
    a21 = fma(cb, wx, s12)
    # Q = al V + be W + c (v w^T + w v^T) - ga w w^T + de I
    wv = _dot3(wx, wy, wz, vx, vy, vz)
    al = fma(-cd, th2, 0.5)
    be = fma(2.0, cd, -cc) * wv
    ga = 2.0 * ce * wv
    de = 2.0 * wv * fma(ce, th2, -cc)
    gwx = ga * wx
    gwy = ga * wy
    gwz = ga * wz
    q00 = fma(2.0 * cwx, vx, fma(-gwx, wx, de))
    q11 = fma(2.0 * cwy, vy, fma(-gwy, wy, de))
    q22 = fma(2.0 * cwz, vz, fma(-gwz, wz, de))
    t01 = fma(cc, fma(vx, wy, wx * vy), -(gwx * wy))
    t02 = fma(cc, fma(vx, wz, wx * vz), -(gwx * wz))
    t12 = fma(cc, fma(vy, wz, wy * vz), -(gwy * wz))
    k2 = fma(al, vz, be * wz)
    k1 = fma(al, vy, be * wy)
    k0 = fma(al, vx, be * wx)
    q01 = t01 - k2
    q10 = t01 + k2
    q02 = t02 + k1
    q20 = t02 - k1
    q12 = t12 - k0
    q21 = t12 + k0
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
        ra0 = _dot3(r00, r01, r02, ac0, ac1, ac2)
        ra1 = _dot3(r10, r11, r12, ac0, ac1, ac2)
        ra2 = _dot3(r20, r21, r22, ac0, ac1, ac2)
        x0, x1, x2 = _cross_f(px, py, pz, ra0, ra1, ra2)
        aq[c, j] = ra0
        aq[3 + c, j] = ra1
        aq[6 + c, j] = ra2
        aq[9 + c, j] = fma(r02, qc2, fma(r01, qc1, fma(r00, qc0, x0)))
        aq[12 + c, j] = fma(r12, qc2, fma(r11, qc1, fma(r10, qc0, x1)))
        aq[15 + c, j] = fma(r22, qc2, fma(r21, qc1, fma(r20, qc0, x2)))


@numba.njit(cache=True, fastmath=_FLAGS, inline="always")
def _twist_column(aq, mw, j, col, tangent):
    """Column ``col`` of ``M = P dOmega/dw`` for lane ``j`` (``mw[6 r + col]``, rows ``zeta_w``
    then ``zeta_v``) from one exponent tangent ``(o, n)``: ``(R A o, (hat(p) R A + R Q) o +
    R A n)``, fused."""
    ox, oy, oz, nx, ny, nz = tangent
    mw[col, j] = _dot3(aq[0, j], aq[1, j], aq[2, j], ox, oy, oz)
    mw[6 + col, j] = _dot3(aq[3, j], aq[4, j], aq[5, j], ox, oy, oz)
    mw[12 + col, j] = _dot3(aq[6, j], aq[7, j], aq[8, j], ox, oy, oz)
    fx = _dot3(aq[9, j], aq[10, j], aq[11, j], ox, oy, oz)
    fy = _dot3(aq[12, j], aq[13, j], aq[14, j], ox, oy, oz)
    fz = _dot3(aq[15, j], aq[16, j], aq[17, j], ox, oy, oz)
    mw[18 + col, j] = fma(aq[2, j], nz, fma(aq[1, j], ny, fma(aq[0, j], nx, fx)))
    mw[24 + col, j] = fma(aq[5, j], nz, fma(aq[4, j], ny, fma(aq[3, j], nx, fy)))
    mw[30 + col, j] = fma(aq[8, j], nz, fma(aq[7, j], ny, fma(aq[6, j], nx, fz)))


@numba.njit(cache=True, fastmath=_FLAGS, inline="always")
def _tangent_lanes(
    lo, width, cx, cy, q, t, wt, length, n_segments, stride, basis, wbasis, res, jac, pts, tcp
):  # fmt: skip
    """Residuals and their Jacobian of the shapes ``lo .. lo + width - 1`` (``width`` a
    compile-time constant), lane-innermost.

    Reads coefficient columns ``cx, cy [:, lo + j]`` and targets ``q [lo + j] (8, 3)``,
    ``t [lo + j] (3,)`` with point weights ``wt [lo + j] (8,)``; writes block-local
    ``res (27, width)`` (``(p_i - q_i) wt_i``, then ``t(L) - t``), ``jac (27 * 2K, width)``
    (``d res_m / d c_c`` at row ``2K m + c``), ``pts (8, 3, width)`` and ``tcp (3, width)``.
    ``n_segments // stride`` must equal the 8 division points.
    """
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
    tw = np.empty((12, width))
    aq = np.empty((18, width))
    mw = np.empty((36, width))
    zeta = np.zeros((6 * n_par, width))
    n_div = n_segments // stride
    for j in range(width):
        st[0, j] = 1.0
        st[4, j] = 1.0
        st[8, j] = 1.0
    count = 0
    node = 0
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
        for j in range(width):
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
            _pose_jacobian_blocks(tw, st, aq, j)
        for j in range(width):
            u0, u1, u2, u3, u4, u5 = ub[0, j], ub[1, j], ub[2, j], ub[3, j], ub[4, j], ub[5, j]
            w = _kernels._moments(h, c_a2, c_a3, u0, u1, u2, u3, u4, u5)
            lr = _operands(h, w[0], w[1], w[2], w[3], w[4], w[5])
            _twist_column(aq, mw, j, 0, _exponent_tangent(h, w, lr, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0))
            _twist_column(aq, mw, j, 1, _exponent_tangent(h, w, lr, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0))
            _twist_column(aq, mw, j, 2, _exponent_tangent(h, w, lr, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0))
            _twist_column(aq, mw, j, 3, _exponent_tangent(h, w, lr, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0))
            _twist_column(aq, mw, j, 4, _exponent_tangent(h, w, lr, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0))
            _twist_column(aq, mw, j, 5, _exponent_tangent(h, w, lr, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0))
        # zeta += M dw for every parameter: dw of (axis a, mode i) is wbasis[k, :, i] on axis a
        for a in range(2):
            for i in range(n_modes):
                qz = 6 * (a * n_modes + i)
                b1 = wbasis[k, 0, i]
                b2 = wbasis[k, 1, i]
                b3 = wbasis[k, 2, i]
                for j in range(width):
                    for r in range(6):
                        row = 6 * r + a
                        zeta[qz + r, j] = fma(
                            mw[row + 4, j], b3, fma(mw[row + 2, j], b2, fma(mw[row, j], b1,
                                                                            zeta[qz + r, j]))
                        )  # fmt: skip
        count += 1
        store = count == stride
        if store:
            count = 0
        for j in range(width):
            _advance_pose(st, tw, j)
        if store:
            i = node
            node += 1
            for d in range(3):
                for j in range(width):
                    pv = st[9 + d, j]
                    pts[i, d, j] = pv
                    res[3 * i + d, j] = (pv - q[lo + j, i, d]) * wt[lo + j, i]
            # dp = zeta_w x p + zeta_v, weighted like the residual
            for c in range(n_par):
                for j in range(width):
                    zx = zeta[6 * c, j]
                    zy = zeta[6 * c + 1, j]
                    zz = zeta[6 * c + 2, j]
                    dx, dy, dz = _cross_f(zx, zy, zz, st[9, j], st[10, j], st[11, j])
                    s = wt[lo + j, i]
                    jac[(3 * i) * n_par + c, j] = (dx + zeta[6 * c + 3, j]) * s
                    jac[(3 * i + 1) * n_par + c, j] = (dy + zeta[6 * c + 4, j]) * s
                    jac[(3 * i + 2) * n_par + c, j] = (dz + zeta[6 * c + 5, j]) * s
    # the tip tangent t = R(L) e3 and dt = zeta_w x t
    for d in range(3):
        for j in range(width):
            tv = st[3 * d + 2, j]
            tcp[d, j] = tv
            res[3 * n_div + d, j] = tv - t[lo + j, d]
    for c in range(n_par):
        for j in range(width):
            zx = zeta[6 * c, j]
            zy = zeta[6 * c + 1, j]
            zz = zeta[6 * c + 2, j]
            tx, ty, tz = _cross_f(zx, zy, zz, st[2, j], st[5, j], st[8, j])
            jac[(3 * n_div) * n_par + c, j] = tx
            jac[(3 * n_div + 1) * n_par + c, j] = ty
            jac[(3 * n_div + 2) * n_par + c, j] = tz


@numba.njit(cache=True, fastmath=_FLAGS)
def _tangent_block(
    lo, cx, cy, q, t, wt, length, n_segments, stride, basis, wbasis, res, jac, pts, tcp
):  # fmt: skip
    """:func:`_tangent_lanes` on the :data:`LANES` shapes from column ``lo`` (not inlined:
    compiled once for every caller)."""
    _tangent_lanes(
        lo, LANES, cx, cy, q, t, wt, length, n_segments, stride, basis, wbasis, res, jac, pts, tcp
    )


@numba.njit(cache=True, fastmath=_FLAGS)
def _tangent_residual_jacobian(
    cx, cy, q, t, wt, length, n_segments, stride, basis, wbasis,
    out_res, out_jac, out_pts, out_tcp, out_s1, out_s2,
):  # fmt: skip
    """The 27 residuals, their Jacobian and the sums of squares of a batch in one pass.

    Parameters
    ----------
    cx, cy : ndarray, shape (K, B)
        Coefficients of ``u_x`` and ``u_y`` (structure of arrays).
    q : ndarray, shape (B, 8, 3)
        Ideal division points.
    t : ndarray, shape (B, 3)
        Ideal TCP vectors.
    wt : ndarray, shape (B, 8)
        Point weights (``1 / (L sqrt 8)`` for the objectives of docs/design.md §5).
    length : float
    n_segments, stride : int
        The grid: ``n_segments // stride = 8`` division points.
    basis, wbasis : ndarray, shape (n_segments, 3, K)
        :func:`_kernels.gauss_basis` and :func:`_kernels.magnus_basis`.
    out_res : ndarray, shape (B, 27)
    out_jac : ndarray, shape (B, 27, 2K)
    out_pts : ndarray, shape (B, 8, 3)
    out_tcp : ndarray, shape (B, 3)
    out_s1, out_s2 : ndarray, shape (B,)
        ``sum_i |p_i - q_i|^2`` and ``|t(L) - t|^2``, accumulated left to right (written).

    Full blocks of :data:`LANES` shapes read the batch in place; the tail runs as one padded
    block of copies of its last shape, so a shape's values never depend on its batch.
    """
    n_batch = cx.shape[1]
    n_modes = cx.shape[0]
    n_par = 2 * n_modes
    n_div = n_segments // stride
    n_res = 3 * n_div + 3
    res = np.empty((n_res, LANES))
    jac = np.empty((n_res * n_par, LANES))
    pts = np.empty((n_div, 3, LANES))
    tcp = np.empty((3, LANES))
    lo = 0
    while lo < n_batch:
        rem = min(LANES, n_batch - lo)
        if rem == LANES:
            _tangent_block(
                lo, cx, cy, q, t, wt, length, n_segments, stride, basis, wbasis, res, jac, pts, tcp
            )
        else:
            idx = np.empty(LANES, dtype=np.int64)
            for j in range(LANES):
                idx[j] = lo + min(j, rem - 1)
            cxp = np.empty((n_modes, LANES))
            cyp = np.empty((n_modes, LANES))
            for i in range(n_modes):
                for j in range(LANES):
                    cxp[i, j] = cx[i, idx[j]]
                    cyp[i, j] = cy[i, idx[j]]
            _tangent_block(
                0, cxp, cyp, q[idx], t[idx], wt[idx], length, n_segments, stride, basis, wbasis,
                res, jac, pts, tcp,
            )  # fmt: skip
        for j in range(rem):
            b = lo + j
            s1 = 0.0
            for i in range(n_div):
                for d in range(3):
                    pv = pts[i, d, j]
                    out_pts[b, i, d] = pv
                    dv = pv - q[b, i, d]
                    sq = dv * dv
                    s1 = sq if i == 0 and d == 0 else s1 + sq
            s2 = 0.0
            for d in range(3):
                out_tcp[b, d] = tcp[d, j]
                dv = tcp[d, j] - t[b, d]
                sq = dv * dv
                s2 = sq if d == 0 else s2 + sq
            for m in range(n_res):
                out_res[b, m] = res[m, j]
                for c in range(n_par):
                    out_jac[b, m, c] = jac[m * n_par + c, j]
            out_s1[b] = s1
            out_s2[b] = s2
        lo += LANES


# --- Levenberg-Marquardt on the protocol-3 Jacobian (identify(method="tangent")) ----------------


@numba.njit(cache=True, fastmath=_FLAGS, inline="always")
def _lm_lanes(
    lo, width, x, q, t, w, length, n_segments, stride, basis, wbasis, max_evals, jac_cost,
    ftol, xtol, out_f, out_evals, out_iters, out_conv,
):  # fmt: skip
    """:func:`_kernels._lm_block`'s Levenberg-Marquardt for the ``width`` shapes from row ``lo``
    (``width`` a compile-time constant), with the residual Jacobian of :func:`_tangent_lanes`.

    The same algorithm, stopping tests and evaluation count step for step (a Jacobian charged
    ``jac_cost``, a trial point one evaluation); each lane's arithmetic is its own, so a shape's
    result depends neither on its batch nor on the width.
    """
    n_par = x.shape[1]
    n_modes = n_par // 2
    n_div = q.shape[1]
    n_out = n_segments // stride + 1
    n_res = 3 * n_div + 3
    cx = np.empty((n_modes, width))
    cy = np.empty((n_modes, width))
    ql = np.empty((width, n_div, 3))
    tl = np.empty((width, 3))
    wl = np.empty((width, n_div))
    for j in range(width):
        for i in range(n_div):
            wl[j, i] = w[lo + j, i]
            for d in range(3):
                ql[j, i, d] = q[lo + j, i, d]
        for d in range(3):
            tl[j, d] = t[lo + j, d]
    p_ = np.empty((n_out, 3, width))
    r_ = np.empty((n_out, 9, width))
    no_d = np.empty((1, 1, width))
    res = np.empty((n_res, width))
    jac = np.empty((n_res * n_par, width))
    pts = np.empty((n_div, 3, width))
    tcp = np.empty((3, width))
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
            _tangent_lanes(
                0, width, cx, cy, ql, tl, wl, length, n_segments, stride, basis, wbasis,
                res, jac, pts, tcp,
            )  # fmt: skip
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
                solved = _kernels._cholesky_solve(a, step, n_par)
                if not solved:
                    lam[j] *= 4.0
                    if lam[j] > 1e20:
                        break
            if not solved:
                active[j] = False
                conv[j] = math.isfinite(f[j])
                continue
            snorm = 0.0
            xnorm = 0.0
            for c in range(n_par):
                snorm += step[c] * step[c]
                xnorm += xs[j, c] * xs[j, c]
            shrink = 1.0
            if snorm > _kernels._LM_MAX_STEP * _kernels._LM_MAX_STEP:
                shrink = _kernels._LM_MAX_STEP / math.sqrt(snorm)
                snorm = _kernels._LM_MAX_STEP * _kernels._LM_MAX_STEP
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
        _kernels._run_lanes(0, width, cx, cy, length, n_segments, stride, basis, p_, r_)
        _kernels._lm_residuals(width, n_par, n_div, p_, r_, no_d, no_d, ql, tl, wl, 0, res, none)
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


@numba.njit(cache=True, fastmath=_FLAGS)
def _lm_wide(
    lo, x, q, t, w, length, n_segments, stride, basis, wbasis, max_evals, jac_cost, ftol, xtol,
    out_f, out_evals, out_iters, out_conv,
):  # fmt: skip
    """:func:`_lm_lanes` on the :data:`LANES` shapes from row ``lo``."""
    _lm_lanes(
        lo, LANES, x, q, t, w, length, n_segments, stride, basis, wbasis, max_evals, jac_cost,
        ftol, xtol, out_f, out_evals, out_iters, out_conv,
    )  # fmt: skip


@numba.njit(cache=True, fastmath=_FLAGS)
def _lm_one(
    lo, x, q, t, w, length, n_segments, stride, basis, wbasis, max_evals, jac_cost, ftol, xtol,
    out_f, out_evals, out_iters, out_conv,
):  # fmt: skip
    """:func:`_lm_lanes` on the one shape of row ``lo`` (scalar code, no idle lanes)."""
    _lm_lanes(
        lo, 1, x, q, t, w, length, n_segments, stride, basis, wbasis, max_evals, jac_cost,
        ftol, xtol, out_f, out_evals, out_iters, out_conv,
    )  # fmt: skip


@numba.njit(cache=True)
def _lm_solve(
    x, q, t, w, length, n_segments, stride, basis, wbasis, max_evals, jac_cost, ftol, xtol,
    out_f, out_evals, out_iters, out_conv,
):  # fmt: skip
    """Batched Levenberg-Marquardt from the starts ``x (B, 2K)`` (overwritten by the solutions).

    Full blocks of :data:`LANES` shapes run vectorised; the remaining ``B mod LANES`` shapes run
    one by one on the scalar path (a single shape never pays for idle lanes). Both paths are the
    same lane code, so the results do not depend on the batch. ``stride = n_segments / 8``.
    """
    n_batch = x.shape[0]
    lo = 0
    while lo + LANES <= n_batch:
        _lm_wide(
            lo, x, q, t, w, length, n_segments, stride, basis, wbasis, max_evals, jac_cost,
            ftol, xtol, out_f, out_evals, out_iters, out_conv,
        )  # fmt: skip
        lo += LANES
    while lo < n_batch:
        _lm_one(
            lo, x, q, t, w, length, n_segments, stride, basis, wbasis, max_evals, jac_cost,
            ftol, xtol, out_f, out_evals, out_iters, out_conv,
        )  # fmt: skip
        lo += 1


_cache_guard.guard(globals())
