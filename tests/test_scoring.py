"""Protocol 2's scoring (:mod:`contirob_gym.scoring`): units, curves, budgets, aggregation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from contirob_gym import scoring
from contirob_gym.kinematics import division_poses
from contirob_gym.metrics import evaluate_coefficients

#: A best-so-far curve: (evaluations_at, fitness, mse1, mse2).
CURVE = [
    (1, 0.5, 0.3, 0.2),
    (4, 0.01, 0.0081, 0.0019),  # rms 0.09 L
    (12, 1e-4, 0.5e-4, 0.5e-4),  # rms 0.00707 L
    (30, 2e-5, 1.6e-5, 0.4e-5),  # rms 0.004 L: solved
    (90, 1e-9, 0.9e-9, 0.1e-9),  # rms 3e-5 L
]


# --- physical units ------------------------------------------------------------------------------


def test_rms_backbone_error_in_mm_for_hand_computed_values():
    assert scoring.rms_backbone_mm(0.001**2, 0.2) == pytest.approx(0.2, rel=1e-12)
    assert scoring.rms_backbone_mm(0.005**2, 0.2) == pytest.approx(1.0, rel=1e-12)  # solved = 1 mm
    np.testing.assert_allclose(scoring.rms_backbone_mm(np.array([0.0, 1e-4]), 0.4), [0.0, 4.0])
    assert scoring.rms_fraction(0.002**2) == pytest.approx(0.002)


def test_tip_angle_of_a_one_degree_rotation_is_one_degree():
    t = np.array([0.0, 0.0, 1.0])
    a = math.radians(1.0)
    rotated = np.array([0.0, -math.sin(a), math.cos(a)])
    assert scoring.tip_angle_deg(np.sum((t - rotated) ** 2)) == pytest.approx(1.0, rel=1e-9)
    assert scoring.tip_angle_deg(4.0) == pytest.approx(180.0)  # opposite tangents
    assert scoring.tip_angle_deg(0.0) == 0.0


def test_units_on_a_model_shape_one_mm_shift_and_one_degree_more_bending():
    """An arc bent by theta against the same arc shifted by 1 mm (RMS 1 mm exactly), and against
    the arc bent by theta + 1 degree (tip tangents 1 degree apart): L = 0.2 m."""
    L, theta = 0.2, 0.8
    c = np.array([theta, 0, 0, 0, 0, 0])
    points, tcp = division_poses(c, L)
    m1, m2 = evaluate_coefficients(c, points + np.array([0.0, 0.0, 0.001]), tcp, L, K=3)
    assert float(m2) == pytest.approx(0.0, abs=1e-24)
    assert scoring.rms_backbone_mm(float(m1), L) == pytest.approx(1.0, rel=1e-9)
    bent = c + np.array([math.radians(1.0), 0, 0, 0, 0, 0])
    _, m2 = evaluate_coefficients(bent, points, tcp, L, K=3)
    assert scoring.tip_angle_deg(float(m2)) == pytest.approx(1.0, rel=1e-6)


def test_log10_ratio_and_its_floor():
    assert scoring.log10_ratio(2e-3, 1e-3) == pytest.approx(math.log10(2))
    assert scoring.log10_ratio(1e-3, 1e-3) == 0.0
    assert scoring.log10_ratio(1e-6, 0.0) == pytest.approx(6.0)  # optimum 0: floored at 1e-12
    assert scoring.log10_ratio(0.0, 0.0) == 0.0
    assert scoring.log10_ratio(1e-13, 0.0) == 0.0  # at or below the floor = the optimum
    out = scoring.log10_ratio(np.array([1.0, np.nan]), np.array([0.1, 0.1]))
    assert out[0] == pytest.approx(1.0) and np.isnan(out[1])


def test_success_and_solved_thresholds():
    assert scoring.is_success(2e-3 + 1e-9, 1e-3)
    assert not scoring.is_success(2.0001e-3 + 1e-9, 1e-3)
    assert scoring.is_success(1e-9, 0.0) and not scoring.is_success(1.1e-9, 0.0)
    assert scoring.is_solved(0.005**2) and not scoring.is_solved(0.00501**2)
    assert not scoring.is_success(math.nan, 0.0) and not scoring.is_solved(math.nan)


# --- curves and budgets --------------------------------------------------------------------------


def test_values_at_a_budget_are_read_off_the_curve():
    assert math.isnan(scoring.fitness_at(CURVE, 0))
    assert scoring.point_at(CURVE, 0) is None
    assert scoring.fitness_at(CURVE, 1) == 0.5
    assert scoring.fitness_at(CURVE, 3) == 0.5
    assert scoring.fitness_at(CURVE, 4) == 0.01
    assert scoring.fitness_at(CURVE, 20) == 1e-4
    assert (scoring.mse1_at(CURVE, 50), scoring.mse2_at(CURVE, 50)) == (1.6e-5, 0.4e-5)
    assert scoring.fitness_at(CURVE, 1000) == 1e-9
    assert math.isnan(scoring.mse1_at([], 10)) and math.isnan(scoring.mse2_at([], 10))


def test_the_value_at_a_budget_is_the_last_point_not_the_minimum():
    """On a noisy task the curve's true fitness can rise: the method's candidate is the last."""
    noisy = [(1, 0.2, 0.1, 0.1), (5, 0.3, 0.2, 0.1)]
    assert scoring.fitness_at(noisy, 10) == 0.3


def test_run_lengths_first_point_reaching_each_target():
    assert scoring.evals_to_success(CURVE, 1e-5) == 30  # 2e-5 <= 2e-5 + 1e-9
    assert scoring.evals_to_success(CURVE, 0.0) == 90
    assert scoring.evals_to_success(CURVE, 1e-12) == 90
    assert scoring.evals_to_success(CURVE[:4], 0.0) == math.inf
    assert scoring.evals_to_solved(CURVE) == 30
    assert scoring.evals_to_rms_ladder(CURVE) == (12, 12, 30, 90, 90, 90)
    assert scoring.evals_to_rms(CURVE, 0.1) == 4
    assert scoring.evals_to_rms([], 0.1) == math.inf


def test_capped_run_lengths():
    np.testing.assert_array_equal(
        scoring.capped(np.array([10.0, 30.0, math.inf]), 20), [10.0, math.inf, math.inf]
    )
    assert scoring.capped(20.0, 20) == 20.0


def test_own_budget_trials_only_at_their_rung():
    assert scoring.reported_rungs(1000, own_budget=False) == (20, 50, 200, 1000)
    assert scoring.reported_rungs(50, own_budget=False) == (20, 50)
    assert scoring.reported_rungs(200, own_budget=True) == (200,)
    assert scoring.reported_rungs(120, own_budget=True) == ()  # not on the ladder
    assert scoring.reported_rungs(None, own_budget=False, budgeted=False) == ()
    assert scoring.reported_rungs(1000, False, False) == ()
    assert not scoring.reports_rung(20, 10, False)


def test_score_trial():
    s = scoring.score_trial(CURVE, 0.0, 50)
    assert s.at_budget == {20: (1e-4, 0.5e-4, 0.5e-4), 50: (2e-5, 1.6e-5, 0.4e-5)}
    assert (s.evals_to_success, s.evals_to_solved) == (90, 30)
    own = scoring.score_trial(CURVE, 0.0, 200, own_budget=True)
    assert list(own.at_budget) == [200]
    late = scoring.score_trial([(25, 1.0, 0.5, 0.5)], 0.0, 50)
    assert late.at_budget == {20: None, 50: (1.0, 0.5, 0.5)}  # nothing evaluated by 20
    assert scoring.score_trial(CURVE, 0.0, None, budgeted=False).at_budget == {}


# --- over targets --------------------------------------------------------------------------------


def test_per_target_combines_trials_first():
    targets = ["b", "a", "a", "a", "b", "c"]
    values = [1.0, 2.0, 4.0, 100.0, 3.0, np.nan]
    assert scoring.per_target(targets, values) == {"a": 4.0, "b": 2.0}  # c has no value
    assert scoring.per_target(targets, [1, 0, 1, 1, 0, 1], "mean") == {
        "a": pytest.approx(2 / 3), "b": 0.5, "c": 1.0,
    }  # fmt: skip
    with pytest.raises(ValueError, match="combine"):
        scoring.per_target(targets, values, "max")
    with pytest.raises(ValueError, match="shape"):
        scoring.per_target(targets, values[:3])


def test_iqm_and_bootstrap_are_scipys():
    rng = np.random.default_rng(3)
    x = rng.lognormal(size=40)
    assert scoring.iqm(x) == stats.trim_mean(x, 0.25)
    res = stats.bootstrap(
        (x,), scoring.iqm, n_resamples=scoring.N_RESAMPLES, confidence_level=scoring.CONFIDENCE,
        method="percentile", batch=scoring.BOOTSTRAP_BATCH,
        rng=np.random.default_rng(scoring.BOOTSTRAP_SEED),
    )  # fmt: skip
    lo, hi = scoring.bootstrap_ci(x)
    assert (lo, hi) == (res.confidence_interval.low, res.confidence_interval.high)
    assert lo < scoring.iqm(x) < hi
    assert scoring.bootstrap_ci(x[:2]) is None
    assert scoring.bootstrap_ci(np.full(5, 0.3)) == (0.3, 0.3)


def test_bootstrap_over_targets_is_invariant_to_copying_each_targets_trials():
    rng = np.random.default_rng(0)
    n_targets = 12
    targets = [f"t{i:02d}" for i in range(n_targets)]
    values = rng.lognormal(mean=-3, sigma=1.5, size=n_targets)
    one = scoring.summarise_over_targets(targets, values, ci=True)
    copies = scoring.summarise_over_targets(
        [t for t in targets for _ in range(5)], np.repeat(values, 5), ci=True
    )
    assert one.ci is not None and copies == one  # identical median, IQM and interval
    assert copies.n_targets == n_targets
    # copies resampled as if independent would narrow the interval: what the rule prevents
    naive = scoring.bootstrap_ci(np.repeat(values, 5))
    assert naive[1] - naive[0] < one.ci[1] - one.ci[0]


def test_over_targets_with_infinite_run_lengths_and_no_targets():
    s = scoring.over_targets({"a": 10.0, "b": math.inf, "c": math.inf})
    assert s.median == math.inf and s.iqm is None and s.n_targets == 3
    assert scoring.over_targets([]) == scoring.TargetSummary(0, None, None, None, None)


def test_score_entry_combines_each_targets_trials_then_targets():
    # target a: trials 1e-3 (success vs optimum 1e-3), 5e-3 (no); target b: one trial, failed
    targets = ["a", "a", "b"]
    s = scoring.score_entry(
        targets, [1e-3, 1e-3, 2e-3], [1e-3, 5e-3, np.nan], [1e-3, 4e-3, np.nan],
        [0.0, 1e-3, np.nan], 0.2, evals_success=[10, math.inf, math.inf],
        evals_solved=[5, 40, math.inf], rung=20, ci=False,
    )  # fmt: skip
    assert (s.trials, s.targets) == (3, 2)
    assert s.fitness.n_targets == 1 and s.fitness.median == pytest.approx(3e-3)
    assert s.success == pytest.approx((0.5 + 0.0) / 2)  # the failed target counts as 0
    assert s.solved == 0.0  # rms sqrt(1e-3) = 3 % L
    assert s.log_ratio.median == pytest.approx(np.median([0.0, math.log10(5)]))
    assert s.evals_to_success == math.inf  # a: median(10, inf) = inf; b: inf
    assert s.evals_to_solved == math.inf  # a: median(5, inf (40 > 20)); b: inf
    assert s.rms_mm == pytest.approx(np.median([200 * math.sqrt(1e-3), 200 * math.sqrt(4e-3)]))


def test_runtime_ecdf_weighs_targets_equally():
    targets = ["a", "a", "b"]
    rl = np.array([
        [1, 5, math.inf],
        [3, math.inf, math.inf],
        [2, 2, 2],
    ])  # fmt: skip
    e = np.array([0, 1, 2, 5, 1000])
    got = scoring.runtime_ecdf(targets, rl, e)
    # a: per trial fractions averaged; b: its one trial
    a = np.array([0, 1 / 6, 1 / 6, 1 / 2, 1 / 2])
    b = np.array([0, 0, 1, 1, 1])
    np.testing.assert_allclose(got, (a + b) / 2)
    assert np.all(np.diff(got) >= 0)
    copies = scoring.runtime_ecdf(targets + ["b"] * 4, np.vstack([rl] + [rl[2:]] * 4), e)
    np.testing.assert_allclose(copies, got)
    with pytest.raises(ValueError, match="shape"):
        scoring.runtime_ecdf(targets, rl[:2], e)


def test_protocol_constants():
    assert scoring.BUDGETS == (20, 50, 200, 1000)
    assert scoring.RMS_TARGETS == (0.02, 0.01, 0.005, 0.002, 0.001, 0.0005)
    assert scoring.SOLVED in scoring.RMS_TARGETS
    assert scoring.HEADLINE_BUDGET in scoring.BUDGETS
    assert (scoring.SUCCESS_FACTOR, scoring.SUCCESS_ATOL) == (2.0, 1e-9)


def test_protocol_1_tables_use_the_frozen_v1_bootstrap():
    """Protocol 1's CI is scoring's bootstrap with the published constants, unchanged."""
    from contirob_gym.leaderboard import tables

    x = np.random.default_rng(1).lognormal(size=30)
    res = stats.bootstrap(
        (x,), lambda s, axis=-1: stats.trim_mean(s, 0.25, axis=axis), n_resamples=10_000,
        confidence_level=0.95, method="percentile", batch=1000, rng=np.random.default_rng(0),
    )  # fmt: skip
    assert tables.iqm_ci(x) == (res.confidence_interval.low, res.confidence_interval.high)
    assert (tables.N_RESAMPLES, tables.BOOTSTRAP_SEED, tables.CONFIDENCE) == (10_000, 0, 0.95)
