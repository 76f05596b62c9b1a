"""Aggregate trial rows into the run summary of ``contirob run`` (docs/design.md §5).

Every statistic comes from :mod:`contirob_gym.scoring`. Two layouts, by the run's protocol:

- protocol 1 (the default): per method label and budget, trials, failures, median and
  interquartile mean (IQM, ``scipy.stats.trim_mean(x, 0.25)``) of ``MSE1 + MSE2``, a 95 %
  bootstrap confidence interval of the IQM over trials, the median excess over the reference
  optimum, and the IQM of the normalised score ``(f_random - f) / (f_random - f_opt)``, with
  ``f_random`` the mean result of random search on the same target at the same budget
  (0 = random search, 1 = the optimum);
- protocol 2: per method label and rung of the budget ladder (read off the best-so-far
  ``curves``; without them, at each trial's own budget from its result), the protocol-2 columns of
  the leaderboard (:func:`contirob_gym.scoring.score_entry`): targets, information class, median
  and IQM fitness with the bootstrap CI over targets, median ``log10(fitness / optimum)``,
  success and solved fractions, RMS backbone error (mm), tip-direction error (degrees) and the
  evaluations to success;
- protocol 3: per method label and rung, the protocol-3 board's row
  (:func:`contirob_gym.protocols.protocol3.board.rung_rows`, scored by
  :mod:`contirob_gym.protocols.protocol3.scoring`): the optimisation score read off the curve of
  the fitness the method saw (median ``log10`` ratio over targets with its bootstrap CI; on a
  noisy task against the in-box optimum of each reading), success and solved fractions, RMS
  backbone error against the truth and its reference (the estimation floor on a noisy task),
  rows ranked with shared ranks (:mod:`contirob_gym.protocols.protocol3.ranking`).

Unbudgeted reference rows are listed last. Timings are a separate table, so the results table
is identical across executors and reruns.
"""

from __future__ import annotations

import json
import math
from collections import defaultdict
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from contirob_gym import scoring

#: Registry name of the method defining score 0 (protocol 1).
FLOOR_METHOD = "random"


def _fmt(v: float | None, spec: str = ".3g") -> str:
    if v is None or not np.isfinite(v):
        return "-"
    text = format(v, spec)
    return text.lstrip("-") if float(text) == 0 else text


def _runs(v: float | None) -> str:
    if v is not None and math.isinf(v):
        return "not reached"
    return _fmt(v, ".0f")


def _ci_text(ci: tuple[float, float] | None) -> str:
    return "-" if ci is None else f"[{ci[0]:.3g}, {ci[1]:.3g}]"


def _ci(x: np.ndarray) -> tuple[float, float] | None:
    return scoring.bootstrap_ci(x, n_resamples=scoring.SUMMARY_N_RESAMPLES, batch=None)


def read_curves(store_path: str | Path, keys: Iterable[str] | None = None) -> dict[str, list]:
    """Best-so-far curves of a run's ``ok`` trials, ``{key: [(evaluations_at, fitness, mse1,
    mse2), ...]}`` (``keys``: only those), read without changing the run folder."""
    from contirob_gym.benchmark.store import RunStore

    with RunStore(store_path, readonly=True) as store:
        rows = store.trials(keys)
        return {r["key"]: store.curve(r["key"]) for r in rows if r["status"] == "ok"}


# --- protocol 1 ----------------------------------------------------------------------------------


def random_reference(rows: list[dict]) -> dict[tuple[str, int], float]:
    """Mean random-search fitness per ``(target_id, budget)``."""
    acc: dict[tuple[str, int], list[float]] = defaultdict(list)
    for r in rows:
        if r["method"] == FLOOR_METHOD and r["status"] == "ok":
            acc[(r["target_id"], r["budget"])].append(r["fitness"])
    return {k: float(np.mean(v)) for k, v in acc.items()}


def normalised_scores(rows: list[dict]) -> list[float | None]:
    """Normalised score of every row (``None`` without a random-search reference)."""
    ref = random_reference(rows)
    out: list[float | None] = []
    for r in rows:
        f_rand = ref.get((r["target_id"], r["budget"]))
        if r["status"] != "ok" or f_rand is None or f_rand - r["optimum"] <= 0:
            out.append(None)
        else:
            out.append((f_rand - r["fitness"]) / (f_rand - r["optimum"]))
    return out


def _summarise_v1(rows: list[dict]) -> list[dict]:
    scores = normalised_scores(rows)
    groups: dict[tuple[str, int | None], list[int]] = defaultdict(list)
    for i, r in enumerate(rows):
        groups[(r["label"], r["budget"])].append(i)
    out: list[dict[str, Any]] = []
    for (label, budget), idx in groups.items():
        ok = [i for i in idx if rows[i]["status"] == "ok"]
        fit = np.array([rows[i]["fitness"] for i in ok])
        exc = np.array([rows[i]["excess"] for i in ok])
        sc = np.array([scores[i] for i in ok if scores[i] is not None])
        evals = np.array([rows[i]["evaluations"] for i in ok])
        times = np.array([rows[i]["wall_time"] for i in ok])
        out.append(
            {
                "label": label,
                "budget": budget,
                "trials": len(ok),
                "failed": len(idx) - len(ok),
                "median": float(np.median(fit)) if fit.size else None,
                "iqm": float(scoring.iqm(fit)) if fit.size else None,
                "ci": _ci(fit) if fit.size else None,
                "excess": float(np.median(exc)) if exc.size else None,
                "score": float(scoring.iqm(sc)) if sc.size else None,
                "evaluations": float(np.median(evals)) if evals.size else None,
                "time_mean": float(times.mean()) if times.size else None,
                "time_total": float(times.sum()) if times.size else None,
            }
        )
    out.sort(key=lambda s: (s["budget"] is None, -(s["score"] or -np.inf), s["iqm"] or np.inf))
    return out


# --- protocol 2 ----------------------------------------------------------------------------------


def _method_facts(row: dict) -> tuple[str, bool, bool, bool]:
    """``(information, amortised, budgeted, own budget)`` of a trial's method."""
    from contirob_gym.benchmark.protocol import get_method

    info = get_method(row["method"])
    own = info.budgeted and info.cls.own_budget(json.loads(row["settings"])) is not None
    return info.information, info.amortised, info.budgeted, own


def _length(task: str, split: str) -> float:
    from contirob_gym.tasks import get_task

    return float(get_task(task, 2).targets(split).length)


def _values_at(row: dict, rung: int | None, curves: Mapping[str, list] | None) -> tuple:
    """``(fitness, mse1, mse2, evals to success, evals to solved)`` of a trial at ``rung``."""
    if row["status"] != "ok":
        return (math.nan, math.nan, math.nan, math.inf, math.inf)
    curve = None if curves is None else curves.get(row["key"])
    runs = (math.inf, math.inf)
    if curve is not None:
        runs = (scoring.evals_to_success(curve, row["optimum"]), scoring.evals_to_solved(curve))
    if rung is None or rung == row["budget"]:
        return (row["fitness"], row["mse1"], row["mse2"], *runs)
    point = None if curve is None else scoring.point_at(curve, rung)
    f, m1, m2 = (math.nan,) * 3 if point is None else point[1:]
    return (f, m1, m2, *runs)


def _summarise_v2(
    rows: list[dict], curves: Mapping[str, list] | None, budgets: Sequence[int]
) -> list[dict]:
    groups: dict[tuple[str, int | None], list[dict]] = defaultdict(list)
    facts: dict[str, tuple[str, bool, bool, bool]] = {}
    for r in rows:
        facts.setdefault(r["label"], _method_facts(r))
        _, _, budgeted, own = facts[r["label"]]
        if not budgeted or r["budget"] is None:
            groups[(r["label"], None)].append(r)
            continue
        ladder = sorted({*budgets, r["budget"]}) if curves is not None else [r["budget"]]
        for b in scoring.reported_rungs(r["budget"], own, budgeted, ladder):
            groups[(r["label"], b)].append(r)
    out = []
    for (label, rung), group in groups.items():
        values = np.array([_values_at(r, rung, curves) for r in group], dtype=np.float64)
        ok = [r for r in group if r["status"] == "ok"]
        times = np.array([r["wall_time"] for r in ok])
        s = scoring.score_entry(
            [r["target_id"] for r in group],
            [r["optimum"] if r["optimum"] is not None else math.nan for r in group],
            values[:, 0],
            values[:, 1],
            values[:, 2],
            _length(group[0]["task"], group[0]["split"]),
            evals_success=values[:, 3] if curves is not None else None,
            evals_solved=values[:, 4] if curves is not None else None,
            rung=rung,
            n_resamples=scoring.SUMMARY_N_RESAMPLES,
            batch=None,
        )
        information, amortised, _, _ = facts[label]
        out.append(
            {
                "label": label,
                "budget": rung,
                "information": information + (" (amortised)" if amortised else ""),
                "trials": len(ok),
                "failed": len(group) - len(ok),
                "targets": s.targets,
                "median": s.fitness.median,
                "iqm": s.fitness.iqm,
                "ci": s.fitness.ci,
                "log10_ratio": s.log_ratio.median,
                "success": s.success,
                "solved": s.solved,
                "rms_mm": s.rms_mm,
                "tip_deg": s.tip_deg,
                "evals_to_success": s.evals_to_success,
                "evals_to_solved": s.evals_to_solved,
                "evaluations": float(np.median([r["evaluations"] for r in ok])) if ok else None,
                "time_mean": float(times.mean()) if times.size else None,
                "time_total": float(times.sum()) if times.size else None,
            }
        )

    def key(s: dict) -> tuple:
        lr, f = s["log10_ratio"], s["iqm"]
        return (s["budget"] is None, s["budget"] or 0, lr is None, lr or 0.0, f is None,
                f or 0.0, s["label"])  # fmt: skip

    out.sort(key=key)
    return out


# --- protocol 3 ----------------------------------------------------------------------------------


def _seen_results(task: Any, split: str, rows: list[dict]) -> dict[str, float]:
    """The fitness each ``ok`` trial's method saw of its result, by key: recomputed from its
    coefficients on the reading of a noisy task (the truth's fitness otherwise)."""
    from contirob_gym.protocols.protocol3.scoring import score_trials

    ok = [r for r in rows if r["status"] == "ok"]
    if not ok:
        return {}
    s = score_trials(
        task,
        split,
        [r["target_id"] for r in ok],
        [r["fitness"] for r in ok],
        [r["mse1"] for r in ok],
        [r["mse2"] for r in ok],
        np.array([json.loads(r["coeffs"]) for r in ok], dtype=np.float64),
        np.array([r["evaluations"] for r in ok]),
        [r["optimum"] for r in ok],
    )
    return {r["key"]: float(v) for r, v in zip(ok, s.objective, strict=True)}


def _summarise_v3(
    rows: list[dict], curves: Mapping[str, list] | None, budgets: Sequence[int]
) -> list[dict]:
    from contirob_gym.protocols.protocol3.board import Trial, rank, rung_rows
    from contirob_gym.protocols.protocol3.tasks import TASKS

    if not rows:
        return []
    task = TASKS[rows[0]["task"]]
    split = rows[0]["split"]
    seen = _seen_results(task, split, rows) if curves is None else {}
    by_label: dict[str, list[Trial]] = defaultdict(list)
    for r in rows:
        _, _, budgeted, own = _method_facts(r)
        ok = r["status"] == "ok"
        curve = None if curves is None else curves.get(r["key"])
        if ok and curve is None:  # no curve given: the result at the trial's own budget
            curve = [(r["evaluations"], seen[r["key"]], r["mse1"], r["mse2"])]
        by_label[r["label"]].append(
            Trial(
                label=r["label"],
                method=r["method"],
                target_id=r["target_id"],
                status=r["status"],
                budget=r["budget"],
                own_budget=own,
                budgeted=budgeted,
                optimum=r["optimum"] if ok else math.nan,
                evaluations=r["evaluations"],
                curve=[tuple(p) for p in curve] if ok and curve else [],
            )
        )
    ladder = sorted({*budgets, *(r["budget"] for r in rows if r["budget"] is not None)})
    if curves is None:
        ladder = sorted({r["budget"] for r in rows if r["budget"] is not None})
    out = []
    for rung in ladder:
        at = [row for label in sorted(by_label)
              if (row := rung_rows(task, split, by_label[label], rung)) is not None]  # fmt: skip
        for b in rank(at) if at else []:
            out.append(
                {
                    "label": b.label,
                    "budget": rung,
                    "rank": b.rank,
                    "information": b.information + (" (amortised)" if b.amortised else ""),
                    "trials": b.trials,
                    "failed": b.failed,
                    "targets": b.targets,
                    "log10_ratio": b.median,
                    "ci": b.ci,
                    "success": b.success,
                    "solved": b.solved,
                    "rms_mm": b.rms_mm,
                    "floor_rms_mm": b.floor_rms_mm,
                    "evaluations": b.evaluations,
                }
            )
    return out


# --- public --------------------------------------------------------------------------------------


def summarise(
    rows: list[dict],
    *,
    protocol: int = 1,
    curves: Mapping[str, list] | None = None,
    budgets: Sequence[int] | None = None,
) -> list[dict]:
    """One dict per (label, budget) with the aggregate statistics.

    Parameters
    ----------
    rows : list of dict
        Trial rows of a run (:meth:`RunStore.trials`).
    protocol : {1, 2, 3}
        The run's benchmark protocol (the layout of the module docstring).
    curves : mapping, optional
        Protocols 2 and 3: best-so-far curve per trial key (:func:`read_curves`), to read every
        rung of ``budgets``; without it each trial is scored at its own budget only.
    budgets : sequence of int, optional
        Protocols 2 and 3: the rungs (default :data:`contirob_gym.scoring.BUDGETS`; each trial's own
        budget is added).
    """
    if protocol == 1:
        return _summarise_v1(rows)
    if protocol == 3:
        return _summarise_v3(rows, curves, tuple(budgets or scoring.BUDGETS))
    if protocol != 2:
        raise ValueError(f"protocol must be 1, 2 or 3, got {protocol!r}")
    return _summarise_v2(rows, curves, tuple(budgets or scoring.BUDGETS))


def results_table(
    rows: list[dict],
    *,
    protocol: int = 1,
    curves: Mapping[str, list] | None = None,
    budgets: Sequence[int] | None = None,
) -> str:
    """Markdown results table (no timings: identical across executors and reruns); the
    arguments are those of :func:`summarise`."""
    stats = summarise(rows, protocol=protocol, curves=curves, budgets=budgets)
    if protocol == 1:
        head = ("| method | budget | trials | failed | median MSE1+MSE2 | IQM | 95% CI of IQM "
                "| median excess | score (IQM) | median evals |")  # fmt: skip
        lines = [head, "|" + "---|" * 10]
        for s in stats:
            budget = "ref (none)" if s["budget"] is None else str(s["budget"])
            lines.append(
                f"| {s['label']} | {budget} | {s['trials']} | {s['failed']} "
                f"| {_fmt(s['median'])} | {_fmt(s['iqm'])} | {_ci_text(s['ci'])} "
                f"| {_fmt(s['excess'])} | {_fmt(s['score'], '.3f')} "
                f"| {_fmt(s['evaluations'], '.0f')} |"
            )
        return "\n".join(lines)
    if protocol == 3:
        return _table_v3(stats)
    head = ("| method | budget | trials | failed | targets | information | median MSE1+MSE2 "
            "| IQM [95% CI over targets] | median log10(f/opt) | success | solved | RMS mm "
            "| tip ° | evals to success | evals to solved |")  # fmt: skip
    lines = [head, "|" + "---|" * 15]
    for s in stats:
        budget = "ref (none)" if s["budget"] is None else str(s["budget"])
        pct = {k: "-" if s[k] is None else f"{100 * s[k]:.0f}%" for k in ("success", "solved")}
        ci = "" if s["ci"] is None else " " + _ci_text(s["ci"])
        lines.append(
            f"| {s['label']} | {budget} | {s['trials']} | {s['failed']} | {s['targets']} "
            f"| {s['information']} | {_fmt(s['median'])} | {_fmt(s['iqm'])}{ci} "
            f"| {_fmt(s['log10_ratio'], '.2f')} | {pct['success']} | {pct['solved']} "
            f"| {_fmt(s['rms_mm'])} | {_fmt(s['tip_deg'])} | {_runs(s['evals_to_success'])} "
            f"| {_runs(s['evals_to_solved'])} |"
        )
    return "\n".join(lines)


def _table_v3(stats: list[dict]) -> str:
    head = ("| # | method | budget | trials | failed | targets | information "
            "| median log10(f/f*) [95% CI] | success | solved | RMS mm | reference RMS mm "
            "| evaluations |")  # fmt: skip
    lines = [head, "|" + "---|" * 13]
    for s in stats:
        pct = {k: "-" if s[k] is None else f"{100 * s[k]:.0f}%" for k in ("success", "solved")}
        ci = "" if s["ci"] is None else f" [{s['ci'][0]:.2f}, {s['ci'][1]:.2f}]"
        lines.append(
            f"| {s['rank']} | {s['label']} | {s['budget']} | {s['trials']} | {s['failed']} "
            f"| {s['targets']} | {s['information']} | {_fmt(s['log10_ratio'], '.2f')}{ci} "
            f"| {pct['success']} | {pct['solved']} | {_fmt(s['rms_mm'])} "
            f"| {_fmt(s['floor_rms_mm'])} | {_fmt(s['evaluations'], '.0f')} |"
        )
    return "\n".join(lines)


def timing_table(rows: list[dict], **_ignored: object) -> str:
    """Markdown table of wall time per trial and in total, per method and trial budget (the
    same for both protocols; keyword arguments of :func:`results_table` are accepted)."""
    lines = ["| method | mean s/trial | total s |", "|---|---|---|"]
    for s in _summarise_v1(rows):
        lines.append(
            f"| {s['label']} | {_fmt(s['time_mean'], '.4f')} | {_fmt(s['time_total'], '.2f')} |"
        )
    return "\n".join(lines)
