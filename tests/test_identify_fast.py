"""identify(method="tangent") and its amortised WarmStart: the protocol-3 solver."""

from __future__ import annotations

import numpy as np
import pytest

import contirob_gym as cg
from contirob_gym import scoring
from contirob_gym.datasets import load
from contirob_gym.identification import WarmStart
from contirob_gym.kinematics import _tangent, division_poses, evaluate
from contirob_gym.protocols.protocol3.costs import JACOBIAN_COST_BY_K


def test_recovers_coefficients_and_charges_the_protocol3_cost():
    rng = np.random.default_rng(0)
    c = rng.uniform(-1.0, 1.0, (5, 2, 3)) * np.array([1.0, 0.3, 0.1])
    p, t = division_poses(c, 0.2)
    res = cg.identify(p, t, K=3, length=0.2, method="tangent")
    assert np.allclose(res.coeffs, c, atol=1e-8)
    assert np.all(res.fitness < 1e-20)
    # evaluations = accepted-or-rejected steps + cost x Jacobians
    jacobians, rest = np.divmod(res.evaluations - res.iterations, JACOBIAN_COST_BY_K[3])
    assert np.all(rest == 0) and np.all(jacobians >= 1)


def test_single_shape_path_equals_the_wide_path():
    """A shape alone (scalar path) gets the bytes it gets inside a full block (wide path)."""
    shapes = load("v0", "test", "one_segment")
    n = _tangent.LANES + 3
    q, t = shapes.division_points[:n], shapes.tcp[:n]
    full = cg.identify(q, t, K=3, length=shapes.length, method="tangent")
    for i in (0, 5, n - 1):
        one = cg.identify(q[i], t[i], K=3, length=shapes.length, method="tangent")
        assert np.array_equal(one.coeffs, full.coeffs[i])
        assert one.evaluations == full.evaluations[i]


@pytest.mark.parametrize(("robot", "K"), [("one_segment", 3), ("two_segment", 5)])
def test_accuracy_on_the_bench_targets_cold_and_warm(robot, K):
    shapes = load("v0", "test", robot)
    n = 40
    q, t, opt = shapes.division_points[:n], shapes.tcp[:n], shapes.optimum(K).fitness[:n]
    warm = WarmStart.from_shapes(load("v0", "train", robot), K)
    cold = cg.identify(q, t, K=K, length=shapes.length, method="tangent")
    fast = cg.identify(q, t, K=K, length=shapes.length, method="tangent", warm_start=warm)
    for res in (cold, fast):
        assert np.all(scoring.is_success(res.fitness, opt))
    assert np.median(fast.evaluations) < np.median(cold.evaluations)


def test_warm_start_picks_the_lowest_fitness_entry():
    rng = np.random.default_rng(4)
    table = rng.uniform(-1.0, 1.0, (50, 2, 3))
    warm = WarmStart.from_coefficients(table, 0.5)
    assert warm.K == 3 and warm.evaluations == 51
    q, t = division_poses(rng.uniform(-1.0, 1.0, (7, 2, 3)), 0.5)
    mask = np.ones((7, 8), dtype=bool)
    mask[3, ::2] = False
    w = np.where(mask, 1.0 / (0.5 * np.sqrt(mask.sum(axis=1, keepdims=True))), 0.0)
    starts = warm.starts(np.where(mask[..., None], q, 0.0), t, w)
    entries = np.concatenate([np.zeros((1, 6)), table.reshape(50, 6)])
    for b in range(7):
        f = evaluate(entries, q[b], t[b], 0.5, K=3, mask=mask[b]).fitness
        assert np.array_equal(starts[b], entries[np.argmin(f)])


def test_bad_options_name_the_problem():
    p, t = division_poses(np.zeros(6))
    warm = WarmStart.from_coefficients(np.zeros((2, 6)), 1.0, K=3)
    with pytest.raises(ValueError, match="warm_start needs method='tangent'"):
        cg.identify(p, t, K=3, warm_start=warm)
    with pytest.raises(ValueError, match="built for K=3"):
        cg.identify(p, t, K=5, method="tangent", warm_start=warm)
    with pytest.raises(ValueError, match="'tangent'"):
        cg.identify(p, t, K=3, method="nope")
    with pytest.raises(ValueError, match="method='tangent' needs"):
        cg.identify(p, None, K=3, method="tangent")
