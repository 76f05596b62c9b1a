"""Protocol 3's raw results: protocol 2's row per trial plus its coefficients and its curve.

A protocol-3 raw file is a protocol-2 raw file (:mod:`contirob_gym.leaderboard.raw_v2`: ``#``
comment lines, one JSON line per ``contirob run`` invocation, a header row, one row per trial
sorted by ``(label, config_hash, target_index, repeat)``, floats as ``repr``, booleans
``true``/``false``, missing values empty) whose rows also hold what docs/design.md §5 says a trial
records, so that any row can be re-evaluated (``contirob verify``,
:mod:`contirob_gym.protocols.protocol3.verify`):

- ``coeffs``: the trial's final coefficients, ``2K`` ``repr`` floats separated by spaces, flat
  layout ``(c_x0, .., c_x{K-1}, c_y0, .., c_y{K-1})``;
- ``curve``: its best-so-far curve against the truth, one ``evaluations fitness mse1 mse2``
  point per improvement of what the method saw (space-separated, ``repr`` floats, ``fitness =
  mse1 + mse2``), points separated by ``;``;
- ``seen``: on a task whose readings are noisy
  (:func:`~contirob_gym.protocols.protocol3.scoring.scores_estimation`), the fitness the method
  saw (its candidate's fitness on the reading) at each curve point, ``repr`` floats separated
  by spaces, non-increasing: what the optimisation score is read from at every rung
  (:func:`seen_curve`). Empty on a noise-free task, where the method sees the truth and the
  curve's own fitness is what it saw.

All three are empty on a ``failed`` row. The ``protocol`` column reads :data:`PROTOCOL`. A name
ending in ``.gz`` is written and read gzip-compressed (``mtime`` 0, so the bytes depend on the
rows only). Rows are exported from a run store (:func:`run_rows`: the protocol-2 columns by
:func:`contirob_gym.leaderboard.export_v2.trial_row`, the coefficients, the curve and the seen
fitness from the store's ``TrialResult``, whose protocol-3 curve carries the seen fitness in
place of the truth's, :class:`~contirob_gym.benchmark.runner.TrialResult`) and read back
strictly (:func:`read_raw`): every problem is a
:class:`~contirob_gym.leaderboard._common.RawResultsError` naming ``file:line``. Values
round-trip exactly.

This module checks the format (parsable values, ``2K`` coefficients, a curve of increasing
evaluation counts, one non-increasing seen value per curve point); whether the values are
*right* (re-evaluated coefficients, budget, a non-increasing curve ending at the fitness, the
dataset's optimum) is what ``contirob verify`` checks.
"""

from __future__ import annotations

import csv
import gzip
import io
import json
import math
from pathlib import Path
from typing import TYPE_CHECKING

from contirob_gym.leaderboard import raw_v2
from contirob_gym.leaderboard._common import (
    COMMENT,
    INVOCATION,
    RawFile,
    RawResultsError,
    trial_key,
)
from contirob_gym.leaderboard.raw import format_value, sort_key

if TYPE_CHECKING:
    from contirob_gym.benchmark.store import RunStore

__all__ = [
    "COLUMNS",
    "PROTOCOL",
    "format_coeffs",
    "format_curve",
    "parse_coeffs",
    "parse_curve",
    "parse_seen",
    "read_raw",
    "run_rows",
    "seen_curve",
    "write_raw",
]

#: The protocol's name in the ``protocol`` column.
PROTOCOL = "contirob-bench-v3"
#: Columns of a protocol-3 raw file: protocol 2's, then ``coeffs``, ``curve`` and ``seen``, then
#: ``error``.
COLUMNS: tuple[str, ...] = (*raw_v2.COLUMNS[:-1], "coeffs", "curve", "seen", "error")
#: Fields every row must give.
REQUIRED = raw_v2.REQUIRED
#: Fields an ``ok`` row must give.
OK_REQUIRED = (*raw_v2.OK_REQUIRED, "coeffs", "curve")


def format_coeffs(coeffs: list[float]) -> str:
    """The ``coeffs`` field: ``repr`` floats separated by spaces."""
    return " ".join(repr(float(c)) for c in coeffs)


def format_curve(curve: list[tuple[int, float, float, float]]) -> str:
    """The ``curve`` field: ``evaluations fitness mse1 mse2`` points separated by ``;``."""
    return ";".join(f"{int(n)} {float(f)!r} {float(m1)!r} {float(m2)!r}" for n, f, m1, m2 in curve)


def _float(text: str, what: str, where: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise RawResultsError(f"{where}: {what} must be a number, got {text!r}") from None
    if not math.isfinite(value):
        raise RawResultsError(f"{where}: {what} must be finite, got {text!r}")
    return value


def parse_coeffs(text: str, K: int, where: str) -> list[float]:
    """The coefficients of a ``coeffs`` field, checked to be ``2K`` finite numbers."""
    values = [_float(v, "coeffs", where) for v in text.split(" ")]
    if len(values) != 2 * K:
        raise RawResultsError(f"{where}: coeffs has {len(values)} values, expected 2K = {2 * K}")
    return values


def parse_curve(text: str, where: str) -> list[tuple[int, float, float, float]]:
    """The points of a ``curve`` field, checked: 4 values each, evaluations increasing from 1,
    fitness, mse1 and mse2 finite and ``>= 0``."""
    out: list[tuple[int, float, float, float]] = []
    for k, point in enumerate(text.split(";")):
        parts = point.split(" ")
        if len(parts) != 4:
            raise RawResultsError(
                f"{where}: curve point {k} has {len(parts)} values, expected "
                "'evaluations fitness mse1 mse2'"
            )
        try:
            n = int(parts[0])
        except ValueError:
            raise RawResultsError(
                f"{where}: curve point {k}: evaluations must be an integer, got {parts[0]!r}"
            ) from None
        f, m1, m2 = (_float(p, f"curve point {k}", where) for p in parts[1:])
        if min(f, m1, m2) < 0:
            raise RawResultsError(f"{where}: curve point {k} has a negative value")
        if n < 1 or (out and n <= out[-1][0]):
            raise RawResultsError(
                f"{where}: curve point {k}: evaluations {n} must be >= 1 and increase"
            )
        out.append((n, f, m1, m2))
    return out


def format_seen(seen: list[float]) -> str:
    """The ``seen`` field: ``repr`` floats separated by spaces."""
    return " ".join(repr(float(v)) for v in seen)


def parse_seen(text: str, n_points: int, where: str) -> list[float]:
    """The values of a ``seen`` field, checked: one finite value ``>= 0`` per curve point
    (``n_points``), non-increasing."""
    values = [_float(v, "seen", where) for v in text.split(" ")]
    if len(values) != n_points:
        raise RawResultsError(f"{where}: seen has {len(values)} values for {n_points} curve points")
    if min(values) < 0:
        raise RawResultsError(f"{where}: seen has a negative value")
    for k in range(1, len(values)):
        if values[k] > values[k - 1]:
            raise RawResultsError(
                f"{where}: seen increases at curve point {k} ({values[k - 1]!r} -> "
                f"{values[k]!r}): it is a best-so-far value"
            )
    return values


def seen_curve(row: dict) -> list[tuple[int, float, float, float]]:
    """The curve of an ``ok`` row with each point's fitness the one the method saw
    (``(evaluations, seen fitness, truth mse1, truth mse2)``): the ``seen`` values where the
    row has them, else the curve's own fitness (noise-free task)."""
    curve = row["curve"]
    seen = row.get("seen")
    if seen is None:
        return list(curve)
    return [(n, s, m1, m2) for (n, _, m1, m2), s in zip(curve, seen, strict=True)]


def _parse(col: str, text: str, where: str) -> object:
    if col in ("coeffs", "curve", "seen"):
        return text or None
    return raw_v2._parse(col, text, where)


def _check(row: dict, where: str, first: dict) -> None:
    for col in REQUIRED:
        if row[col] is None:
            raise RawResultsError(f"{where}: {col} is empty")
    if row["protocol"] != PROTOCOL:
        raise RawResultsError(f"{where}: protocol {row['protocol']!r} is not {PROTOCOL!r}")
    if row["status"] == "ok":
        for col in OK_REQUIRED:
            if row[col] is None:
                raise RawResultsError(f"{where}: an ok row needs {col}")
        row["coeffs"] = parse_coeffs(row["coeffs"], row["K"], where)
        row["curve"] = parse_curve(row["curve"], where)
        if row["seen"] is not None:
            row["seen"] = parse_seen(row["seen"], len(row["curve"]), where)
    elif row["status"] == "failed":
        fields = (*raw_v2.RESULT_FIELDS, "coeffs", "curve", "seen")
        given = [c for c in fields if row[c] is not None]
        if given:
            raise RawResultsError(f"{where}: a failed row has no result, but {given[0]} is given")
    else:
        raise RawResultsError(f"{where}: status must be 'ok' or 'failed', got {row['status']!r}")
    for col in raw_v2.FILE_FIELDS:
        if row[col] != first[col]:
            raise RawResultsError(
                f"{where}: {col} {row[col]!r} differs from the first row's {first[col]!r}: a raw "
                "file holds one run of one task"
            )


def _text(path: Path) -> str:
    if not path.is_file():
        raise RawResultsError(f"{path}: raw results file not found")
    try:
        if path.name.endswith(".gz"):
            with gzip.open(path, "rt", encoding="utf-8") as fh:
                return fh.read()
        return path.read_text(encoding="utf-8")
    except (OSError, EOFError, UnicodeDecodeError) as exc:
        raise RawResultsError(f"{path}: unreadable raw results file: {exc}") from None


def read_raw(path: str | Path) -> RawFile:
    """Read and check one protocol-3 raw file (``.csv`` or ``.csv.gz``).

    Returns
    -------
    RawFile
        Rows as dicts of typed values (``coeffs``: list of ``2K`` floats, ``curve``: list of
        ``(evaluations, fitness, mse1, mse2)``, ``seen``: list of floats, one per curve point,
        or ``None`` on a noise-free task; all ``None`` on a failed row) and the file line of
        every row.

    Raises
    ------
    RawResultsError
        The first problem, as ``file:line: what is wrong``.
    """
    path = Path(path)
    lines = _text(path).splitlines()
    invocations = []
    n = 0
    while n < len(lines) and lines[n].startswith("#"):
        if lines[n].startswith(INVOCATION):
            try:
                invocations.append(json.loads(lines[n][len(INVOCATION) :]))
            except json.JSONDecodeError as exc:
                raise RawResultsError(f"{path}:{n + 1}: invocation is not JSON: {exc}") from None
        n += 1
    if n == len(lines):
        raise RawResultsError(f"{path}:{n + 1}: no header row")
    reader = csv.reader(lines[n:])
    header = next(reader)
    if tuple(header) != COLUMNS:
        raise RawResultsError(
            f"{path}:{n + 1}: header {header} is not the {PROTOCOL} header {list(COLUMNS)}"
        )
    out = RawFile(path, [], invocations)
    first: dict | None = None
    seen: set[tuple] = set()
    for values in reader:
        line = n + reader.line_num
        where = f"{path}:{line}"
        if len(values) != len(COLUMNS):
            raise RawResultsError(f"{where}: {len(values)} fields, expected {len(COLUMNS)}")
        row = {c: _parse(c, v, where) for c, v in zip(COLUMNS, values, strict=True)}
        first = first or row
        _check(row, where, first)
        key = trial_key(row)
        if key in seen:
            raise RawResultsError(f"{where}: duplicate trial {key}")
        seen.add(key)
        out.rows.append(row)
        out.lines.append(line)
    if not out.rows:
        raise RawResultsError(f"{path}:{n + 2}: no trial rows")
    return out


def write_raw(
    path: str | Path, rows: list[dict], header: list[str], invocations: list[dict]
) -> Path:
    """Write a protocol-3 raw file (rows sorted; ``header``: comment lines; gzip for ``.gz``).

    ``rows`` hold ``coeffs`` as a list of floats, ``curve`` as a list of points and ``seen`` as
    a list of floats (or ``None``), as :func:`run_rows` gives them and :func:`read_raw` returns
    them.
    """
    path = Path(path)
    buf = io.StringIO()
    for line in header:
        buf.write(COMMENT + line.replace("\n", " ") + "\n")
    for inv in invocations:
        buf.write(INVOCATION + json.dumps(inv, sort_keys=True) + "\n")
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(COLUMNS)
    for row in sorted(rows, key=sort_key):
        fields = []
        for c in COLUMNS:
            v = row[c]
            if c == "coeffs" and v is not None:
                fields.append(format_coeffs(v))
            elif c == "curve" and v is not None:
                fields.append(format_curve(v))
            elif c == "seen" and v is not None:
                fields.append(format_seen(v))
            else:
                fields.append(format_value(v))
        writer.writerow(fields)
    path.parent.mkdir(parents=True, exist_ok=True)
    data = buf.getvalue().encode("utf-8")
    if path.name.endswith(".gz"):
        data = gzip.compress(data, mtime=0)
    path.write_bytes(data)
    return path


def run_rows(run_dir: str | Path, store: RunStore) -> tuple[list[dict], list[dict]]:
    """Raw rows and invocations of an open protocol-3 run store.

    The protocol-2 columns come from :func:`contirob_gym.leaderboard.export_v2.trial_row` (the
    same scoring of the truth's curve, the same checks of the stored optimum against the
    dataset), with ``protocol`` set to :data:`PROTOCOL`; ``coeffs`` are the store's. The store's
    protocol-3 curve holds ``(evaluations, seen fitness, mse1, mse2)``: ``curve`` is its truth
    form ``(evaluations, mse1 + mse2, mse1, mse2)`` (the observer's own sum) and ``seen`` its
    seen fitness on a noisy task (``None`` on a noise-free one, where the two are equal).

    Raises
    ------
    contirob_gym.leaderboard.export.ExportError
        An empty run, or a trial the protocol-2 exporter refuses (its message names it).
    """
    from contirob_gym.leaderboard.export import ExportError
    from contirob_gym.leaderboard.export_v2 import trial_row
    from contirob_gym.protocols.protocol3.scoring import scores_estimation
    from contirob_gym.protocols.protocol3.tasks import TASKS

    trials = store.trials()
    if not trials:
        raise ExportError(f"{run_dir}: the run has no trials")
    rows = []
    for t in trials:
        ok = t["status"] == "ok"
        where = f"{run_dir}: trial {t['key']!r}"
        if t["task"] not in TASKS:
            raise ExportError(f"{where}: task {t['task']!r} is not a protocol-3 task")
        stored = [tuple(p) for p in store.curve(t["key"])] if ok else []
        curve = [(int(n), m1 + m2, m1, m2) for n, _, m1, m2 in stored]
        row = trial_row(t, curve, None, where)
        row["protocol"] = PROTOCOL
        row["coeffs"] = json.loads(t["coeffs"]) if ok else None
        row["curve"] = curve if ok else None
        noisy = scores_estimation(TASKS[t["task"]])
        row["seen"] = [float(p[1]) for p in stored] if ok and noisy else None
        rows.append(row)
    return rows, store.invocations()
