"""Protocol 3's leaderboard: per task ``leaderboards/protocol3/<task>.md`` and ``.csv``, an index.

Every protocol-3 raw file (:mod:`~contirob_gym.protocols.protocol3.raw`) in
``leaderboards/raw/protocol3/`` feeds the page of its task. Per rung of the budget ladder
(:data:`RUNGS`: 20, 50, 200, 1000 evaluations) one table ranks every budgeted method label
together, whatever its information class:

- **values at a rung** are read off each trial's best-so-far curve (the last point at
  ``<= rung`` evaluations), or taken at the trial's own budget for a method whose settings fix
  it (reported at that rung only); the optimisation score is read off the curve of the fitness
  the method *saw* (:func:`~contirob_gym.protocols.protocol3.raw.seen_curve`), so a noisy task's
  reading score is known at every rung of one trial;
- **scores** are :func:`~contirob_gym.protocols.protocol3.scoring.score_trials`' (ratio with the
  1e-9 floor, success against the reference, solved relative to the task's own optimum or, on a
  noisy task, to the estimation floor); a trial with no point at the rung scores nothing, and
  counts as neither successful nor solved;
- **aggregates** are over targets: a target's trials (repeats, training seeds) are combined
  first (median of scores and errors, mean of the success / solved indicators), then the median
  (the mean for fractions) over targets;
- **ranks** are :func:`~contirob_gym.protocols.protocol3.ranking.rank_rows`' (medians within 0.1
  decade with overlapping bootstrap intervals share a rank);
- **tuned rows** (:func:`tuned_rung`) are shown at the rung they were tuned at only;
- **training cost** of amortised rows: env steps for a policy (RL), the measured evaluations of
  the reference optima they learn from (:mod:`~contirob_gym.protocols.protocol3.labels`) for the
  other amortised methods, a Jacobian charged protocol 3's cost at the task's ``K``
  (:func:`jacobian_cost`), and that cost amortised over the task's test targets.

Every statistic is rounded (:mod:`contirob_gym.leaderboard.precision`: log ratios to 9 decimal
places, the rest to 10 significant digits) before it is ranked or written, and the text depends
only on the raw files and the protocol's data files (no clock, no machine, no absolute path), so
the pages regenerate byte for byte on any CPU (docs/design.md §6). :func:`generate` writes or
checks them; :func:`export` adds a run's raw file.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import sqlite3
from collections import defaultdict
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from contirob_gym import scoring as protocol2
from contirob_gym.leaderboard._common import RawFile, RawResultsError, distinct_trials
from contirob_gym.leaderboard._common import format_g as _g
from contirob_gym.leaderboard.precision import rounded
from contirob_gym.leaderboard.raw import format_value
from contirob_gym.protocols.protocol3 import ranking, raw
from contirob_gym.protocols.protocol3.scoring import (
    FLOOR,
    SOLVED_FACTOR,
    score_trials,
    scores_estimation,
)
from contirob_gym.tasks import Task

__all__ = [
    "CSV_COLUMNS",
    "INDEX",
    "RUNGS",
    "BoardRow",
    "TaskBoard",
    "Trial",
    "build",
    "export",
    "generate",
    "jacobian_cost",
    "label_costs",
    "leaderboard",
    "rung_rows",
    "texts",
    "tuned_rung",
]

#: The budget ladder (docs/design.md §5).
RUNGS: tuple[int, ...] = (20, 50, 200, 1000)
#: Rungs whose rows tied for first the index lists.
INDEX_RUNGS: tuple[int, ...] = (200, 1000)
#: The index page's name in the protocol-3 folder.
INDEX = "README.md"
#: Folders, relative to the leaderboards root.
RAW_DIR = Path("raw") / "protocol3"
PAGE_DIR = Path("protocol3")
#: The repository root (method config paths in a run's config are relative to it).
REPO_ROOT = Path(__file__).resolve().parents[3]
COMMAND = "contirob leaderboard"


# --- the protocol's costs -------------------------------------------------------------------------


def jacobian_cost(K: int) -> int:
    """Protocol 3's charge of one residual Jacobian at ``K`` modes per axis, in evaluations.

    The one place the board reads it: :func:`contirob_gym.protocols.protocol3.costs.jacobian_cost`
    (the per-K table frozen with the protocol) where that module exists, else the frozen
    ``contirob_gym.kinematics.JACOBIAN_COST`` of protocols 1 and 2.
    """
    try:
        from contirob_gym.protocols.protocol3.costs import jacobian_cost as by_k
    except ImportError:
        from contirob_gym.kinematics import JACOBIAN_COST

        return int(JACOBIAN_COST)
    return int(by_k(K))


def _jacobian_costs() -> dict[int, int]:
    try:
        from contirob_gym.protocols.protocol3.costs import JACOBIAN_COST_BY_K
    except ImportError:
        return {K: jacobian_cost(K) for K in (3, 5)}
    return {int(K): int(v) for K, v in JACOBIAN_COST_BY_K.items()}


def label_costs() -> tuple[dict | None, str]:
    """The measured label costs (:func:`~contirob_gym.protocols.protocol3.labels.load_label_costs`)
    and a note: ``(None, why)`` while the data file is missing."""
    from contirob_gym.protocols.protocol3.labels import LABEL_COSTS, load_label_costs

    try:
        return load_label_costs(), ""
    except FileNotFoundError:
        name = f"contirob_gym/data/{LABEL_COSTS.name}"
        return None, (
            f"label costs not measured yet ({name} is missing; `python -m "
            "contirob_gym.protocols.protocol3.labels --build`): the label-learning rows' "
            "training cost is shown as unknown"
        )


# --- trials and rungs -----------------------------------------------------------------------------


@dataclass(frozen=True)
class Trial:
    """One trial as the board scores it.

    Attributes
    ----------
    label, method, target_id, status : str
        Its method label and registry name, target, ``"ok"`` or ``"failed"``.
    budget : int or None
        The trial's budget (``None``: an unbudgeted reference).
    own_budget, budgeted : bool
        Whether the settings fix the budget; whether the method is budgeted.
    optimum : float
        The truth's reference optimum recorded with it (``nan`` when failed).
    evaluations : int
        Evaluations used.
    curve : list of (int, float, float, float)
        ``(evaluations, seen fitness, truth MSE1, truth MSE2)`` per improvement (empty when
        failed).
    """

    label: str
    method: str
    target_id: str
    status: str
    budget: int | None
    own_budget: bool
    budgeted: bool
    optimum: float
    evaluations: int
    curve: list[tuple[int, float, float, float]]

    @classmethod
    def from_raw(cls, row: dict) -> Trial:
        """From a row of :func:`~contirob_gym.protocols.protocol3.raw.read_raw`."""
        ok = row["status"] == "ok"
        return cls(
            label=row["label"],
            method=row["method"],
            target_id=row["target_id"],
            status=row["status"],
            budget=row["budget"],
            own_budget=bool(row["own_budget"]),
            budgeted=bool(row["budgeted"]),
            optimum=row["optimum"] if ok else math.nan,
            evaluations=int(row["evaluations"] or 0),
            curve=raw.seen_curve(row) if ok else [],
        )


@dataclass(frozen=True)
class BoardRow:
    """One method label at one rung, every statistic rounded (``None``: no value).

    ``median`` and ``ci`` are the ranked score (median over targets of the per-target median
    ``log10_ratio``, its bootstrap interval); ``success`` and ``solved`` fractions in [0, 1];
    ``rms_mm`` median RMS backbone error against the truth; ``floor_rms_mm`` the median RMS of the
    solved reference (estimation floor on a noisy task, optimum on a noise-free one);
    ``evaluations`` median evaluations used by the rung.
    """

    label: str
    rung: int
    information: str
    amortised: bool
    trials: int
    failed: int
    targets: int
    median: float | None
    ci: tuple[float, float] | None
    success: float | None
    solved: float | None
    rms_mm: float | None
    floor_rms_mm: float | None
    evaluations: float | None
    rank: int = 0
    train_evaluations: float | None = None
    train_unit: str = ""
    train_seconds: float | None = None
    train_per_target: float | None = None
    per_target: dict[str, float] = field(default_factory=dict, compare=False, repr=False)


def _fraction(targets: list[str], values: np.ndarray) -> float | None:
    per = protocol2.per_target(targets, values, combine="mean")
    return rounded(float(np.mean(list(per.values())))) if per else None


def _median(targets: list[str], values: np.ndarray) -> float | None:
    per = protocol2.per_target(targets, values)
    return rounded(float(np.median(list(per.values())))) if per else None


def rung_rows(task: Task, split: str, trials: Sequence[Trial], rung: int) -> BoardRow | None:
    """The unranked statistics of one label's trials at ``rung`` (``None``: nothing to report).

    A trial is reported at ``rung`` when its budget is ``>= rung`` (its own budget, when the
    settings fix it, must equal ``rung``), as in protocol 2
    (:func:`contirob_gym.scoring.reported_rungs`).
    """
    group = [
        t
        for t in trials
        if t.budgeted and rung in protocol2.reported_rungs(t.budget, t.own_budget, True, (rung,))
    ]
    if not group:
        return None
    from contirob_gym.benchmark.protocol import get_method

    info = get_method(group[0].method)
    n = len(group)
    seen = np.full(n, np.nan)
    m1 = np.full(n, np.nan)
    m2 = np.full(n, np.nan)
    for i, t in enumerate(group):
        point = protocol2.point_at(t.curve, rung) if t.status == "ok" else None
        if point is not None:
            seen[i], m1[i], m2[i] = point[1:]
    opt = np.array([t.optimum for t in group])
    has = ~np.isnan(seen)
    ids = [t.target_id for t in group]
    k = int(has.sum())
    empty = np.zeros(0)
    s = (
        score_trials(
            task,
            split,
            [ids[i] for i in np.flatnonzero(has)],
            (m1 + m2)[has],
            m1[has],
            m2[has],
            np.zeros((k, 2 * task.K)),
            np.zeros(k, dtype=np.int64),
            opt[has],
            seen_fitness=seen[has],
        )
        if k
        else None
    )

    def spread(name: str, fill: float) -> np.ndarray:
        out = np.full(n, fill, dtype=np.float64)
        out[has] = empty if s is None else getattr(s, name)
        return out

    log_ratio = spread("log_ratio", np.nan)
    per = protocol2.per_target(ids, log_ratio)
    median, ci = ranking.summarise(np.array([per[k] for k in sorted(per, key=str)]))
    used = np.array([min(t.evaluations, rung) for t in group if t.status == "ok"], dtype=float)
    return BoardRow(
        label=group[0].label,
        rung=rung,
        information=info.information,
        amortised=info.amortised,
        trials=sum(t.status == "ok" for t in group),
        failed=sum(t.status != "ok" for t in group),
        targets=len(set(ids)),
        median=median,
        ci=ci,
        success=_fraction(ids, spread("success", 0.0)),
        solved=_fraction(ids, spread("solved", 0.0)),
        rms_mm=_median(ids, spread("rms_mm", np.nan)),
        floor_rms_mm=_median(ids, spread("floor_rms_mm", np.nan)),
        evaluations=rounded(float(np.median(used))) if used.size else None,
        per_target={str(k): float(v) for k, v in per.items()},
    )


def rank(rows: Sequence[BoardRow]) -> list[BoardRow]:
    """The rows of one rung with their shared ranks
    (:func:`~contirob_gym.protocols.protocol3.ranking.shared_ranks` on their rounded medians
    and intervals), sorted by rank, median, label."""
    by_label = {r.label: r for r in rows}
    ranked = ranking.shared_ranks(list(by_label), [r.median for r in rows], [r.ci for r in rows])
    return [_replace(by_label[r.label], rank=r.rank) for r in ranked]


def _replace(row: BoardRow, **changes: object) -> BoardRow:
    import dataclasses

    return dataclasses.replace(row, **changes)  # type: ignore[arg-type]


# --- tuned rows -----------------------------------------------------------------------------------


def _config_path(source: str) -> Path | None:
    """A method config's path from a run config's ``source`` (relative to the folder the run
    was started in, the repository root; an absolute path is re-rooted at its ``configs/``)."""
    parts = Path(os.path.normpath(source)).parts
    if "configs" in parts:
        k = len(parts) - 1 - parts[::-1].index("configs")
        return REPO_ROOT.joinpath(*parts[k:])
    path = Path(source)
    return path if path.is_absolute() else REPO_ROOT / path


def _study_budget(study: Path) -> int | None:
    """The ``budget`` user attribute of the Optuna study in ``study`` (read-only)."""
    conn = sqlite3.connect(f"{study.resolve().as_uri()}?mode=ro&immutable=1", uri=True)
    try:
        found = conn.execute(
            "SELECT value_json FROM study_user_attributes WHERE key = 'budget'"
        ).fetchall()
    except sqlite3.DatabaseError as exc:
        raise RawResultsError(f"{study}: not an Optuna study with a budget: {exc}") from None
    finally:
        conn.close()
    values = {json.loads(v[0]) for v in found}
    if len(values) > 1:
        raise RawResultsError(f"{study}: studies of different budgets {sorted(values)}")
    return int(values.pop()) if values else None


def tuned_rung(entry: dict) -> int | None:
    """The rung a method entry of a run config was tuned at, ``None`` for an untuned entry.

    The definition: an entry's ``tuned_at: <budget>`` where it carries one; else, when its
    method config was written by ``contirob tune`` (a ``<stem>.study.sqlite`` Optuna study
    beside ``<stem>.yaml``), the tuning budget recorded in the study (its ``budget`` user
    attribute); else the entry is untuned and shown at every rung.
    """
    if entry.get("tuned_at") is not None:
        return int(entry["tuned_at"])
    source = entry.get("source")
    if not source:
        return None
    path = _config_path(str(source))
    if path is None:
        return None
    study = path.with_name(path.name.removesuffix(".yaml") + ".study.sqlite")
    return _study_budget(study) if study.is_file() else None


def _tuned(files: Sequence[RawFile]) -> dict[str, int]:
    out: dict[str, int] = {}
    for f in files:
        for inv in f.invocations:
            config = yaml.safe_load(inv.get("config") or "") or {}
            for entry in config.get("methods") or []:
                rung = tuned_rung(entry)
                if rung is not None:
                    out[str(entry["label"])] = rung
    return out


# --- one task's board -----------------------------------------------------------------------------


@dataclass
class TaskBoard:
    """A task's ranked rows per rung, what the page says about them, and its raw files."""

    task: Task
    split: str
    files: list[RawFile]
    rungs: dict[int, list[BoardRow]]
    tuned: dict[str, int]
    notes: list[str]
    recorded_jacobian_cost: int
    test_targets: int

    def tied_for_first(self, rung: int) -> list[str]:
        """Labels of every row of rank 1 at ``rung``."""
        return sorted(
            r.label for r in self.rungs.get(rung, []) if r.rank == 1 and r.median is not None
        )


def _training(
    row: BoardRow, raws: list[dict], task: Task, costs: dict | None, n_targets: int
) -> BoardRow:
    from contirob_gym.benchmark.protocol import get_method

    info = get_method(raws[0]["method"])
    if not info.amortised:
        return row
    if info.cls.kind == "policy":
        steps = raws[0]["train_evaluations"]
        secs = rounded(raws[0]["train_seconds"])
        per = None if steps is None else rounded(steps / n_targets)
        return _replace(row, train_evaluations=steps, train_unit="env steps", train_seconds=secs,
                        train_per_target=per)  # fmt: skip
    secs = rounded(raws[0]["train_seconds"])
    if costs is None:
        return _replace(row, train_unit="label evaluations", train_seconds=secs)
    key = f"{task.dataset}/{task.robot}/K{task.K}/train"
    if key not in costs:
        return _replace(row, train_evaluations=0.0, train_unit="label evaluations (none)",
                        train_seconds=secs, train_per_target=0.0)  # fmt: skip
    total = rounded(costs[key].evaluations(jacobian_cost(task.K)))
    per = None if total is None else rounded(total / n_targets)
    return _replace(row, train_evaluations=total, train_unit="label evaluations",
                    train_seconds=secs, train_per_target=per)  # fmt: skip


def build(task_name: str, files: list[RawFile]) -> TaskBoard:
    """Score, rank and annotate one task's raw files.

    Raises
    ------
    RawResultsError
        Files of different splits, or copies of one trial that differ.
    """
    from contirob_gym.leaderboard.raw_v2 import SAME_TRIAL
    from contirob_gym.protocols.protocol3.tasks import TASKS

    task = TASKS[task_name]
    splits = {f.rows[0]["split"] for f in files}
    if len(splits) != 1:
        raise RawResultsError(f"{task_name}: raw files of several splits {sorted(splits)}")
    split = splits.pop()
    rows = [r for _, r in distinct_trials(files, (*SAME_TRIAL, "coeffs", "curve", "seen"))]
    by_label: dict[str, list[dict]] = defaultdict(list)
    for r in rows:
        by_label[r["label"]].append(r)
    tuned = _tuned(files)
    costs, note = label_costs()
    notes = [note] if note else []
    n_targets = len(task.targets("test"))
    out: dict[int, list[BoardRow]] = {}
    for rung in RUNGS:
        at: list[BoardRow] = []
        for label in sorted(by_label):
            if label in tuned and tuned[label] != rung:
                continue
            trials = [Trial.from_raw(r) for r in by_label[label]]
            row = rung_rows(task, split, trials, rung)
            if row is not None:
                at.append(_training(row, by_label[label], task, costs, n_targets))
        if at:
            out[rung] = rank(at)
    for label, rung in sorted(tuned.items()):
        if label in by_label and rung not in out:
            notes.append(f"`{label}` was tuned at {rung} evaluations, a rung no trial reached")
    recorded = {int(r["jacobian_cost"]) for r in rows}
    return TaskBoard(task, split, files, out, tuned, notes, max(recorded), n_targets)


# --- text -----------------------------------------------------------------------------------------


def _pct(v: float | None) -> str:
    return "—" if v is None else f"{100 * v:.0f}%"


def _score(r: BoardRow) -> str:
    if r.median is None:
        return "—"
    ci = "" if r.ci is None else f" [{r.ci[0]:.2f}, {r.ci[1]:.2f}]"
    return f"{r.median:.2f}{ci}"


def _train_text(r: BoardRow) -> tuple[str, str]:
    if not r.amortised:
        return "—", "—"
    parts = []
    if r.train_evaluations is not None:
        parts.append(f"{r.train_evaluations:,.0f} {r.train_unit}")
    else:
        parts.append(f"unknown {r.train_unit}".strip())
    if r.train_seconds is not None:
        parts.append(f"{r.train_seconds:.4g} s")
    v = r.train_per_target
    per = "unknown" if v is None else f"{v:,.0f}" if v >= 10 else f"{v:.3g}"
    return ", ".join(parts), per


def _info(r: BoardRow) -> str:
    return r.information + (" (amortised)" if r.amortised else "")


def _table(rows: list[BoardRow], board: TaskBoard) -> list[str]:
    noisy = scores_estimation(board.task)
    score = "median log10(f/f*) on the reading [95% CI]" if noisy else "median log10(f/f*) [95% CI]"
    success = "success (reading)" if noisy else "success"
    head = ["#", "method", "information", "trials / targets", "failed", score, success]
    head += ["est. RMS mm (truth)", "est. solved"] if noisy else ["RMS mm", "solved"]
    head += ["evaluations", "training cost", "training evals / test target"]
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cost, per = _train_text(r)
        label = r.label + (f" (tuned at {board.tuned[r.label]})" if r.label in board.tuned else "")
        cells = [str(r.rank), label, _info(r), f"{r.trials} / {r.targets}", str(r.failed),
                 _score(r), _pct(r.success), _g(r.rms_mm), _pct(r.solved),
                 _g(r.evaluations, ".4g"), cost, per]  # fmt: skip
        out.append("| " + " | ".join(cells) + " |")
    if noisy:
        floors = [r.floor_rms_mm for r in rows if r.floor_rms_mm is not None]
        floor = floors[0] if floors else None
        out += [
            "",
            f"Estimation floor (the in-box optimum of each reading, scored on the truth): "
            f"median RMS {_g(floor)} mm; solved = RMS within {SOLVED_FACTOR:g} x the floor's.",
        ]
    return out


def _relative(path: Path, root: Path) -> str:
    return os.path.relpath(path, root / PAGE_DIR).replace(os.sep, "/")


def render_task(board: TaskBoard, root: Path) -> str:
    """The Markdown page of one task."""
    t = board.task
    noisy = scores_estimation(t)
    costs = ", ".join(f"K = {K}: {v}" for K, v in sorted(_jacobian_costs().items()))
    lines = [
        f"<!-- Generated by `{COMMAND}` from raw/protocol3/*.csv.gz: do not edit. -->",
        f"# {t.name} leaderboard ({raw.PROTOCOL})",
        "",
        f"**Generated file: do not edit.** `{COMMAND}` regenerates it byte for byte from the raw "
        f"results in `leaderboards/{RAW_DIR.as_posix()}/`. Index: [README.md](README.md).",
        "",
        "## Protocol",
        "",
        f"- **Protocol**: `{raw.PROTOCOL}` (each trial's method isolated in a worker process).",
        f"- **Task**: `{t.name}`, K = {t.K} modes per axis, dataset `{t.dataset}`, split "
        f"`{board.split}` ({board.test_targets} test shapes); "
        + ("noisy readings: optimisation and estimation scored apart." if noisy else "noise-free."),
        f"- **Jacobian cost** (evaluations per residual Jacobian, per K): {costs}.",
    ]
    if board.recorded_jacobian_cost != jacobian_cost(t.K):
        lines.append(
            f"  The runs of this page charged {board.recorded_jacobian_cost} per Jacobian "
            "(their raw files' `jacobian_cost`)."
        )
    lines += [
        f"- **Score**: log10((f + {FLOOR:g}) / (f* + {FLOOR:g})), f the fitness the method saw at "
        "the rung, f* "
        + ("the in-box optimum of the target's reading" if noisy else "the dataset's optimum")
        + "; success: f ≤ 2 f* + 1e-09; solved: RMS backbone error (truth) within "
        f"{SOLVED_FACTOR:g} x " + ("the estimation floor's" if noisy else "the optimum's") + ".",
        "- **Ranking**: median over targets (each target's trials combined first) with its 95% "
        "bootstrap CI resampling targets; rows whose medians differ by less than "
        f"{ranking.TOLERANCE:g} decade with overlapping CIs share a rank (#).",
        "- **Tuned rows** are shown at their tuned rung only. **Training cost** of amortised "
        "rows: env steps (RL) or the measured evaluations of the labels they learn from, and "
        "that cost per test target.",
        "- **Raw files**:",
    ]
    for f in board.files:
        rel = _relative(f.path, root)
        commands = list(dict.fromkeys(inv["command"] for inv in f.invocations)) or ["-"]
        lines.append(f"  - [`{rel}`]({rel}): {len(f.rows)} trials; command "
                     + "; ".join(f"`{c}`" for c in commands))  # fmt: skip
    for note in board.notes:
        lines.append(f"- **Note**: {note}.")
    for rung, rows in board.rungs.items():
        lines += ["", f"## Budget {rung} evaluations", "", *_table(rows, board)]
    return "\n".join(lines) + "\n"


#: Columns of a task's CSV.
CSV_COLUMNS = (
    "task", "budget", "rank", "label", "information", "amortised", "tuned_at", "trials",
    "targets", "failed", "median_log10_ratio", "ci_low", "ci_high", "success", "solved",
    "rms_mm", "floor_rms_mm", "evaluations", "train_evaluations", "train_unit",
    "train_seconds", "train_evaluations_per_target",
)  # fmt: skip


def csv_text(board: TaskBoard) -> str:
    """The CSV of one task: one line per (rung, row), every value as on the page, rounded."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    for rung, rows in board.rungs.items():
        for r in rows:
            lo, hi = r.ci if r.ci is not None else (None, None)
            values = [board.task.name, rung, r.rank, r.label, r.information, r.amortised,
                      board.tuned.get(r.label), r.trials, r.targets, r.failed, r.median, lo, hi,
                      r.success, r.solved, r.rms_mm, r.floor_rms_mm, r.evaluations,
                      r.train_evaluations, r.train_unit or None, r.train_seconds,
                      r.train_per_target]  # fmt: skip
            w.writerow([format_value(v) for v in values])
    return buf.getvalue()


def render_index(boards: dict[str, TaskBoard]) -> str:
    """The index: per task, every row tied for first at 200 and 1000 evaluations."""
    lines = [
        f"<!-- Generated by `{COMMAND}` from raw/protocol3/*.csv.gz: do not edit. -->",
        f"# Leaderboards, protocol 3 ({raw.PROTOCOL})",
        "",
        f"**Generated file: do not edit.** `{COMMAND}` regenerates it. Rows tied for first "
        f"share rank 1 (medians within {ranking.TOLERANCE:g} decade, overlapping 95% CIs); every "
        "one of them is listed. The frozen protocols' pages: [../README.md](../README.md).",
        "",
        "| task | " + " | ".join(f"tied for first at {b}" for b in INDEX_RUNGS) + " |",
        "|---|" + "---|" * len(INDEX_RUNGS),
    ]
    for name in sorted(boards):
        b = boards[name]
        cells = [", ".join(f"`{x}`" for x in b.tied_for_first(rung)) or "—" for rung in INDEX_RUNGS]
        lines.append(f"| [{name}]({name}.md) | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


# --- files ----------------------------------------------------------------------------------------


def texts(root: str | Path = "leaderboards") -> dict[Path, str]:
    """Text of every protocol-3 file from ``<root>/raw/protocol3/*.csv.gz`` (and ``*.csv``):
    ``<root>/protocol3/<task>.md`` and ``.csv`` and the index; empty without raw files.

    Raises
    ------
    RawResultsError
        A malformed raw file (named as ``file:line``).
    """
    root = Path(root)
    paths = sorted({*(root / RAW_DIR).glob("*.csv.gz"), *(root / RAW_DIR).glob("*.csv")})
    if not paths:
        return {}
    by_task: dict[str, list[RawFile]] = defaultdict(list)
    for path in paths:
        f = raw.read_raw(path)
        by_task[f.rows[0]["task"]].append(f)
    out: dict[Path, str] = {}
    boards = {}
    for name in sorted(by_task):
        board = build(name, by_task[name])
        boards[name] = board
        out[root / PAGE_DIR / f"{name}.md"] = render_task(board, root)
        out[root / PAGE_DIR / f"{name}.csv"] = csv_text(board)
    out[root / PAGE_DIR / INDEX] = render_index(boards)
    return out


def generate(
    root: str | Path = "leaderboards", check: bool = False
) -> tuple[list[Path], list[str]]:
    """Write protocol 3's pages, or check them.

    Returns
    -------
    (written, problems)
        Files written (none with ``check``), and with ``check`` every stale or missing file,
        and every page in ``<root>/protocol3`` that no raw file generates, named.

    Raises
    ------
    RawResultsError
        A malformed raw file.
    """
    want = texts(root)
    written: list[Path] = []
    problems: list[str] = []
    for path, text in want.items():
        if check:
            if not path.is_file():
                problems.append(f"{path} is missing")
            elif path.read_text(encoding="utf-8") != text:
                problems.append(f"{path} is stale")
        else:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text, encoding="utf-8")
            written.append(path)
    pages = Path(root) / PAGE_DIR
    if pages.is_dir():
        for path in sorted([*pages.glob("*.md"), *pages.glob("*.csv")]):
            if path not in want:
                problems.append(f"{path} has no raw results (its raw file was removed?)")
    return written, problems


def leaderboard(
    root: str | Path = "leaderboards", check: bool = False, echo: Callable[[str], None] = print
) -> int:
    """What ``contirob leaderboard [--check]`` does for protocol 3: :func:`generate`, each file
    written or problem reported through ``echo``; 1 when ``check`` finds a problem, else 0."""
    written, problems = generate(root, check)
    for path in written:
        echo(f"wrote {path}")
    for why in problems:
        echo(f"{COMMAND}: protocol 3: {why}; run `{COMMAND}`")
    return 1 if problems else 0


def export(run_dir: str | Path, out: str | Path = "leaderboards", name: str | None = None) -> Path:
    """Export a protocol-3 run folder into ``<out>/raw/protocol3/<run name>.csv.gz``.

    ``name``: stem of the file (default: the run config's ``name``).

    Raises
    ------
    contirob_gym.leaderboard.export.ExportError
        A run that is not protocol 3's, or one the raw rows refuse (message names the trial).
    """
    from contirob_gym.benchmark.store import RunStore
    from contirob_gym.leaderboard.export import ExportError

    run_dir = Path(run_dir)
    with RunStore(run_dir / "results.sqlite", readonly=True) as store:
        rows, invocations = raw.run_rows(run_dir, store)
    configs = [yaml.safe_load(inv["config"]) or {} for inv in invocations]
    protocols = {c.get("protocol") for c in configs}
    if protocols != {3}:
        raise ExportError(f"{run_dir}: a run of protocol(s) {sorted(map(str, protocols))}, not 3")
    stem = name or str(configs[-1].get("name") or run_dir.name)
    header = [f"{raw.PROTOCOL} raw results of run {stem!r}: one row per trial"]
    return raw.write_raw(Path(out) / RAW_DIR / f"{stem}.csv.gz", rows, header, invocations)
