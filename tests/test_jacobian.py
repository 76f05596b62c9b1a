"""Analytic Jacobian of the model: finite differences, torch autograd, closed forms, batching."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from numpy.polynomial import chebyshev as cheb

import contirob_gym.kinematics.torch as ktorch
from contirob_gym.kinematics import (
    N_RESIDUALS,
    division_poses,
    division_poses_jacobian,
    evaluate,
    forward_kinematics,
)

TWO_PI = 2.0 * np.pi
#: Largest relative error (to the Jacobian's max abs entry) accepted against finite differences;
#: fourth-order central differences with h = 1e-3 measure about 5e-12.
FD_RTOL = 1e-9
FD_STEP = 1e-3


def sample_coeffs(rng: np.random.Generator, n: int, K: int, box: str) -> np.ndarray:
    """``n`` flat coefficient vectors: the task box ``|c| <= 2 pi`` or a physical box."""
    if box == "task":
        return rng.uniform(-TWO_PI, TWO_PI, (n, 2 * K))
    limits = np.tile(2.0 / (np.arange(K) + 1.0) ** 2, 2)
    return rng.uniform(-1.0, 1.0, (n, 2 * K)) * limits


def central_difference(f, c: np.ndarray, h: float = FD_STEP) -> np.ndarray:
    """Fourth-order central differences of ``f (B, 2K) -> (B, m)``, shape ``(B, m, 2K)``."""
    cols = []
    for q in range(c.shape[-1]):
        e = np.zeros(c.shape[-1])
        e[q] = h
        cols.append((-f(c + 2 * e) + 8.0 * f(c + e) - 8.0 * f(c - e) + f(c - 2 * e)) / (12.0 * h))
    return np.stack(cols, axis=-1)


def rel_error(jac: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Per-shape max abs difference relative to the shape's largest Jacobian entry."""
    axes = tuple(range(1, jac.ndim))
    return np.abs(jac - ref).max(axis=axes) / np.abs(jac).max(axis=axes)


def stacked(points: np.ndarray, tcp: np.ndarray) -> np.ndarray:
    """``(B, 8, 3)`` points and ``(B, 3)`` tcp as one ``(B, 27)`` row (Jacobians likewise)."""
    return np.concatenate([points.reshape(points.shape[0], -1, *points.shape[3:]), tcp], axis=1)


# ---------------------------------------------------------------- finite differences

CASES = pytest.mark.parametrize(
    ("K", "length", "n_segments"),
    [(K, L, n) for K in (1, 3, 5) for L in (0.2, 1.3) for n in (48, 64)],
)


@CASES
@pytest.mark.parametrize("box", ["task", "physical"])
def test_division_poses_jacobian_matches_finite_differences(K, length, n_segments, box):
    rng = np.random.default_rng([K, int(10 * length), n_segments, box == "task"])
    c = sample_coeffs(rng, 8, K, box)
    points, tcp, d_points, d_tcp = division_poses_jacobian(c, length, 8, n_segments, K=K)
    assert points.shape == (8, 8, 3) and tcp.shape == (8, 3)
    assert d_points.shape == (8, 8, 3, 2 * K) and d_tcp.shape == (8, 3, 2 * K)

    def f(x):
        return stacked(*division_poses(x, length, 8, n_segments, K=K))

    err = rel_error(stacked(d_points, d_tcp), central_difference(f, c))
    assert err.max() <= FD_RTOL, err


@CASES
def test_evaluate_jacobian_matches_finite_differences(K, length, n_segments):
    rng = np.random.default_rng([K, int(10 * length), n_segments, 7])
    c = sample_coeffs(rng, 6, K, "task")
    q = rng.normal(size=(6, 8, 3)) * length
    t = rng.normal(size=(6, 3))
    ev = evaluate(c, q, t, length, n_segments, K=K, jacobian=True)
    assert ev.jacobian.shape == (6, N_RESIDUALS, 2 * K)

    def f(x):
        return evaluate(x, q, t, length, n_segments, K=K).residuals

    err = rel_error(ev.jacobian, central_difference(f, c))
    assert err.max() <= FD_RTOL, err
    # the residuals and objectives that come with the Jacobian are the plain evaluation's
    plain = evaluate(c, q, t, length, n_segments, K=K)
    np.testing.assert_array_equal(ev.residuals, plain.residuals)
    np.testing.assert_array_equal(ev.mse1, plain.mse1)
    np.testing.assert_array_equal(ev.mse2, plain.mse2)


def test_evaluate_jacobian_broadcasts_targets_and_coefficients():
    rng = np.random.default_rng(5)
    c = sample_coeffs(rng, 4, 3, "task")
    q = rng.normal(size=(8, 3))
    t = rng.normal(size=3)
    ev = evaluate(c, q, t, 0.5, K=3, jacobian=True)
    _, _, d_points, d_tcp = division_poses_jacobian(c, 0.5, K=3)
    # dr/dc = (dp / (L sqrt 8), dt): the residual scale is applied as one multiplication
    expected = stacked(d_points * (1.0 / (0.5 * np.sqrt(8.0))), d_tcp)
    np.testing.assert_array_equal(ev.jacobian, expected)
    # the Jacobian of the residuals does not depend on the target
    ev2 = evaluate(c, q + 1.0, -t, 0.5, K=3, jacobian=True)
    np.testing.assert_array_equal(ev.jacobian, ev2.jacobian)
    # one coefficient vector against a (2, 4) batch of targets
    qs = rng.normal(size=(2, 4, 8, 3))
    ts = rng.normal(size=(2, 4, 3))
    many = evaluate(c[1], qs, ts, 0.5, K=3, jacobian=True)
    assert many.jacobian.shape == (2, 4, N_RESIDUALS, 6) and many.residuals.shape == (2, 4, 27)
    for index in np.ndindex(2, 4):
        np.testing.assert_array_equal(many.jacobian[index], ev.jacobian[1])
        one = evaluate(c[1], qs[index], ts[index], 0.5, K=3)
        np.testing.assert_array_equal(many.residuals[index], one.residuals)


def _numpy_evaluation(c, q, t, length, n_segments, K):
    """``evaluate(..., jacobian=True)`` assembled with numpy from the kernel-level functions:
    the reference the fused compiled pass is held to, bit for bit."""
    points, tcp, d_points, d_tcp = division_poses_jacobian(c, length, n_segments=n_segments, K=K)
    d = (points - q).reshape(len(c), 24)
    d_t = tcp - t
    scale = 1.0 / (length * np.sqrt(8))
    s1 = np.zeros(len(c))
    for m in range(24):
        s1 = d[:, 0] * d[:, 0] if m == 0 else s1 + d[:, m] * d[:, m]
    s2 = (d_t[:, 0] * d_t[:, 0] + d_t[:, 1] * d_t[:, 1]) + d_t[:, 2] * d_t[:, 2]
    return {
        "residuals": np.concatenate([d * scale, d_t], axis=1),
        "jacobian": stacked(d_points * scale, d_tcp),
        "points": points,
        "tcp": tcp,
        "mse1": s1 / (8 * length * length),
        "mse2": s2,
    }


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    size=st.sampled_from([1, 3, 16, 17, 33, 50]),
    K=st.sampled_from([1, 2, 3, 5]),
    length=st.sampled_from([0.3, 1.0, 1.7]),
    n_segments=st.sampled_from([48, 64, 50]),
    seed=st.integers(0, 2**32 - 1),
)
def test_fused_evaluate_jacobian_is_the_numpy_assembly_bit_for_bit(
    size, K, length, n_segments, seed
):
    # evaluate(jacobian=True) runs one compiled pass (kinematics._kernels.residual_jacobian); every
    # output must equal the numpy assembly from division_poses_jacobian, whatever the batch size
    # (full blocks of 16 and a padded tail)
    rng = np.random.default_rng(seed)
    c = sample_coeffs(rng, size, K, "task")
    q, t = division_poses(sample_coeffs(rng, size, K, "physical"), length, K=K)
    q = q + rng.normal(scale=0.01, size=q.shape)
    ev = evaluate(c, q, t, length, n_segments, K=K, jacobian=True)
    ref = _numpy_evaluation(c, q, t, length, n_segments, K)
    for name, expected in ref.items():
        got = getattr(ev, name)
        assert got.shape == expected.shape, name
        assert np.array_equal(got, expected), name
    # the residuals and objectives are those of the forward evaluation
    fwd = evaluate(c, q, t, length, n_segments, K=K)
    for name in ("residuals", "points", "tcp", "mse1", "mse2"):
        assert np.array_equal(getattr(ev, name), getattr(fwd, name)), name


def test_fused_evaluate_jacobian_keeps_batch_shapes_and_scalars():
    rng = np.random.default_rng(11)
    c = sample_coeffs(rng, 6, 3, "task").reshape(2, 3, 6)
    q, t = division_poses(sample_coeffs(rng, 6, 3, "physical").reshape(2, 3, 6), K=3)
    grid = evaluate(c, q, t, K=3, jacobian=True)
    flat = evaluate(c.reshape(6, 6), q.reshape(6, 8, 3), t.reshape(6, 3), K=3, jacobian=True)
    assert grid.jacobian.shape == (2, 3, 27, 6) and grid.mse1.shape == (2, 3)
    assert np.array_equal(grid.jacobian.reshape(6, 27, 6), flat.jacobian)
    one = evaluate(c[0, 0], q[0, 0], t[0, 0], K=3, jacobian=True)
    fwd = evaluate(c[0, 0], q[0, 0], t[0, 0], K=3)
    assert one.jacobian.shape == (27, 6) and np.ndim(one.mse1) == 0
    assert type(one.mse1) is type(fwd.mse1) and type(one.mse2) is type(fwd.mse2)
    assert np.array_equal(one.jacobian, flat.jacobian[0]) and one.mse1 == fwd.mse1


def test_bare_kernels_are_the_evaluation_without_python():
    from contirob_gym.kinematics import bare_kernels

    rng = np.random.default_rng(2)
    c = sample_coeffs(rng, 20, 3, "task").reshape(20, 2, 3)
    q, t = division_poses(sample_coeffs(rng, 20, 3, "physical"), K=3)
    calls = bare_kernels(c, q, t, 0.7)
    ev = evaluate(c, q, t, 0.7, jacobian=True)
    res, jac, points, tcp, s1, s2 = calls["jacobian"]()
    assert np.array_equal(res, ev.residuals) and np.array_equal(jac, ev.jacobian)
    assert np.array_equal(s2, ev.mse2) and np.array_equal(points, ev.points)
    assert np.array_equal(tcp, ev.tcp) and np.array_equal(s1 / (8 * 0.7 * 0.7), ev.mse1)
    positions, rotations = calls["forward"]()
    assert np.array_equal(positions[:, 1:], ev.points)
    assert np.array_equal(rotations[:, -1, :, 2], ev.tcp)
    with pytest.raises(ValueError, match="one batch"):
        bare_kernels(c, q[:3], t[:3])


# ---------------------------------------------------------------- torch autograd


@CASES
def test_jacobian_matches_torch_autograd(K, length, n_segments):
    rng = np.random.default_rng([K, int(10 * length), n_segments, 11])
    q = rng.normal(size=(8, 3)) * length
    t = rng.normal(size=3)
    tq, tt = torch.tensor(q), torch.tensor(t)
    for c in sample_coeffs(rng, 2, K, "task"):
        ev = evaluate(c, q, t, length, n_segments, K=K, jacobian=True)

        def f(x):
            return ktorch.residuals(x, tq, tt, length, n_segments, K=K)

        jac_torch = torch.autograd.functional.jacobian(f, torch.tensor(c)).numpy()
        assert jac_torch.shape == (N_RESIDUALS, 2 * K)
        err = np.abs(ev.jacobian - jac_torch).max() / np.abs(ev.jacobian).max()
        assert err <= 1e-11, err  # measured about 1e-15


# ---------------------------------------------------------------- bit-identity and batches


@pytest.mark.parametrize("n_segments", [48, 64, 50])
@pytest.mark.parametrize("K", [1, 3, 5])
def test_points_and_tcp_are_those_of_division_poses(K, n_segments):
    rng = np.random.default_rng([K, n_segments])
    c = sample_coeffs(rng, 37, K, "task")
    points, tcp, _, _ = division_poses_jacobian(c, 0.7, 8, n_segments, K=K)
    ref_points, ref_tcp = division_poses(c, 0.7, 8, n_segments, K=K)
    assert np.array_equal(points, ref_points)
    assert np.array_equal(tcp, ref_tcp)
    ev = evaluate(c, ref_points, ref_tcp, 0.7, n_segments, K=K, jacobian=True)
    assert np.array_equal(ev.points, ref_points) and np.array_equal(ev.tcp, ref_tcp)
    assert np.all(ev.residuals == 0.0) and np.all(ev.mse1 == 0.0) and np.all(ev.mse2 == 0.0)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    size=st.sampled_from([1, 5, 16, 17, 40]),
    position=st.integers(0, 39),
    K=st.sampled_from([1, 3, 5]),
    seed=st.integers(0, 2**32 - 1),
)
def test_jacobian_does_not_depend_on_the_batch(size, position, K, seed):
    rng = np.random.default_rng(seed)
    position = position % size
    batch = sample_coeffs(rng, size, K, "task")
    shape = batch[position].copy()
    alone = division_poses_jacobian(shape[None], 0.4, K=K)
    together = division_poses_jacobian(batch, 0.4, K=K)
    for a, b in zip(alone, together, strict=True):
        assert np.array_equal(a[0], b[position])
    ref_points, ref_tcp = division_poses(batch, 0.4, K=K)
    assert np.array_equal(together[0], ref_points)
    assert np.array_equal(together[1], ref_tcp)


def test_leading_batch_shape_and_layouts():
    rng = np.random.default_rng(3)
    c = sample_coeffs(rng, 6, 3, "task")
    flat = division_poses_jacobian(c, 0.3, K=3)
    grid = division_poses_jacobian(c.reshape(2, 3, 2, 3), 0.3)
    assert grid[0].shape == (2, 3, 8, 3) and grid[1].shape == (2, 3, 3)
    assert grid[2].shape == (2, 3, 8, 3, 6) and grid[3].shape == (2, 3, 3, 6)
    for a, b in zip(flat, grid, strict=True):
        assert np.array_equal(a, b.reshape(a.shape))
    single = division_poses_jacobian(c[0], 0.3, K=3)
    assert single[2].shape == (8, 3, 6) and single[3].shape == (3, 6)
    assert np.array_equal(single[2], flat[2][0])


# ---------------------------------------------------------------- closed forms


def test_bend_directions_of_forward_kinematics():
    """The signs the closed forms below rely on (right-hand rule: e3' = u x e3)."""
    x_bend = forward_kinematics([0.5, 0, 0, 0, 0, 0], 1.0).positions[-1]
    y_bend = forward_kinematics([0, 0, 0, 0.5, 0, 0], 1.0).positions[-1]
    assert x_bend[0] == pytest.approx(0.0, abs=1e-15) and x_bend[1] < 0.0  # toward -y
    assert y_bend[1] == pytest.approx(0.0, abs=1e-15) and y_bend[0] > 0.0  # toward +x


def planar_arc_derivative(theta: float, s: np.ndarray, length: float):
    """``d/d theta`` of the arc ``(lateral, axial) = (s/phi (1 - cos phi), s/phi sin phi)``,
    ``phi = theta s / L``, and of the tangent angle's ``(sin phi, cos phi)``, by hand:
    ``d phi / d theta = s / L``, ``d/dphi [(1 - cos phi)/phi] = (phi sin phi - 1 + cos phi)/phi^2``,
    ``d/dphi [sin phi / phi] = (phi cos phi - sin phi) / phi^2``."""
    phi = theta * s / length
    lateral = length * (phi * np.sin(phi) - 1.0 + np.cos(phi)) / theta**2
    axial = length * (phi * np.cos(phi) - np.sin(phi)) / theta**2
    return lateral, axial, np.cos(theta), -np.sin(theta)


@pytest.mark.parametrize("theta", [0.4, -1.7, 3.0, 5.9])
@pytest.mark.parametrize("length", [1.0, 0.35])
def test_constant_curvature_about_x_closed_form(theta, length):
    """c_x = (theta, 0, 0): p(s) = (0, -(1 - cos phi) s/phi, s sin(phi)/phi), t = (0, -sin, cos)."""
    K = 3
    c = np.zeros(2 * K)
    c[0] = theta
    points, tcp, d_points, d_tcp = division_poses_jacobian(c, length, K=K)
    s = length * np.arange(1, 9) / 8.0
    phi = theta * s / length
    np.testing.assert_allclose(
        points, np.stack([0 * s, -(1 - np.cos(phi)) * s / phi, np.sin(phi) * s / phi], -1),
        atol=1e-13 * length,
    )  # fmt: skip
    lateral, axial, dsin, dcos = planar_arc_derivative(theta, s, length)
    expected = np.stack([np.zeros_like(s), -lateral, axial], -1)
    np.testing.assert_allclose(d_points[:, :, 0], expected, rtol=0, atol=1e-9 * length)
    # tip, written out: d/dtheta of (0, -(1 - cos) L / theta, L sin / theta)
    tip_y = -length * (theta * np.sin(theta) - 1.0 + np.cos(theta)) / theta**2
    tip_z = length * (theta * np.cos(theta) - np.sin(theta)) / theta**2
    np.testing.assert_allclose(d_points[-1, :, 0], [0.0, tip_y, tip_z], atol=1e-9 * length)
    np.testing.assert_allclose(tcp, [0.0, -np.sin(theta), np.cos(theta)], atol=1e-13)
    np.testing.assert_allclose(d_tcp[:, 0], [0.0, -dsin, dcos], atol=1e-9)


@pytest.mark.parametrize("theta", [0.7, -2.4, 4.5])
@pytest.mark.parametrize("length", [0.25, 1.6])
def test_constant_curvature_about_y_closed_form(theta, length):
    """c_y = (theta, 0, 0) bends toward +x: p(L) = (L (1 - cos) / theta, 0, L sin / theta)."""
    K = 3
    c = np.zeros(2 * K)
    c[K] = theta
    tip = forward_kinematics(c, length, K=K).positions[-1]
    np.testing.assert_allclose(
        tip, [length * (1 - np.cos(theta)) / theta, 0.0, length * np.sin(theta) / theta],
        atol=1e-13 * length,
    )  # fmt: skip
    _, tcp, d_points, d_tcp = division_poses_jacobian(c, length, K=K)
    np.testing.assert_allclose(tcp, [np.sin(theta), 0.0, np.cos(theta)], atol=1e-13)
    s = length * np.arange(1, 9) / 8.0
    lateral, axial, dsin, dcos = planar_arc_derivative(theta, s, length)
    expected = np.stack([lateral, np.zeros_like(s), axial], -1)
    np.testing.assert_allclose(d_points[:, :, K], expected, rtol=0, atol=1e-9 * length)
    tip_x = length * (theta * np.sin(theta) - 1.0 + np.cos(theta)) / theta**2
    tip_z = length * (theta * np.cos(theta) - np.sin(theta)) / theta**2
    np.testing.assert_allclose(d_points[-1, :, K], [tip_x, 0.0, tip_z], atol=1e-9 * length)
    np.testing.assert_allclose(d_tcp[:, K], [dsin, 0.0, dcos], atol=1e-9)


@pytest.mark.parametrize("K", [1, 3, 5])
@pytest.mark.parametrize("length", [0.2, 1.3])
@pytest.mark.parametrize("n_segments", [8, 48, 64])
def test_straight_rod_jacobian_closed_form(K, length, n_segments):
    """At c = 0 the tangent angle is linear in c: phi_a(s) = (1/L) sum_i c_ai int_0^s T_i, so

    dp_y(s)/dc_xi = -int_0^s dphi/dc_xi = -(L/4) I2_i(2s/L - 1), dp_x(s)/dc_yi = +(L/4) I2_i,
    with I2_i the double integral of T_i from -1, and dt_y/dc_xi = -(1/2) int_{-1}^{1} T_i,
    dt_x/dc_yi = +(1/2) int T_i; the axial and the other lateral components vanish. For i = 0:
    dp(s)/dc_x0 = (0, -s^2 / (2L), 0) and dt/dc_x0 = (0, -1, 0)."""
    _, _, d_points, d_tcp = division_poses_jacobian(np.zeros(2 * K), length, 8, n_segments, K=K)
    s = length * np.arange(1, 9) / 8.0
    np.testing.assert_allclose(
        d_points[:, :, 0], np.stack([0 * s, -(s**2) / (2 * length), 0 * s], -1),
        rtol=0, atol=1e-14 * length,
    )  # fmt: skip
    np.testing.assert_allclose(d_tcp[:, 0], [0.0, -1.0, 0.0], atol=1e-14)
    expected = np.zeros((8, 3, 2 * K))
    expected_t = np.zeros((3, 2 * K))
    x = 2.0 * s / length - 1.0
    for i in range(K):
        e = np.zeros(i + 1)
        e[i] = 1.0
        i2 = cheb.chebval(x, cheb.chebint(e, 2, lbnd=-1))
        i1 = cheb.chebval(1.0, cheb.chebint(e, 1, lbnd=-1))
        expected[:, 1, i] = -length / 4.0 * i2
        expected[:, 0, K + i] = length / 4.0 * i2
        expected_t[1, i] = -0.5 * i1
        expected_t[0, K + i] = 0.5 * i1
    if K >= 2:  # e.g. T_1 = x: dp_y(L)/dc_x1 = L/2 - L/3 = L/6
        assert expected[-1, 1, 1] == pytest.approx(length / 6.0)
    np.testing.assert_allclose(d_points, expected, rtol=0, atol=1e-14 * length)
    np.testing.assert_allclose(d_tcp, expected_t, rtol=0, atol=1e-14)


# ---------------------------------------------------------------- bad inputs


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"coeffs": [np.nan, 0, 0, 0, 0, 0]}, "coeffs"),
        ({"coeffs": [0, 0, np.inf, 0, 0, 0]}, "coeffs"),
        ({"coeffs": np.zeros(5)}, "coeffs"),
        ({"coeffs": np.zeros((2, 4)), "K": 3}, "coeffs"),
        ({"coeffs": 0.0}, "coeffs"),
        ({"length": 0.0}, "length"),
        ({"length": -1.0}, "length"),
        ({"length": np.nan}, "length"),
        ({"n": 0}, "n"),
        ({"n_segments": 0}, "n_segments"),
        ({"K": 0}, "K"),
    ],
)
def test_division_poses_jacobian_rejects_bad_inputs(kwargs, match):
    args = {"coeffs": np.zeros(6), "length": 1.0, "n": 8, "n_segments": 48, "K": None} | kwargs
    with pytest.raises(ValueError, match=f"^{match} must"):
        division_poses_jacobian(**args)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"coeffs": [np.nan, 0, 0, 0, 0, 0]}, "coeffs"),
        ({"coeffs": np.zeros(7)}, "coeffs"),
        ({"ideal_points": np.zeros((8, 2))}, "ideal_points"),
        ({"ideal_points": np.full((8, 3), np.nan)}, "ideal_points"),
        ({"ideal_tcp": np.zeros(4)}, "ideal_tcp"),
        ({"ideal_tcp": [0.0, np.nan, 1.0]}, "ideal_tcp"),
        ({"length": 0.0}, "length"),
        ({"length": -1.0}, "length"),
        ({"n_segments": 0}, "n_segments"),
    ],
)
def test_evaluate_with_jacobian_rejects_bad_inputs(kwargs, match):
    args = {
        "coeffs": np.zeros(6),
        "ideal_points": np.zeros((8, 3)),
        "ideal_tcp": [0.0, 0.0, 1.0],
        "length": 1.0,
        "n_segments": 48,
    } | kwargs
    with pytest.raises(ValueError, match=f"^{match} must"):
        evaluate(**args, K=3, jacobian=True)
