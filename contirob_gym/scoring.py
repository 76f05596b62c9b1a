"""Benchmark protocol 2's scoring: its constants and every statistic, in one place.

docs/design.md §5 fixes what is scored; this module computes every reported score. The leaderboard
(:mod:`contirob_gym.leaderboard`), the run summary of ``contirob run``
(:mod:`contirob_gym.benchmark.summary`) and the tests read it, so a number means the same thing
everywhere. Protocol 1's published leaderboard reuses :func:`iqm` and :func:`bootstrap_ci` with its
own frozen constants (:data:`V1_N_RESAMPLES`, ...).

Per trial
---------
A trial's *curve* is its best-so-far curve: ``(evaluations_at, fitness, mse1, mse2)`` at every
improvement, increasing evaluation index, values scored against the noise-free truth.

- the value *at budget* ``b`` is that of the curve's last point at an evaluation index ``<= b``:
  the candidate the method would return after ``b`` evaluations (``nan`` before the first point);
- ``log10(fitness / optimum)`` (:func:`log10_ratio`): 0 at the reference optimum. Both operands
  are floored at :data:`RATIO_FLOOR` = 1e-12, so the synthetic task's zero optima give a finite
  ratio and a fitness at or below the floor counts as the optimum itself (a fitness of 1e-12 is
  an RMS backbone error of 1e-6 L, far below the finest target rung, 5e-4 L);
- the physical errors a robotics user reads: RMS backbone error ``L sqrt(MSE1)`` in mm
  (:func:`rms_backbone_mm`) and the tip-direction error ``2 asin(sqrt(MSE2) / 2)`` in degrees
  (:func:`tip_angle_deg`; ``sqrt(MSE2)`` is the chord between two unit tangents);
- success: ``fitness <= 2 optimum + 1e-9`` (:data:`SUCCESS_FACTOR`, :data:`SUCCESS_ATOL`);
- solved: RMS backbone error ``<= 0.5 % L`` (:data:`SOLVED`), i.e. ``sqrt(MSE1) <= 0.005``;
- run lengths: evaluations to success, to solved and to each rung of the RMS target ladder
  :data:`RMS_TARGETS` (COCO's runtime), the first curve point reaching it; ``inf`` when never.

Fixed-budget results are read off one trial's curve at every rung of :data:`BUDGETS` up to its
budget, except for a method whose settings fix its own budget (the paper's 20 x 10 NSGA-II), which
is reported only at that rung (:func:`reports_rung`).

Over targets
------------
Aggregates are over *targets* (docs/design.md §5). A target's trials (seed repeats, or the
training seeds of an amortised method) are combined first (:func:`per_target`):

- by the **median** for continuous values (fitness, log10 ratio, RMS and tip errors, run lengths),
  robust to one diverging repeat and unchanged by copies;
- by the **mean** for indicators (success, solved), giving the target's success fraction.

Then across targets: the median, the interquartile mean (IQM, ``scipy.stats.trim_mean(x, 0.25)``),
the mean (for fractions) and a percentile bootstrap confidence interval that resamples *targets*
(``scipy.stats.bootstrap`` with a seeded generator), so copying a result never narrows an interval
(:func:`over_targets`). No separate normalised score is computed: ``log10(fitness / optimum)`` is
protocol 2's normalised score, in log space (0 = the optimum, +1 = ten times it).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Hashable, Sequence
from dataclasses import dataclass
from typing import TypedDict, Unpack

import numpy as np

#: Name of the scoring protocol and raw-results format.
PROTOCOL = "contirob-bench-v2"
#: The budget ladder: evaluations per trial at which fixed-budget results are read.
BUDGETS: tuple[int, ...] = (20, 50, 200, 1000)
#: The rung of :data:`BUDGETS` the headline tables use (the paper's 20 x 10).
HEADLINE_BUDGET = 200
#: The physical target ladder on the RMS backbone error, fractions of ``L`` (2 % ... 0.05 % L).
RMS_TARGETS: tuple[float, ...] = (0.02, 0.01, 0.005, 0.002, 0.001, 0.0005)
#: "Solved": RMS backbone error ``<= 0.5 % L`` (1 mm on a 200 mm robot).
SOLVED = 0.005
#: Success against the reference optimum: ``fitness <= SUCCESS_FACTOR * optimum + SUCCESS_ATOL``.
SUCCESS_FACTOR = 2.0
SUCCESS_ATOL = 1e-9
#: Protocol 1's frozen success rule (the ``-v0`` envs' termination and the published
#: ``ContinuumFit-v0`` page): ``fitness <= 1.1 optimum + 1e-6``, within 10 % of the optimum.
V1_SUCCESS_FACTOR = 1.1
V1_SUCCESS_ATOL = 1e-6
#: Floor of both operands of :func:`log10_ratio`.
RATIO_FLOOR = 1e-12
#: Confidence level, resamples, seed and batch size of the bootstrap over targets.
CONFIDENCE = 0.95
N_RESAMPLES = 10_000
BOOTSTRAP_SEED = 0
BOOTSTRAP_BATCH = 1000
#: Resamples of the run summary printed by ``contirob run`` (not published; kept quick).
SUMMARY_N_RESAMPLES = 2000
#: Protocol 1's frozen bootstrap (the published ``ContinuumFit-v0`` page): over trials.
V1_CONFIDENCE = 0.95
V1_N_RESAMPLES = 10_000
V1_BOOTSTRAP_SEED = 0

#: One best-so-far curve point: ``(evaluations_at, fitness, mse1, mse2)``.
CurvePoint = tuple[int, float, float, float]
Curve = Sequence[CurvePoint]


# --- per trial ---------------------------------------------------------------------------------


def point_at(curve: Curve, budget: int) -> CurvePoint | None:
    """The curve's last point at an evaluation index ``<= budget`` (``None`` before the first).

    Parameters
    ----------
    curve : sequence of (evaluations_at, fitness, mse1, mse2)
        Best-so-far curve, increasing evaluation index.
    budget : int
        Evaluations spent.
    """
    out = None
    for point in curve:
        if point[0] > budget:
            break
        out = point
    return None if out is None else (int(out[0]), float(out[1]), float(out[2]), float(out[3]))


def fitness_at(curve: Curve, budget: int) -> float:
    """Best-so-far fitness ``MSE1 + MSE2`` after ``budget`` evaluations (``nan`` before any)."""
    p = point_at(curve, budget)
    return math.nan if p is None else p[1]


def mse1_at(curve: Curve, budget: int) -> float:
    """``MSE1`` of the best-so-far candidate after ``budget`` evaluations (``nan`` before any)."""
    p = point_at(curve, budget)
    return math.nan if p is None else p[2]


def mse2_at(curve: Curve, budget: int) -> float:
    """``MSE2`` of the best-so-far candidate after ``budget`` evaluations (``nan`` before any)."""
    p = point_at(curve, budget)
    return math.nan if p is None else p[3]


def reports_rung(rung: int, budget: int | None, own_budget: bool, budgeted: bool = True) -> bool:
    """Whether a trial run at ``budget`` is reported at ``rung`` of the ladder.

    Unbudgeted reference trials are reported at no rung; a trial whose settings fix its own
    budget only at that budget; any other trial at every rung up to its budget (read off its
    curve).
    """
    if not budgeted or budget is None:
        return False
    return rung == budget if own_budget else rung <= budget


def reported_rungs(
    budget: int | None, own_budget: bool, budgeted: bool = True, rungs: Sequence[int] = BUDGETS
) -> tuple[int, ...]:
    """The rungs of ``rungs`` at which a trial is reported (:func:`reports_rung`)."""
    return tuple(b for b in rungs if reports_rung(b, budget, own_budget, budgeted))


def log10_ratio(fitness: np.typing.ArrayLike, optimum: np.typing.ArrayLike) -> float | np.ndarray:
    """``log10(max(fitness, RATIO_FLOOR) / max(optimum, RATIO_FLOOR))``, elementwise.

    Parameters
    ----------
    fitness, optimum : float or ndarray, broadcastable
        ``MSE1 + MSE2`` of the result and the target's reference optimum.

    Returns
    -------
    float or ndarray
        0 at the optimum, 1 at ten times it; ``nan`` where ``fitness`` is ``nan``.
    """
    f = np.maximum(np.asarray(fitness, dtype=np.float64), RATIO_FLOOR)
    o = np.maximum(np.asarray(optimum, dtype=np.float64), RATIO_FLOOR)
    out = np.log10(f) - np.log10(o)
    return float(out) if out.ndim == 0 else out


def rms_fraction(mse1: np.typing.ArrayLike) -> float | np.ndarray:
    """RMS backbone error in units of ``L``: ``sqrt(MSE1)``, elementwise."""
    out = np.sqrt(np.asarray(mse1, dtype=np.float64))
    return float(out) if out.ndim == 0 else out


def rms_backbone_mm(mse1: np.typing.ArrayLike, length: float) -> float | np.ndarray:
    """RMS backbone error ``1000 L sqrt(MSE1)`` in mm (``L`` in metres), elementwise.

    ``MSE1`` is the mean squared division-point error in units of ``L^2``, so ``L sqrt(MSE1)`` is
    the RMS distance between the fitted and the ideal division points.
    """
    out = 1000.0 * float(length) * np.sqrt(np.asarray(mse1, dtype=np.float64))
    return float(out) if out.ndim == 0 else out


def tip_angle_deg(mse2: np.typing.ArrayLike) -> float | np.ndarray:
    """Tip-direction error ``degrees(2 asin(sqrt(MSE2) / 2))``, elementwise.

    ``sqrt(MSE2) = |t - t_ideal|`` is the chord between two unit tangents, ``2 sin(angle / 2)``
    (clipped to the diameter 2, i.e. 180 degrees).
    """
    chord = np.sqrt(np.asarray(mse2, dtype=np.float64))
    out = np.degrees(2.0 * np.arcsin(np.minimum(chord / 2.0, 1.0)))
    return float(out) if out.ndim == 0 else out


def success_rule(protocol: int = 2) -> tuple[float, float]:
    """``(factor, atol)`` of a protocol's success rule, ``fitness <= factor * optimum + atol``.

    The one definition every consumer reads (the leaderboards, :meth:`contirob_gym.tasks.Task.
    success_rule` and the environments): protocol 2 :data:`SUCCESS_FACTOR`, :data:`SUCCESS_ATOL`
    (``2 optimum + 1e-9``); protocol 1 :data:`V1_SUCCESS_FACTOR`, :data:`V1_SUCCESS_ATOL`
    (``1.1 optimum + 1e-6``, frozen); protocol 3 its own module's
    (:func:`contirob_gym.protocols.protocol3.scoring.success_rule`).
    """
    if protocol == 2:
        return SUCCESS_FACTOR, SUCCESS_ATOL
    if protocol == 1:
        return V1_SUCCESS_FACTOR, V1_SUCCESS_ATOL
    if protocol == 3:
        from contirob_gym.protocols.protocol3.scoring import success_rule as protocol3_rule

        return protocol3_rule()
    raise ValueError(f"unknown protocol {protocol!r}; valid protocols: [1, 2, 3]")


def success_threshold(optimum: np.typing.ArrayLike) -> float | np.ndarray:
    """Largest fitness that counts as a success: ``2 optimum + 1e-9``."""
    out = SUCCESS_FACTOR * np.asarray(optimum, dtype=np.float64) + SUCCESS_ATOL
    return float(out) if out.ndim == 0 else out


def is_success(fitness: np.typing.ArrayLike, optimum: np.typing.ArrayLike) -> bool | np.ndarray:
    """``fitness <= 2 optimum + 1e-9`` elementwise (``False`` for ``nan``)."""
    out = np.asarray(fitness, dtype=np.float64) <= success_threshold(optimum)
    return bool(out) if out.ndim == 0 else out


def is_solved(mse1: np.typing.ArrayLike) -> bool | np.ndarray:
    """RMS backbone error ``<= 0.5 % L`` elementwise (``False`` for ``nan``)."""
    out = rms_fraction(mse1) <= SOLVED
    return bool(out) if np.ndim(out) == 0 else out


def first_evaluation(curve: Curve, reached: Callable[[CurvePoint], bool]) -> float:
    """Evaluation index of the first curve point with ``reached(point)``; ``inf`` if none."""
    for point in curve:
        if reached(point):
            return float(point[0])
    return math.inf


def evals_to_success(curve: Curve, optimum: float) -> float:
    """Evaluations until the best-so-far fitness is ``<= 2 optimum + 1e-9`` (``inf``: never)."""
    threshold = float(success_threshold(optimum))
    return first_evaluation(curve, lambda p: p[1] <= threshold)


def evals_to_rms(curve: Curve, target: float) -> float:
    """Evaluations until the RMS backbone error is ``<= target * L`` (``inf``: never)."""
    return first_evaluation(curve, lambda p: math.sqrt(p[2]) <= target)


def evals_to_solved(curve: Curve) -> float:
    """Evaluations until the RMS backbone error is ``<= 0.5 % L`` (``inf``: never)."""
    return evals_to_rms(curve, SOLVED)


def evals_to_rms_ladder(curve: Curve, targets: Sequence[float] = RMS_TARGETS) -> tuple[float, ...]:
    """:func:`evals_to_rms` at every rung of the target ladder, shape ``(len(targets),)``."""
    return tuple(evals_to_rms(curve, t) for t in targets)


def capped(evaluations: np.typing.ArrayLike, budget: int) -> float | np.ndarray:
    """Run lengths as seen at ``budget``: ``inf`` where more than ``budget`` (not yet reached)."""
    e = np.asarray(evaluations, dtype=np.float64)
    out = np.where(e <= budget, e, np.inf)
    return float(out) if out.ndim == 0 else out


@dataclass(frozen=True)
class TrialScores:
    """Everything protocol 2 reads off one trial's curve.

    Attributes
    ----------
    at_budget : dict of int -> (fitness, mse1, mse2) or None
        The best-so-far values at each reported rung (``None``: nothing evaluated by then).
    evals_to_success, evals_to_solved : float
        Run lengths (``inf``: never within the trial).
    evals_to_rms : tuple of float, shape (len(RMS_TARGETS),)
        Run length to each rung of :data:`RMS_TARGETS`.
    """

    at_budget: dict[int, tuple[float, float, float] | None]
    evals_to_success: float
    evals_to_solved: float
    evals_to_rms: tuple[float, ...]


def score_trial(
    curve: Curve,
    optimum: float,
    budget: int | None,
    own_budget: bool = False,
    budgeted: bool = True,
    rungs: Sequence[int] = BUDGETS,
) -> TrialScores:
    """The :class:`TrialScores` of one trial from its best-so-far curve."""
    at: dict[int, tuple[float, float, float] | None] = {}
    for b in reported_rungs(budget, own_budget, budgeted, rungs):
        p = point_at(curve, b)
        at[b] = None if p is None else (p[1], p[2], p[3])
    return TrialScores(
        at_budget=at,
        evals_to_success=evals_to_success(curve, optimum),
        evals_to_solved=evals_to_solved(curve),
        evals_to_rms=evals_to_rms_ladder(curve),
    )


# --- over targets ------------------------------------------------------------------------------


def iqm(x: np.ndarray | Sequence[float], axis: int = -1) -> float | np.ndarray:
    """Interquartile mean: the mean of the middle 50 % (``scipy.stats.trim_mean(x, 0.25)``)."""
    from scipy import stats  # imported on first use: importing the rules stays cheap

    return stats.trim_mean(x, 0.25, axis=axis)


class BootstrapOptions(TypedDict, total=False):
    """Keywords of :func:`bootstrap_ci` that the summaries pass through."""

    statistic: Callable[..., float | np.ndarray]
    n_resamples: int
    seed: int
    confidence: float
    batch: int | None


def bootstrap_ci(
    x: np.typing.ArrayLike,
    statistic: Callable[..., float | np.ndarray] = iqm,
    *,
    n_resamples: int = N_RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
    confidence: float = CONFIDENCE,
    batch: int | None = BOOTSTRAP_BATCH,
) -> tuple[float, float] | None:
    """Percentile-bootstrap interval of ``statistic`` (``scipy.stats.bootstrap``, seeded).

    Parameters
    ----------
    x : array_like, shape (n,)
        One value per resampled unit (per *target* for protocol 2; per trial for protocol 1).
    statistic : callable
        ``statistic(sample, axis=-1)``, vectorised (default :func:`iqm`).
    n_resamples, seed, confidence, batch
        Passed to ``scipy.stats.bootstrap`` (``rng=numpy.random.default_rng(seed)``).

    Returns
    -------
    (low, high) or None
        ``None`` for fewer than 3 values; ``(x0, x0)`` when all values are equal.
    """
    x = np.asarray(x, dtype=np.float64)
    if x.size < 3:
        return None
    if np.ptp(x) == 0:
        return float(x[0]), float(x[0])
    from scipy import stats

    # scipy-stubs types a statistic as returning a scalar or an array, not either (per batch)
    res = stats.bootstrap(  # type: ignore[call-overload]
        (x,), statistic, n_resamples=n_resamples, confidence_level=confidence,
        method="percentile", batch=batch, rng=np.random.default_rng(seed),
    )  # fmt: skip
    return float(res.confidence_interval.low), float(res.confidence_interval.high)


def per_target(
    targets: Sequence[Hashable], values: np.typing.ArrayLike, combine: str = "median"
) -> dict[Hashable, float]:
    """Combine each target's trials into one value: ``{target: value}``, targets sorted.

    Parameters
    ----------
    targets : sequence, shape (n,)
        The target of every trial.
    values : array_like, shape (n,)
        One value per trial; ``nan`` = no value (a failed trial, or nothing evaluated yet),
        ignored. ``inf`` is a value (a run length never reached).
    combine : {"median", "mean"}
        ``"median"`` for continuous values, ``"mean"`` for indicators (a success fraction).

    Returns
    -------
    dict
        Target -> combined value, for the targets with at least one value.
    """
    if combine not in ("median", "mean"):
        raise ValueError(f"combine must be 'median' or 'mean', got {combine!r}")
    v = np.asarray(values, dtype=np.float64)
    if v.shape != (len(targets),):
        raise ValueError(f"values must have shape ({len(targets)},), got {v.shape}")
    groups: dict[Hashable, list[float]] = {}
    for t, x in zip(targets, v, strict=True):
        if not np.isnan(x):
            groups.setdefault(t, []).append(x)
    fn = np.median if combine == "median" else np.mean
    return {t: float(fn(groups[t])) for t in sorted(groups, key=str)}


@dataclass(frozen=True)
class TargetSummary:
    """Statistics over targets of one per-target value.

    Attributes
    ----------
    n_targets : int
        Targets with a value.
    median, mean, iqm : float or None
        Over the per-target values (``None`` without targets; ``iqm`` ``None`` when a value is
        infinite).
    ci : (low, high) or None
        Bootstrap interval of the IQM over targets (when asked for; ``None`` below 3 targets).
    """

    n_targets: int
    median: float | None
    mean: float | None
    iqm: float | None
    ci: tuple[float, float] | None = None


def over_targets(
    per_target_values: dict[Hashable, float] | np.typing.ArrayLike,
    *,
    ci: bool = False,
    **bootstrap: Unpack[BootstrapOptions],
) -> TargetSummary:
    """Median, mean, IQM and (``ci=True``) the bootstrap CI of the IQM over targets.

    Parameters
    ----------
    per_target_values : dict or array_like, shape (n_targets,)
        One value per target (:func:`per_target`).
    ci : bool
        Compute the percentile bootstrap interval of the IQM, resampling targets.
    **bootstrap
        Passed to :func:`bootstrap_ci` (``n_resamples``, ``seed``, ...).
    """
    if isinstance(per_target_values, dict):
        per_target_values = list(per_target_values.values())
    x = np.asarray(per_target_values, dtype=np.float64)
    if x.size == 0:
        return TargetSummary(0, None, None, None, None)
    finite = bool(np.all(np.isfinite(x)))
    return TargetSummary(
        n_targets=int(x.size),
        median=float(np.median(x)),
        mean=float(np.mean(x)),
        iqm=float(iqm(x)) if finite else None,
        ci=bootstrap_ci(x, **bootstrap) if ci and finite else None,
    )


def summarise_over_targets(
    targets: Sequence[Hashable],
    values: np.typing.ArrayLike,
    combine: str = "median",
    *,
    ci: bool = False,
    **bootstrap: Unpack[BootstrapOptions],
) -> TargetSummary:
    """:func:`per_target` then :func:`over_targets`: the one way trials become a table cell."""
    return over_targets(per_target(targets, values, combine), ci=ci, **bootstrap)


def runtime_ecdf(
    targets: Sequence[Hashable], run_lengths: np.typing.ArrayLike, evaluations: np.typing.ArrayLike
) -> np.ndarray:
    """COCO's runtime ECDF: the fraction of (target, rung) pairs solved by ``e`` evaluations.

    Each target's trials are averaged first (a target with 5 repeats weighs as much as one with
    one), then the mean is taken over targets and rungs.

    Parameters
    ----------
    targets : sequence, shape (n_trials,)
        The target of every trial.
    run_lengths : array_like, shape (n_trials, n_rungs)
        Evaluations to reach each rung of the target ladder (:func:`evals_to_rms_ladder`;
        ``inf``: never).
    evaluations : array_like, shape (m,)
        Where to evaluate the ECDF.

    Returns
    -------
    ndarray, shape (m,)
        Fractions in ``[0, 1]``, non-decreasing in ``evaluations``.
    """
    rl = np.asarray(run_lengths, dtype=np.float64)
    e = np.asarray(evaluations, dtype=np.float64)
    if rl.ndim != 2 or rl.shape[0] != len(targets):
        raise ValueError(f"run_lengths must have shape ({len(targets)}, n_rungs), got {rl.shape}")
    if rl.shape[0] == 0:
        return np.zeros(e.shape)
    reached = (rl[None, :, :] <= e[:, None, None]).mean(axis=2)  # (m, n_trials)
    index: dict[Hashable, int] = {}
    for t in targets:
        index.setdefault(t, len(index))
    ids = np.array([index[t] for t in targets])
    sums = np.zeros((e.size, len(index)))
    np.add.at(sums.T, ids, reached.T)
    counts = np.bincount(ids, minlength=len(index))
    return (sums / counts).mean(axis=1)


@dataclass(frozen=True)
class EntryScores:
    """Every protocol-2 statistic of one method entry at one budget (a leaderboard row).

    Attributes
    ----------
    trials, targets : int
        Trials and distinct targets.
    fitness : TargetSummary
        Fitness, per-target median; median, IQM and its bootstrap CI over targets.
    log_ratio : TargetSummary
        ``log10(fitness / optimum)``, per-target median; its median over targets ranks.
    success, solved : float or None
        Mean over targets of each target's success (solved) fraction, ``[0, 1]``.
    rms_mm, tip_deg : float or None
        Median over targets of the per-target median RMS backbone error (mm) and tip-direction
        error (degrees).
    evals_to_success, evals_to_solved : float or None
        Median over targets of the per-target median run length (``inf``: not reached).
    """

    trials: int
    targets: int
    fitness: TargetSummary
    log_ratio: TargetSummary
    success: float | None
    solved: float | None
    rms_mm: float | None
    tip_deg: float | None
    evals_to_success: float | None
    evals_to_solved: float | None


def score_entry(
    targets: Sequence[Hashable],
    optimum: np.typing.ArrayLike,
    fitness: np.typing.ArrayLike,
    mse1: np.typing.ArrayLike,
    mse2: np.typing.ArrayLike,
    length: float,
    *,
    evals_success: np.typing.ArrayLike | None = None,
    evals_solved: np.typing.ArrayLike | None = None,
    rung: int | None = None,
    ci: bool = True,
    **bootstrap: Unpack[BootstrapOptions],
) -> EntryScores:
    """Score one entry's trials at one budget: the one path from trials to a table row.

    Parameters
    ----------
    targets : sequence, shape (n,)
        The target of every trial.
    optimum : array_like, shape (n,)
        The reference optimum of each trial's target.
    fitness, mse1, mse2 : array_like, shape (n,)
        Values at the budget; ``nan`` where a trial has none (failed, or nothing evaluated by
        then): no value in the medians, and neither a success nor solved.
    length : float
        Backbone length ``L``, m (for the RMS error in mm).
    evals_success, evals_solved : array_like, shape (n,), optional
        Run lengths (``inf``: never, also for failed trials); capped at ``rung`` when given.
    rung : int, optional
        The budget the values are read at (run lengths past it are not reached).
    ci : bool
        Compute the bootstrap CI of the IQM fitness over targets.
    **bootstrap
        Passed to :func:`bootstrap_ci`.
    """
    t = list(targets)
    opt = np.asarray(optimum, dtype=np.float64)
    fit = np.asarray(fitness, dtype=np.float64)
    m1 = np.asarray(mse1, dtype=np.float64)
    m2 = np.asarray(mse2, dtype=np.float64)
    have = ~np.isnan(fit)
    success = np.where(have, is_success(np.where(have, fit, np.inf), opt), False)
    solved = np.where(~np.isnan(m1), is_solved(np.where(np.isnan(m1), np.inf, m1)), False)

    def runs(e: np.typing.ArrayLike | None) -> float | None:
        if e is None:
            return None
        e = np.asarray(e, dtype=np.float64)
        e = e if rung is None else capped(e, rung)
        return summarise_over_targets(t, np.atleast_1d(e)).median

    return EntryScores(
        trials=len(t),
        targets=len(set(t)),
        fitness=summarise_over_targets(t, fit, ci=ci, **bootstrap),
        log_ratio=summarise_over_targets(t, log10_ratio(fit, opt)),
        success=summarise_over_targets(t, success.astype(np.float64), "mean").mean,
        solved=summarise_over_targets(t, solved.astype(np.float64), "mean").mean,
        rms_mm=summarise_over_targets(t, rms_backbone_mm(m1, length)).median,
        tip_deg=summarise_over_targets(t, tip_angle_deg(m2)).median,
        evals_to_success=runs(evals_success),
        evals_to_solved=runs(evals_solved),
    )
