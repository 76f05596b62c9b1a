"""Benchmark protocol 3's scoring rules (``contirob-bench-v3``), in one place, with their reasons.

Protocol 2's rules (:mod:`contirob_gym.scoring`) stay frozen. Protocol 3 changes three of them,
each below with the measured figures that chose its constants.

1. The optimisation score and its floor
---------------------------------------
Per trial, ``log10((f + FLOOR) / (f* + FLOOR))`` (:func:`log10_ratio`), ``f`` the fitness the
trial is scored on and ``f*`` its reference optimum, with :data:`FLOOR` = 1e-9, the success
rule's own tolerance. Success stays protocol 2's ``f <= 2 f* + 1e-9`` (:func:`success_rule`), and
with this floor it is exactly ``log10_ratio <= log10 2`` on every task.

Why: protocol 2 floored both operands at 1e-12, so the synthetic task's zero optima (its targets
are drawn from the model itself) put every ratio on the floor: a fit at 1e-7 scored 5 decades,
most of them the distance from an arbitrary 1e-12. Protocol 3 measures every ratio in the units
the success rule already uses: fitnesses below 1e-9 (an RMS backbone error of about 3e-5 L) are
as good as the optimum for success, and now for the ratio too. The floor is one constant for
every task, in the fitness's own units (squared fractions of ``L``). It moves the other tasks'
ratios by at most ``log10(1 + 1e-9 / f*)``, reached far above the optimum: the reference optima
of datasets v0/v1 lie between about 8e-10 (5 % quantile of ``paper``, ``noisy`` and ``loaded``)
and 1e-5 (the two-segment tasks), so 0.10 decade at the ``paper`` median optimum (3.9e-9), 0.32
at its 5 % quantile, under 5e-4 on the two-segment tasks (median optima 3-5e-6).

2. "Solved": one rule relative to the task's own optimum
--------------------------------------------------------
A trial is solved when its RMS backbone error against the truth is within :data:`SOLVED_FACTOR`
= 2 of the reference's (:func:`solved_threshold`)::

    sqrt(MSE1) <= 2 sqrt(MSE1_ref + FLOOR)           (units of L)

``MSE1_ref`` is the truth optimum's on a noise-free task and the estimation floor's on a noisy
one (3.). Why: protocol 2's absolute 0.5 % L meant 50-170 x the optimum's RMS on ``paper`` and
``loaded`` (a 200 mm robot's optimum is 6-19 um, 5-95 %; ``solved`` was 1 mm) but only 1.4-5 x
on the two-segment tasks, whose optima are 1-3.6e-3 L; and on a noisy task it measured nothing an
optimiser controls. Relative to the task's optimum "solved" means the same everywhere: the shape
is recovered as well as the model allows, to within a factor 2 in RMS (4 in MSE1). The factor
sits on a plateau of the measured distributions of ``RMS / RMS*`` over every protocol-2 trial
(``leaderboards/raw/v2-*.csv``, read at 200 evaluations): between factors 1.5 and 3 the solved
fraction moves by at most 0.7 point on the one-segment tasks (``paper``, ``loaded``,
``helical``, ``sparse``, ``fewer``, ``synthetic`` and the ``-wide`` variants: converged fits sit
at 1.0-1.1, the others orders of magnitude above) and by 0.8-5 points on the two-segment ones
(``s-shape`` 16.7 / 18.0 / 21.7 %), and 2 is looser than success (``sqrt 2`` in RMS when MSE1
dominates). The same floor as 1. makes the synthetic task's threshold
``2 sqrt(1e-9) = 6.3e-5 L``, not zero.

The absolute physical ladder (2 % ... 0.05 % L, COCO's runtime ECDF) keeps the physical reading
of the errors, unchanged from protocol 2 (:data:`contirob_gym.scoring.RMS_TARGETS`).

3. Noisy tasks: optimisation and estimation apart
-------------------------------------------------
A method on a noisy task minimises the fitness of the target's *reading*
(:meth:`contirob_gym.tasks.Task.reading`); protocol 2 compared its result with the noise-free
optimum, which no estimator reaches (the in-box reading optimum is 10^4.0-10^6.1 times above
it, median 10^4.8, on ``noisy`` and ``noisy-wide``), so success was 0 % for every method.
Protocol 3 scores

- **optimisation** on the objective the method sees (the fitness of its coefficients on the
  reading) against the in-box optimum of that reading
  (:mod:`contirob_gym.protocols.protocol3.references`), so success is reachable by a good
  optimiser;
- **estimation** against the truth: the RMS backbone error (mm) and "solved" relative to the
  *estimation floor*, the reading optimum's RMS error on the truth (what a perfect optimiser of
  the reading achieves), shown beside it (:attr:`TrialScores.floor_rms_mm`).

Noise-free tasks (partially sensed ones included: their masked fits reach the full optimum's
success, 100 % at 1000 evaluations on ``sparse`` and ``fewer``) are scored as in protocol 2, on
the truth, against the dataset's optimum.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from contirob_gym.tasks import Task

__all__ = [
    "FLOOR",
    "PROTOCOL",
    "SOLVED_FACTOR",
    "SUCCESS_ATOL",
    "SUCCESS_FACTOR",
    "TrialScores",
    "is_solved",
    "is_success",
    "log10_ratio",
    "score_trials",
    "scores_estimation",
    "solved_threshold",
    "success_rule",
]

#: Name of the scoring protocol and raw-results format.
PROTOCOL = "contirob-bench-v3"
#: Success: ``fitness <= SUCCESS_FACTOR * reference + SUCCESS_ATOL`` (protocol 2's rule).
SUCCESS_FACTOR = 2.0
SUCCESS_ATOL = 1e-9
#: Floor of the optimisation ratio and of the solved rule, fitness units (= :data:`SUCCESS_ATOL`,
#: so that success is ``log10_ratio <= log10 2`` on every task).
FLOOR = SUCCESS_ATOL
#: Solved: RMS backbone error within this factor of the reference's RMS (with :data:`FLOOR`).
SOLVED_FACTOR = 2.0


def success_rule() -> tuple[float, float]:
    """``(factor, atol)`` of protocol 3's success rule, ``fitness <= factor * reference + atol``
    (``2 reference + 1e-9``; the reference of a noisy task is its reading's in-box optimum)."""
    return SUCCESS_FACTOR, SUCCESS_ATOL


def log10_ratio(fitness: np.typing.ArrayLike, reference: np.typing.ArrayLike) -> np.ndarray:
    """The optimisation score ``log10((fitness + FLOOR) / (reference + FLOOR))``, elementwise.

    Parameters
    ----------
    fitness, reference : array_like, broadcastable
        The fitness a trial is scored on and its reference optimum (``>= 0``).

    Returns
    -------
    ndarray
        0 at the reference, ``log10 2`` at the success boundary; ``nan`` where ``fitness`` is.
    """
    f = np.asarray(fitness, dtype=np.float64)
    r = np.asarray(reference, dtype=np.float64)
    return np.log10(f + FLOOR) - np.log10(r + FLOOR)


def is_success(fitness: np.typing.ArrayLike, reference: np.typing.ArrayLike) -> np.ndarray:
    """``fitness <= 2 reference + 1e-9`` elementwise (``False`` for ``nan``)."""
    f = np.asarray(fitness, dtype=np.float64)
    return f <= SUCCESS_FACTOR * np.asarray(reference, dtype=np.float64) + SUCCESS_ATOL


def solved_threshold(reference_mse1: np.typing.ArrayLike) -> np.ndarray:
    """Largest solved RMS backbone error, units of ``L``: ``2 sqrt(MSE1_ref + FLOOR)``.

    Parameters
    ----------
    reference_mse1 : array_like, shape (...)
        ``MSE1`` (units of ``L^2``) of the reference on the truth: the optimum's on a noise-free
        task, the estimation floor's on a noisy one.
    """
    return SOLVED_FACTOR * np.sqrt(np.asarray(reference_mse1, dtype=np.float64) + FLOOR)


def is_solved(mse1: np.typing.ArrayLike, reference_mse1: np.typing.ArrayLike) -> np.ndarray:
    """``sqrt(MSE1) <= solved_threshold(MSE1_ref)`` elementwise (``False`` for ``nan``)."""
    return np.sqrt(np.asarray(mse1, dtype=np.float64)) <= solved_threshold(reference_mse1)


def scores_estimation(task: Task) -> bool:
    """Whether ``task`` scores optimisation and estimation apart (its readings are noisy)."""
    return task.sensing.noise > 0.0


@dataclass(frozen=True)
class TrialScores:
    """Protocol-3 scores of a batch of trials, one entry per row (``nan`` / ``False`` for a row
    without a result).

    Attributes
    ----------
    objective : ndarray, shape (n,)
        The fitness the optimisation is scored on: what the method sees (on a noisy task its
        coefficients' fitness on the reading; else the truth's, the same thing).
    reference : ndarray, shape (n,)
        Its reference optimum (the reading's in-box optimum on a noisy task, else the
        dataset's).
    log_ratio : ndarray, shape (n,)
        :func:`log10_ratio` of the two.
    success : ndarray of bool, shape (n,)
        :func:`is_success`.
    rms_mm, tip_deg : ndarray, shape (n,)
        RMS backbone error (mm) and tip-direction error (degrees) against the truth.
    solved : ndarray of bool, shape (n,)
        :func:`is_solved` against the truth, relative to :attr:`floor_rms_mm`.
    floor_rms_mm : ndarray, shape (n,)
        RMS backbone error (mm) of the solved reference on the truth: the estimation floor on a
        noisy task, the optimum's error on a noise-free one.
    evaluations : ndarray of int, shape (n,)
        Evaluations used, as given.
    estimation : bool
        Whether the task scores estimation apart (:func:`scores_estimation`).
    """

    objective: np.ndarray
    reference: np.ndarray
    log_ratio: np.ndarray
    success: np.ndarray
    rms_mm: np.ndarray
    tip_deg: np.ndarray
    solved: np.ndarray
    floor_rms_mm: np.ndarray
    evaluations: np.ndarray
    estimation: bool


def _column(x: np.typing.ArrayLike | None, n: int, name: str) -> np.ndarray:
    arr = np.asarray(np.nan if x is None else x, dtype=np.float64)
    arr = np.broadcast_to(arr, (n,)) if arr.ndim == 0 else arr
    if arr.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},) (one value per trial), got {arr.shape}")
    return arr


def score_trials(
    task: str | Task,
    split: str,
    target_ids: np.typing.ArrayLike,
    fitness: np.typing.ArrayLike,
    mse1: np.typing.ArrayLike,
    mse2: np.typing.ArrayLike,
    coeffs: np.typing.ArrayLike,
    evaluations: np.typing.ArrayLike,
    optimum: np.typing.ArrayLike,
    *,
    seen_fitness: np.typing.ArrayLike | None = None,
    optimum_rtol: float = 1e-9,
) -> TrialScores:
    """Turn trials' raw values into their protocol-3 scores, vectorised over rows.

    Parameters
    ----------
    task : str or Task
        The task (protocol 3's registry when a name).
    split : str
        The split of the targets.
    target_ids : array_like of str, shape (n,)
        Each trial's target id.
    fitness, mse1, mse2 : array_like, shape (n,)
        The trial's values *against the truth*, as the runner records them (on a noise-free task
        the objective the method sees). ``nan``: no result (a failed trial).
    coeffs : array_like, shape (n, 2, K) or (n, 2K)
        The trial's final coefficients (``nan`` rows for failed trials). On a noisy task they
        are evaluated on each target's reading to give :attr:`TrialScores.objective`, unless
        ``seen_fitness`` is given.
    evaluations : array_like of int, shape (n,)
        Evaluations used (``>= 0``).
    optimum : array_like, shape (n,)
        The truth's reference optimum recorded with each trial; checked against the dataset's.
    seen_fitness : array_like, shape (n,), optional
        The fitness the method saw of its result (e.g. read off a best-so-far curve at a rung);
        default recomputed from ``coeffs``.
    optimum_rtol : float
        Relative tolerance of the optimum check.

    Returns
    -------
    TrialScores

    Raises
    ------
    ValueError
        Mismatched shapes, negative evaluations, an unknown target, or a recorded optimum that
        is not the dataset's (the row belongs to another task or split).
    """
    from contirob_gym import scoring as protocol2
    from contirob_gym.kinematics import evaluate
    from contirob_gym.tasks import get_task

    t = task if isinstance(task, Task) else get_task(task, 3)
    ids = np.atleast_1d(np.asarray(target_ids)).astype(str)
    n = ids.size
    f, m1, m2 = (_column(v, n, k) for k, v in (("fitness", fitness), ("mse1", mse1),
                                                ("mse2", mse2)))  # fmt: skip
    opt = _column(optimum, n, "optimum")
    ev = np.asarray(evaluations)
    if ev.shape != (n,) or np.any(ev < 0):
        raise ValueError(f"evaluations must be {n} integers >= 0, got {ev!r}")
    c = np.asarray(coeffs, dtype=np.float64).reshape(n, -1)
    if c.shape != (n, 2 * t.K):
        raise ValueError(f"coeffs must have shape ({n}, 2, {t.K}) or ({n}, {2 * t.K}), got "
                         f"{np.shape(coeffs)}")  # fmt: skip
    shapes = t.targets(split)
    pos = {str(v): i for i, v in enumerate(shapes.ids.tolist())}
    missing = [v for v in ids.tolist() if v not in pos]
    if missing:
        raise ValueError(f"targets {missing[:5]} are not in {t.name}/{split}")
    idx = np.array([pos[v] for v in ids.tolist()], dtype=np.int64)
    truth_opt = shapes.optimum(t.K)
    want = np.asarray(truth_opt.fitness, dtype=np.float64)[idx]
    bad = np.flatnonzero(~(np.abs(opt - want) <= optimum_rtol * want + 1e-300))
    if bad.size:
        i = int(bad[0])
        raise ValueError(
            f"row {i} (target {ids[i]!r}) records optimum {opt[i]!r}, but {t.name}/{split}'s "
            f"is {want[i]!r}: the row belongs to another task or split"
        )
    length = float(shapes.length)
    if scores_estimation(t):
        from contirob_gym.protocols.protocol3.references import load

        refs = load(t, split)
        r = refs.index(ids)
        reference = np.asarray(refs.fitness, dtype=np.float64)[r]
        floor_mse1 = np.asarray(refs.truth_mse1, dtype=np.float64)[r]
        if seen_fitness is None:
            readings = np.stack([t.reading(split, int(i)) for i in idx]) if n else np.zeros(
                (0, 8, 3))  # fmt: skip
            ok = np.all(np.isfinite(c), axis=1)
            objective = np.full(n, np.nan)
            if ok.any():
                seen = evaluate(
                    c[ok],
                    readings[ok],
                    np.asarray(shapes.tcp)[idx[ok]],
                    length,
                    K=t.K,
                    mask=t.sensing.mask if t.sensing.partial else None,
                )
                objective[ok] = seen.fitness  # fmt: skip
        else:
            objective = _column(seen_fitness, n, "seen_fitness")
    else:
        objective = f
        reference = want
        floor_mse1 = np.asarray(truth_opt.mse1, dtype=np.float64)[idx]
    objective = np.where(np.isnan(f), np.nan, objective)
    return TrialScores(
        objective=objective,
        reference=reference,
        log_ratio=log10_ratio(objective, reference),
        success=is_success(objective, reference),
        rms_mm=np.asarray(protocol2.rms_backbone_mm(m1, length), dtype=np.float64),
        tip_deg=np.asarray(protocol2.tip_angle_deg(m2), dtype=np.float64),
        solved=is_solved(m1, floor_mse1),
        floor_rms_mm=np.asarray(protocol2.rms_backbone_mm(floor_mse1, length), dtype=np.float64),
        evaluations=ev.astype(np.int64),
        estimation=scores_estimation(t),
    )
