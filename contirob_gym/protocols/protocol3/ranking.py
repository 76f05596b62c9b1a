"""Protocol 3's ranking: rows the data cannot tell apart share a rank.

Protocol 2 ranked a rung's rows by their rounded median ``log10(f/opt)`` and tied only rows equal
at 9 decimal places, so rows that all reach the optimum (the four Levenberg-Marquardt rows at
0.00 / 100 % on every noise-free task at 50+ evaluations) were ordered by ~1e-13 differences and
the index's "best method" was arbitrary. Protocol 3 ranks by the median over targets of the
per-target optimisation score (:func:`contirob_gym.protocols.protocol3.scoring.log10_ratio`) and
ties rows that are indistinguishable.

The rule
--------
1. Per row: the median over targets and its 95 % percentile-bootstrap interval, resampling
   targets (:func:`contirob_gym.scoring.bootstrap_ci` with ``statistic=numpy.median``,
   :data:`N_RESAMPLES` resamples, seed :data:`SEED`: every row resamples from the same
   ``SeedSequence``, so a row's interval never depends on its position or on the other rows, and
   rows over the same targets are resampled with the same target indices). Both rounded to
   :data:`~contirob_gym.leaderboard.precision.LOG_RATIO_DECIMALS` decimal places
   (:func:`~contirob_gym.leaderboard.precision.rounded_log_ratio`) before anything is compared,
   so the ranks are the same on any CPU.
2. Two rows *tie* when their medians differ by less than :data:`TOLERANCE` decades **and** their
   intervals overlap (:func:`ties`). The tolerance, 0.1 decade (a factor 1.26 in fitness), is a
   third of the success rule's factor 2 (0.30 decade): rows tie only when their typical results
   differ by less than what the protocol calls "at the optimum", and the overlap requires that
   the difference is not resolved by the targets either.
3. Tying is not transitive, so rank groups are formed from the best row down
   (:func:`shared_ranks`): rows sorted by (rounded median, label); the first unassigned row leads
   a group, which extends to the *last* unassigned row that ties with the leader (rows between
   them join it too: a row whose median lies between two tied rows is not distinguishable from
   them by its median); every row of the group gets the competition rank ``1 + (rows in earlier
   groups)``; the next unassigned row leads the next group. Rows without a median come last, each
   alone.

So: ranks never depend on the order rows are given in; a row that ties with the best row has
rank 1; a row with a lower median never has a worse rank; and :func:`tied_for_first` lists every
row of rank 1 (the index page names them all).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from contirob_gym.leaderboard.precision import rounded_log_ratio
from contirob_gym.scoring import bootstrap_ci

__all__ = [
    "CONFIDENCE",
    "N_RESAMPLES",
    "SEED",
    "TOLERANCE",
    "RankedRow",
    "rank_rows",
    "shared_ranks",
    "summarise",
    "tied_for_first",
    "ties",
]

#: Largest difference of medians (decades of ``log10`` ratio, exclusive) at which rows may tie.
TOLERANCE = 0.1
#: Confidence level, resamples and seed of each row's interval of the median.
CONFIDENCE = 0.95
N_RESAMPLES = 10_000
SEED = 0

Interval = tuple[float, float]


@dataclass(frozen=True)
class RankedRow:
    """One ranked row.

    Attributes
    ----------
    label : str
        The row's label (unique).
    median : float or None
        Median over targets of the per-target score, rounded (``None``: no values).
    ci : (low, high) or None
        Its bootstrap interval, rounded (``None`` below 3 targets: the median alone counts).
    rank : int
        Competition rank, from 1.
    leader : str
        Label of the row that leads its rank group.
    """

    label: str
    median: float | None
    ci: Interval | None
    rank: int
    leader: str


def summarise(values: np.typing.ArrayLike) -> tuple[float | None, Interval | None]:
    """The rounded median and bootstrap interval of one row's per-target values.

    Parameters
    ----------
    values : array_like, shape (n_targets,)
        One score per target (``nan``: ignored).

    Returns
    -------
    (median, ci)
        ``(None, None)`` without values; ``ci`` ``None`` below 3 values.
    """
    x = np.asarray(values, dtype=np.float64).ravel()
    x = x[~np.isnan(x)]
    if x.size == 0:
        return None, None
    if not np.all(np.isfinite(x)):
        raise ValueError("scores must be finite or nan (an infinite score has no median CI)")
    median = rounded_log_ratio(float(np.median(x)))
    raw = bootstrap_ci(x, np.median, n_resamples=N_RESAMPLES, seed=SEED, confidence=CONFIDENCE)
    if raw is None:
        return median, None
    lo, hi = rounded_log_ratio(raw[0]), rounded_log_ratio(raw[1])
    assert lo is not None and hi is not None
    return median, (lo, hi)


def ties(
    a: tuple[float | None, Interval | None],
    b: tuple[float | None, Interval | None],
    tolerance: float = TOLERANCE,
) -> bool:
    """Whether two rows ``(median, ci)`` tie: medians closer than ``tolerance`` and intervals
    overlapping (a missing interval is the median alone). Rows without a median tie nothing."""
    (ma, ca), (mb, cb) = a, b
    if ma is None or mb is None:
        return False
    if not abs(ma - mb) < tolerance:
        return False
    lo_a, hi_a = ca if ca is not None else (ma, ma)
    lo_b, hi_b = cb if cb is not None else (mb, mb)
    return lo_a <= hi_b and lo_b <= hi_a


def shared_ranks(
    labels: Sequence[str],
    medians: Sequence[float | None],
    cis: Sequence[Interval | None],
    tolerance: float = TOLERANCE,
) -> list[RankedRow]:
    """Rank rows by the module's rule (rank groups from the best row down).

    Parameters
    ----------
    labels : sequence of str, shape (n,)
        Unique row labels.
    medians : sequence of float or None, shape (n,)
        Each row's (rounded) median; ``None`` ranks last.
    cis : sequence of (low, high) or None, shape (n,)
        Each row's (rounded) interval of the median.
    tolerance : float
        :data:`TOLERANCE` unless studying the rule.

    Returns
    -------
    list of RankedRow
        Sorted by rank, then median, then label.
    """
    n = len(labels)
    if len(medians) != n or len(cis) != n:
        raise ValueError(f"labels, medians and cis must have one entry per row ({n}), got "
                         f"{len(medians)} and {len(cis)}")  # fmt: skip
    if len(set(labels)) != n:
        raise ValueError(f"row labels must be unique, got {sorted(labels)}")
    order = sorted(range(n), key=lambda i: (medians[i] is None, medians[i] or 0.0, labels[i]))
    out: list[RankedRow] = []
    pos = 0
    while pos < n:
        lead = order[pos]
        last = pos
        for j in range(pos + 1, n):
            if ties((medians[lead], cis[lead]), (medians[order[j]], cis[order[j]]), tolerance):
                last = j
        for j in range(pos, last + 1):
            i = order[j]
            out.append(RankedRow(labels[i], medians[i], cis[i], pos + 1, labels[lead]))
        pos = last + 1
    return out


def rank_rows(
    rows: Mapping[str, np.typing.ArrayLike], tolerance: float = TOLERANCE
) -> list[RankedRow]:
    """Rank rows given each row's per-target scores: :func:`summarise` then :func:`shared_ranks`.

    Parameters
    ----------
    rows : mapping of str to array_like, each shape (n_targets,)
        Label -> per-target scores (e.g. the per-target median ``log10_ratio`` of a rung).

    Returns
    -------
    list of RankedRow
    """
    labels = sorted(rows)
    summaries = [summarise(rows[k]) for k in labels]
    return shared_ranks(labels, [s[0] for s in summaries], [s[1] for s in summaries], tolerance)


def tied_for_first(ranked: Sequence[RankedRow]) -> list[str]:
    """Labels of every row of rank 1 with a median (the methods tied for first), by label."""
    return sorted(r.label for r in ranked if r.rank == 1 and r.median is not None)
