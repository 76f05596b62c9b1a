"""Protocol 3's scoring rules, reading optima and ranking (issue 22, items 4, 6 and 7).

Closed-form cases of the optimisation ratio, success and solved rules; the noisy task scored two
ways (a good optimiser reaches the reading's in-box optimum while its estimation is scored on the
truth); the synthetic task off the floor; the stored reading optima recomputed by value; and the
ranking's properties (hypothesis): invariant to row order, a row tied with the best has rank 1,
monotone in the median.
"""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from contirob_gym import scoring as protocol2
from contirob_gym.kinematics import evaluate
from contirob_gym.protocols.protocol3 import ranking, references
from contirob_gym.protocols.protocol3 import scoring as p3
from contirob_gym.tasks import get_task

ROOT = Path(__file__).resolve().parents[1]


# --- rules in closed form ------------------------------------------------------------------------


def test_success_rule_delegates_and_older_protocols_are_unchanged():
    assert protocol2.success_rule(3) == p3.success_rule() == (2.0, 1e-9)
    assert get_task("paper", 3).success_rule() == (2.0, 1e-9)
    assert protocol2.success_rule(2) == (2.0, 1e-9)
    assert protocol2.success_rule(1) == (1.1, 1e-6)
    with pytest.raises(ValueError, match="valid protocols: \\[1, 2, 3\\]"):
        protocol2.success_rule(4)


def test_log_ratio_closed_form_and_success_boundary():
    # at the reference: 0; ten times a large reference: 1 decade (the floor is negligible)
    assert p3.log10_ratio(4e-6, 4e-6) == 0.0
    assert p3.log10_ratio(4e-5, 4e-6) == pytest.approx(math.log10((4e-5 + 1e-9) / (4e-6 + 1e-9)))
    # success is exactly log10_ratio <= log10 2 (f <= 2 ref + 1e-9)
    for ref in (0.0, 1e-10, 3e-9, 4e-6, 2e-4):
        edge = 2 * ref + 1e-9
        assert p3.is_success(edge, ref)
        assert not p3.is_success(edge * (1 + 1e-9), ref)
        assert p3.log10_ratio(edge, ref) == pytest.approx(math.log10(2.0), abs=1e-12)
    assert not p3.is_success(np.nan, 1.0)
    assert np.isnan(p3.log10_ratio(np.nan, 1.0))


def test_synthetic_ratio_is_off_the_floor():
    """Protocol 2 put a fit at 1e-7 on a zero optimum 5 decades out, measured from its 1e-12
    floor; protocol 3 measures it from the success tolerance: 2 decades."""
    assert protocol2.log10_ratio(1e-7, 0.0) == pytest.approx(5.0)
    assert p3.log10_ratio(1e-7, 0.0) == pytest.approx(math.log10(1.01e-7 / 1e-9))
    # two fits protocol 2 ranked equal (both on its floor) stay ~0; a fit at the success boundary
    # is log10 2, as on every task
    assert p3.log10_ratio(1e-12, 0.0) < 1e-3
    assert p3.log10_ratio(1e-9, 0.0) == pytest.approx(math.log10(2.0))


def test_solved_threshold_closed_form():
    # twice the reference's RMS, with the floor: sqrt(MSE1) <= 2 sqrt(MSE1_ref + 1e-9)
    assert p3.solved_threshold(0.0) == pytest.approx(2 * math.sqrt(1e-9))
    ref = 4e-6  # an s-shape optimum's MSE1 (RMS 2e-3 L)
    edge = 4 * (ref + 1e-9)
    assert p3.is_solved(edge, ref) and not p3.is_solved(edge * (1 + 1e-9), ref)
    assert not p3.is_solved(np.nan, ref)


# --- trials of real tasks ------------------------------------------------------------------------


def _optimum_rows(name: str, split: str = "test", n: int = 5):
    task = get_task(name, 3)
    shapes = task.targets(split)
    opt = shapes.optimum(task.K)
    ids = [str(v) for v in shapes.ids.tolist()[:n]]
    return task, shapes, opt, ids


def test_noise_free_trial_at_the_optimum_scores_zero_success_solved():
    task, shapes, opt, ids = _optimum_rows("paper")
    c = np.asarray(opt.coeffs)[:5]
    ev = evaluate(c, np.asarray(shapes.division_points)[:5], np.asarray(shapes.tcp)[:5],
                  shapes.length, K=task.K)  # fmt: skip
    sc = p3.score_trials(task, "test", ids, ev.fitness, ev.mse1, ev.mse2, c, np.full(5, 100),
                         np.asarray(opt.fitness)[:5])  # fmt: skip
    assert not sc.estimation
    np.testing.assert_allclose(sc.log_ratio, 0.0, atol=1e-6)
    assert sc.success.all() and sc.solved.all()
    np.testing.assert_allclose(sc.floor_rms_mm, sc.rms_mm, rtol=1e-6)
    # a fit whose RMS error is 3 x the optimum's is not solved (protocol 2's 0.5 % L called it so)
    m1 = 9 * (np.asarray(opt.mse1)[:5] + 1e-9)
    sc = p3.score_trials(task, "test", ids, ev.fitness, m1, ev.mse2, c, np.full(5, 100),
                         np.asarray(opt.fitness)[:5])  # fmt: skip
    assert not sc.solved.any() and protocol2.is_solved(m1).all()


def test_score_trials_refuses_rows_of_another_task_and_bad_shapes():
    task, _, opt, ids = _optimum_rows("paper")
    c = np.asarray(opt.coeffs)[:5]
    f = np.asarray(opt.fitness)[:5]
    with pytest.raises(ValueError, match=r"row 0 .* records optimum"):
        p3.score_trials(task, "test", ids, f, f, f, c, np.zeros(5, int), f * 3)
    with pytest.raises(ValueError, match="coeffs must have shape"):
        p3.score_trials(task, "test", ids, f, f, f, c[:, :, :2], np.zeros(5, int), f)
    with pytest.raises(ValueError, match="not in paper/test"):
        p3.score_trials(task, "test", ["nope", *ids[1:]], f, f, f, c, np.zeros(5, int), f)
    with pytest.raises(ValueError, match="evaluations"):
        p3.score_trials(task, "test", ids, f, f, f, c, -np.ones(5, int), f)


def test_synthetic_trial_scored_off_the_floor():
    task, shapes, opt, ids = _optimum_rows("synthetic")
    assert np.all(np.asarray(opt.fitness)[:5] == 0.0)
    c = np.asarray(opt.coeffs)[:5] + 3e-4  # a near miss: fitness around 1e-8-1e-7
    ev = evaluate(c, np.asarray(shapes.division_points)[:5], np.asarray(shapes.tcp)[:5],
                  shapes.length, K=task.K)  # fmt: skip
    sc = p3.score_trials(task, "test", ids, ev.fitness, ev.mse1, ev.mse2, c, np.ones(5, int),
                         np.asarray(opt.fitness)[:5])  # fmt: skip
    old = protocol2.log10_ratio(ev.fitness, np.asarray(opt.fitness)[:5])
    # protocol 2: every ratio is the distance from 1e-12; protocol 3: from the 1e-9 floor
    np.testing.assert_allclose(old - sc.log_ratio, 3.0, atol=0.05)
    assert np.all((sc.log_ratio > 0.3) & (sc.log_ratio < 3.0))


def _method_trials(name: str, task_name: str, budget: int, n: int) -> list:
    from contirob_gym.benchmark.runner import TrialSpec, run_in_process, trial_seed

    cfg = yaml.safe_load((ROOT / "configs" / "methods" / f"{name}.yaml").read_text())
    shapes = get_task(task_name, 3).targets("test")
    out = []
    for i in range(n):
        tid = str(shapes.ids[i].item())
        spec = TrialSpec(label=name, method=cfg["method"], settings=cfg.get("settings", {}),
                         task=task_name, split="test", target_index=i, target_id=tid, repeat=0,
                         budget=budget, entropy=trial_seed(0, name, tid, 0), config_hash="test",
                         protocol=2)  # fmt: skip
        out.append(run_in_process(spec))
    assert all(r.status == "ok" for r in out), [r.error for r in out if r.status != "ok"]
    return out


def test_noisy_task_success_reachable_estimation_on_the_truth():
    """A good optimiser in the box (the runner's least-squares-fd row: scipy's bounded TRF with a
    counted finite-difference Jacobian, budget 200) on the noisy task: protocol 2 scores it 0 %
    success against the noise-free optimum; protocol 3 scores its optimisation on the reading
    against the reading's in-box optimum (a success) and its estimation on the truth (the RMS
    error is the estimation floor's, far above the truth optimum's). On all 200 test targets it
    succeeds on 100 % (measured; the default gauss-newton row 82 %)."""
    n = 6
    task, shapes, opt, ids = _optimum_rows("noisy", n=n)
    rows = _method_trials("least-squares-fd", "noisy", 200, n)
    fit = np.array([r.fitness for r in rows])
    m1 = np.array([r.mse1 for r in rows])
    m2 = np.array([r.mse2 for r in rows])
    c = np.array([r.coeffs for r in rows])
    sc = p3.score_trials(task, "test", ids, fit, m1, m2, c, np.array([r.evaluations for r in rows]),
                         np.array([r.optimum for r in rows]))  # fmt: skip
    assert sc.estimation
    assert not protocol2.is_success(fit, np.asarray(opt.fitness)[:n]).any()
    assert sc.success.all(), sc.log_ratio
    np.testing.assert_array_less(sc.log_ratio, 0.01)
    # the objective is the reading's: recomputed from the coefficients, at the in-box optimum
    refs = references.load(task, "test")
    np.testing.assert_allclose(sc.reference, refs.fitness[:n])
    np.testing.assert_array_less(refs.fitness[:n] * (1 - 1e-9), sc.objective)
    # estimation: on the truth, at the floor, far from the truth optimum's error
    truth_rms = protocol2.rms_backbone_mm(np.asarray(opt.mse1)[:n], shapes.length)
    np.testing.assert_array_less(10 * truth_rms, sc.rms_mm)
    np.testing.assert_allclose(sc.rms_mm, sc.floor_rms_mm, rtol=0.05)
    assert sc.solved.all()
    # the same scores from the seen fitness given directly (e.g. read off a curve at a rung)
    recorded = np.array([r.optimum for r in rows])
    again = p3.score_trials(task, "test", ids, fit, m1, m2, c, np.zeros(n, int), recorded,
                            seen_fitness=sc.objective)  # fmt: skip
    np.testing.assert_array_equal(again.log_ratio, sc.log_ratio)


def test_noisy_task_failed_rows_score_nan():
    task, _, opt, ids = _optimum_rows("noisy-wide", n=2)
    nan = np.full(2, np.nan)
    sc = p3.score_trials(task, "test", ids, nan, nan, nan, np.full((2, 2, 3), np.nan),
                         np.zeros(2, int), np.asarray(opt.fitness)[:2])  # fmt: skip
    assert np.isnan(sc.log_ratio).all() and not sc.success.any() and not sc.solved.any()


# --- the stored reading optima -------------------------------------------------------------------


def test_reading_optima_archive_covers_every_noisy_split_and_manifest():
    manifest = json.loads(references.DATA_PATH.with_suffix(".json").read_text())
    assert manifest["command"] == references.BUILD_COMMAND
    for name in references.TASKS:
        task = get_task(name, 3)
        lo, hi = task.bounds()
        for split in references.SPLITS:
            r = references.load(name, split)
            shapes = task.targets(split)
            assert r.ids.tolist() == [str(v) for v in shapes.ids.tolist()]
            flat = r.coeffs.reshape(len(r.ids), -1)
            assert np.all((flat >= lo) & (flat <= hi)), "an optimum outside the box"
            # above the noise-free optimum (the reading holds the noise), hit by several starts
            assert np.all(r.truth_fitness >= np.asarray(shapes.optimum(task.K).fitness))
            assert r.hits.min() >= 2
    with pytest.raises(ValueError, match="no reading optima"):
        references.load("paper", "test")


@pytest.mark.portability
def test_reading_optima_check_passes_on_a_sample():
    """Recomputed by value on any CPU (CI reruns it on a second instruction set; measured with
    numba's generic target and numpy's dispatch off: 16 of 16 sampled targets bit-identical)."""
    assert references.main(["--check", "--sample", "1", "--seed", "3"]) == 0


def test_reading_optima_check_fails_on_a_tampered_archive(tmp_path, monkeypatch):
    from contirob_gym.datasets._store import archive_arrays, write_archive

    path = tmp_path / references.DATA_PATH.name
    shutil.copy(references.DATA_PATH, path)
    shutil.copy(references.DATA_PATH.with_suffix(".json"), path.with_suffix(".json"))
    arrays = archive_arrays(path.read_bytes())
    manifest = json.loads(path.with_suffix(".json").read_text())
    for key in arrays:
        if key.endswith("/fitness"):
            arrays[key] = arrays[key] * (1 + 1e-6)  # outside FITNESS_RTOL
    write_archive(path, arrays, manifest)
    monkeypatch.setattr(references, "DATA_PATH", path)
    references._archive.cache_clear()
    try:
        rows = references.check(sample=1, seed=0)
    finally:
        references._archive.cache_clear()
    assert rows and not any(r.ok for r in rows)


def test_reading_optima_not_beaten_by_an_independent_multistart():
    gain = references.audit("noisy", "test", [0, 1])
    assert np.all(gain <= math.log10(1 + references.HIT_RTOL)), gain


# --- ranking --------------------------------------------------------------------------------------


def test_float_noise_ties_and_real_differences_do_not():
    rng = np.random.default_rng(0)
    base = np.abs(rng.normal(0.0, 1e-3, 200))
    rows = {
        "lm-a": base,
        "lm-b": base + 1e-13,  # protocol 2 ordered these by the 1e-13
        "cma": base + 1.5,
        "random": base + 4.0,
    }
    ranked = ranking.rank_rows(rows)
    assert [(r.label, r.rank) for r in ranked] == [("lm-a", 1), ("lm-b", 1), ("cma", 3),
                                                    ("random", 4)]  # fmt: skip
    assert ranking.tied_for_first(ranked) == ["lm-a", "lm-b"]


def test_ties_need_both_close_medians_and_overlapping_intervals():
    # close medians, disjoint intervals: distinguishable by the targets
    assert not ranking.ties((0.00, (0.00, 0.01)), (0.05, (0.04, 0.06)))
    # overlapping intervals but medians 0.2 decade apart: beyond the tolerance
    assert not ranking.ties((0.0, (-1.0, 1.0)), (0.2, (-1.0, 1.0)))
    assert ranking.ties((0.0, (-0.1, 0.1)), (0.05, (0.0, 0.1)))
    # no interval (under 3 targets): the median alone
    assert ranking.ties((0.0, None), (0.05, (0.0, 0.1)))
    assert not ranking.ties((None, None), (0.0, (0.0, 0.0)))


def test_rank_groups_form_from_the_best_down():
    # b does not tie the leader a (disjoint intervals), c does: b lies between them and joins;
    # d ties c but not a: it leads the next group
    labels = ["a", "b", "c", "d"]
    medians = [0.0, 0.03, 0.08, 0.15]
    cis = [(-0.05, 0.05), (0.06, 0.07), (0.0, 0.2), (0.1, 0.2)]
    ranked = ranking.shared_ranks(labels, medians, cis)
    assert [(r.label, r.rank, r.leader) for r in ranked] == [
        ("a", 1, "a"), ("b", 1, "a"), ("c", 1, "a"), ("d", 4, "d")]  # fmt: skip
    with pytest.raises(ValueError, match="unique"):
        ranking.shared_ranks(["a", "a"], [0.0, 0.0], [None, None])


def test_summarise_is_rounded_and_seeded():
    x = np.linspace(0.0, 1.0, 51) + 1e-12
    m, ci = ranking.summarise(x)
    assert m == 0.5 and ci is not None and ci[0] < 0.5 < ci[1]
    assert ranking.summarise(x) == (m, ci)
    assert ranking.summarise(x[::-1])[0] == m
    assert ranking.summarise([np.nan]) == (None, None)
    assert ranking.summarise([0.1, 0.2]) == (0.15, None)


@st.composite
def _rows(draw):
    n = draw(st.integers(1, 8))
    medians = draw(st.lists(st.floats(-1.0, 3.0), min_size=n, max_size=n))
    medians = [round(m, 3) for m in medians]
    widths = draw(st.lists(st.tuples(st.floats(0.0, 0.3), st.floats(0.0, 0.3)), min_size=n,
                           max_size=n))  # fmt: skip
    cis = [(round(m - a, 3), round(m + b, 3)) for m, (a, b) in zip(medians, widths, strict=True)]
    missing = draw(st.lists(st.booleans(), min_size=n, max_size=n))
    med: list[float | None] = [None if x and i else m for i, (m, x) in
                               enumerate(zip(medians, missing, strict=True))]  # fmt: skip
    return [f"m{i}" for i in range(n)], med, cis


@settings(max_examples=200, deadline=None)
@given(_rows(), st.randoms(use_true_random=False))
def test_ranking_properties(rows, rnd):
    labels, medians, cis = rows
    ranked = ranking.shared_ranks(labels, medians, cis)
    rank = {r.label: r.rank for r in ranked}
    # invariant to the order the rows are given in
    order = list(range(len(labels)))
    rnd.shuffle(order)
    again = ranking.shared_ranks([labels[i] for i in order], [medians[i] for i in order],
                                 [cis[i] for i in order])  # fmt: skip
    assert again == ranked
    # a row tied with the best row has rank 1
    best = ranked[0]
    for lab, m, ci in zip(labels, medians, cis, strict=True):
        if ranking.ties((best.median, best.ci), (m, ci)):
            assert rank[lab] == 1
    # monotone in the median: a lower median never has a worse rank; no median ranks last
    for a, ma in zip(labels, medians, strict=True):
        for b, mb in zip(labels, medians, strict=True):
            if ma is not None and (mb is None or ma < mb):
                assert rank[a] <= rank[b]
    assert ranking.tied_for_first(ranked) == sorted(
        r.label for r in ranked if r.rank == 1 and r.median is not None
    )


@settings(max_examples=100, deadline=None)
@given(_rows(), st.integers(0, 7), st.floats(0.0, 1.0))
def test_lowering_a_median_never_worsens_its_rank(rows, which, drop):
    labels, medians, cis = rows
    i = which % len(labels)
    if medians[i] is None:
        return
    before = {r.label: r.rank for r in ranking.shared_ranks(labels, medians, cis)}
    lower = list(medians)
    lower[i] = round(medians[i] - drop, 3)
    shifted = list(cis)
    shifted[i] = (round(cis[i][0] - drop, 3), round(cis[i][1] - drop, 3))
    after = {r.label: r.rank for r in ranking.shared_ranks(labels, lower, shifted)}
    assert after[labels[i]] <= before[labels[i]]
