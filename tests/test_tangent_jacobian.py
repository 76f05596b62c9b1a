"""The protocol-3 Jacobian kernel (kinematics.evaluate_tangent): held to the published analytic
Jacobian, to central differences and to torch autograd; its residuals equal evaluate's bit for bit,
its values do not depend on the batch or on the lane width."""

from __future__ import annotations

import numba
import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import contirob_gym.kinematics.torch as ktorch
from contirob_gym.kinematics import (
    N_RESIDUALS,
    _kernels,
    _tangent,
    division_poses,
    evaluate,
    evaluate_tangent,
)
from contirob_gym.protocols.protocol3 import costs

TWO_PI = 2.0 * np.pi


def _targets(rng: np.random.Generator, n: int, K: int, length: float):
    return division_poses(rng.uniform(-TWO_PI, TWO_PI, (n, 2, K)), length)


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(a - b).max() / np.abs(b).max())


@pytest.mark.parametrize("K", [1, 2, 3, 5, 7])
@pytest.mark.parametrize("n", [1, 5, 33, 70])
def test_matches_published_jacobian_and_residuals_bit_for_bit(K, n):
    rng = np.random.default_rng([K, n])
    c = rng.uniform(-TWO_PI, TWO_PI, (n, 2, K))
    q, t = _targets(rng, n, K, 0.3)
    new = evaluate_tangent(c, q, t, 0.3)
    old = evaluate(c, q, t, 0.3, jacobian=True)
    for name in ("residuals", "points", "tcp", "mse1", "mse2"):
        assert np.array_equal(getattr(new, name), getattr(old, name)), name
    assert new.jacobian.shape == (n, N_RESIDUALS, 2 * K)
    assert _rel(new.jacobian, old.jacobian) <= 1e-10  # measured about 5e-16


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    K=st.integers(1, 7),
    seed=st.integers(0, 2**32 - 1),
    scale=st.floats(0.01, TWO_PI),
    length=st.floats(0.05, 3.0),
    n_segments=st.sampled_from([8, 48, 64, 50]),
)
def test_central_differences_hypothesis(K, seed, scale, length, n_segments):
    rng = np.random.default_rng(seed)
    c = rng.uniform(-scale, scale, 2 * K)
    q, t = _targets(rng, 1, K, length)
    jac = evaluate_tangent(c, q[0], t[0], length, n_segments, K=K).jacobian
    h = 1e-3
    cols = []
    for j in range(2 * K):
        e = np.zeros(2 * K)
        e[j] = h

        def r(x):
            return evaluate(x, q[0], t[0], length, n_segments, K=K).residuals

        cols.append((-r(c + 2 * e) + 8 * r(c + e) - 8 * r(c - e) + r(c - 2 * e)) / (12 * h))
    fd = np.stack(cols, axis=-1)
    assert np.abs(jac - fd).max() <= 1e-8 * max(np.abs(jac).max(), 1.0)


@pytest.mark.parametrize("K", [3, 5])
def test_torch_autograd(K):
    rng = np.random.default_rng([K, 7])
    length = 0.4
    q = rng.normal(size=(8, 3)) * length
    t = rng.normal(size=3)
    tq, tt = torch.tensor(q), torch.tensor(t)
    for c in rng.uniform(-TWO_PI, TWO_PI, (3, 2 * K)):
        jac = evaluate_tangent(c, q, t, length, K=K).jacobian

        def f(x):
            return ktorch.residuals(x, tq, tt, length, 48, K=K)

        ref = torch.autograd.functional.jacobian(f, torch.tensor(c)).numpy()
        assert _rel(jac, ref) <= 1e-11


def test_batch_and_broadcast_independence():
    rng = np.random.default_rng(3)
    c = rng.uniform(-TWO_PI, TWO_PI, (45, 2, 3))
    q, t = _targets(rng, 45, 3, 1.0)
    full = evaluate_tangent(c, q, t)
    for i in (0, 17, 44):
        one = evaluate_tangent(c[i], q[i], t[i])
        assert np.array_equal(one.jacobian, full.jacobian[i])
        assert np.array_equal(one.residuals, full.residuals[i])
    # one coefficient vector against many shapes broadcasts
    many = evaluate_tangent(c[0], q, t)
    assert many.jacobian.shape == (45, N_RESIDUALS, 6)
    assert np.array_equal(many.jacobian[5], evaluate_tangent(c[0], q[5], t[5]).jacobian)


@pytest.mark.parametrize(
    "width",
    # each width compiles the kernel afresh (~15 s); one other width stays in the default run
    [pytest.param(1, marks=pytest.mark.slow), pytest.param(4, marks=pytest.mark.slow), 16],
)
def test_lane_width_changes_no_value(width):
    """Every lane runs the same arithmetic: other widths give the LANES-wide kernel's bytes."""

    @numba.njit(fastmath=_kernels._FLAGS)
    def run(cx, cy, q, t, wt, length, n, stride, basis, wbasis, res, jac, pts, tcp):
        _tangent._tangent_lanes(
            0, width, cx, cy, q, t, wt, length, n, stride, basis, wbasis, res, jac, pts, tcp
        )

    rng = np.random.default_rng(width)
    K = 3
    c = rng.uniform(-TWO_PI, TWO_PI, (width, 2, K))
    q, t = _targets(rng, width, K, 1.0)
    q, t = np.ascontiguousarray(q), np.ascontiguousarray(t)
    wt = np.full((width, 8), 1.0 / np.sqrt(8.0))
    res, jac = np.empty((27, width)), np.empty((27 * 2 * K, width))
    pts, tcp = np.empty((8, 3, width)), np.empty((3, width))
    run(
        np.ascontiguousarray(c[:, 0].T), np.ascontiguousarray(c[:, 1].T), q, t, wt, 1.0, 48, 6,
        _kernels.gauss_basis(48, K), _kernels.magnus_basis(48, K), res, jac, pts, tcp,
    )  # fmt: skip
    ref = evaluate_tangent(c, q, t)
    assert np.array_equal(jac.T.reshape(width, 27, 2 * K), ref.jacobian)
    assert np.array_equal(res.T, ref.residuals)


def test_lane_width_by_instruction_set():
    assert _tangent.LANES in (16, 32)
    assert _tangent.LANES == _tangent._lane_width()


def test_frozen_costs():
    assert set(costs.JACOBIAN_COST_BY_K) == {3, 5}
    for K, cost in costs.JACOBIAN_COST_BY_K.items():
        measured = max(m[K] for m in costs.MEASURED.values())
        assert cost == int(np.ceil(measured)), (K, cost, measured)
        assert costs.jacobian_cost(K) == cost
    with pytest.raises(KeyError, match="K=4"):
        costs.jacobian_cost(4)


def test_bad_inputs_name_the_problem():
    with pytest.raises(ValueError, match="ideal_points"):
        evaluate_tangent(np.zeros(6), np.zeros((7, 3)), np.zeros(3))
    with pytest.raises(ValueError, match="length"):
        evaluate_tangent(np.zeros(6), np.zeros((8, 3)), np.zeros(3), -1.0)
