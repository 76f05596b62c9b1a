"""Raw results: one CSV row per trial, written by the exporter and read (strictly) by the tables.

A raw file (``leaderboards/raw/<run>.csv``) is text so that diffs are reviewable. It starts with
``#`` comment lines carrying the provenance of the run (one JSON line per ``contirob run``
invocation: command, run config hash, package versions), then a header row of exactly
:data:`COLUMNS`, then one row per trial sorted by ``(label, config_hash, target_index, repeat)``.
Floats are written with ``repr`` (shortest round trip), missing values as empty fields.

:func:`read_raw` checks every row and raises :class:`RawResultsError` naming the file and line of
the first problem: a header of another protocol, an unparsable or missing value, a split other
than ``test``, rows of one file from different protocols, a duplicate trial, a dataset checksum
or a reference optimum that differs from the dataset's (:mod:`~contirob_gym.leaderboard.reference`).
"""

from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

from contirob_gym.leaderboard.reference import PROTOCOL, reference

#: Columns of a raw file, in order.
COLUMNS = (
    "protocol", "env_id", "task", "dataset", "dataset_checksum", "split", "K", "budget",
    "run_seed", "config_hash", "label", "method", "target_index", "target_id", "repeat",
    "status", "mse1", "mse2", "fitness", "optimum", "evaluations", "wall_time", "evals_to_2x",
    "learned", "train_steps", "train_time", "error",
)  # fmt: skip
#: Columns every row of one file shares (one run = one protocol).
FILE_FIELDS = ("protocol", "env_id", "task", "dataset", "dataset_checksum", "split", "K",
               "run_seed")  # fmt: skip
INT_FIELDS = ("K", "budget", "run_seed", "target_index", "repeat", "evaluations", "evals_to_2x",
              "train_steps")  # fmt: skip
FLOAT_FIELDS = ("mse1", "mse2", "fitness", "optimum", "wall_time", "train_time")
#: Fields an ``ok`` row must have (a ``failed`` row has none of the results).
OK_REQUIRED = ("mse1", "mse2", "fitness", "optimum", "evaluations", "wall_time")
RESULT_FIELDS = ("mse1", "mse2", "fitness", "optimum", "evals_to_2x")
#: Splits a leaderboard accepts (DESIGN.md section 3).
LEADERBOARD_SPLITS = ("test",)
COMMENT = "# "
INVOCATION = "# invocation: "


class RawResultsError(ValueError):
    """A raw results file is malformed; the message starts with ``file:line:``."""


@dataclass
class RawFile:
    """A parsed raw file: its rows (dicts of typed values) and its run provenance."""

    path: Path
    rows: list[dict]
    invocations: list[dict] = field(default_factory=list)
    lines: list[int] = field(default_factory=list)


def format_value(v) -> str:
    """Text of a value in a raw file: ``repr`` for floats, ``""`` for ``None``."""
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    return str(v)


def sort_key(row: dict) -> tuple:
    """Order of rows in a raw file."""
    return (row["label"], row["config_hash"], row["target_index"], row["repeat"])


def write_raw(
    path: Path,
    rows: list[dict],
    header: list[str],
    invocations: list[dict],
    columns: tuple[str, ...] = COLUMNS,
) -> Path:
    """Write a raw file (rows sorted by :func:`sort_key`; ``header`` are comment lines;
    ``columns``: the protocol's, :data:`COLUMNS` for protocol 1)."""
    buf = io.StringIO()
    for line in header:
        buf.write(COMMENT + line.replace("\n", " ") + "\n")
    for inv in invocations:
        buf.write(INVOCATION + json.dumps(inv, sort_keys=True) + "\n")
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(columns)
    for row in sorted(rows, key=sort_key):
        writer.writerow([format_value(row[c]) for c in columns])
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(buf.getvalue(), encoding="utf-8")
    return path


def read_preamble(path: Path) -> tuple[list[str], int, list[dict]]:
    """A raw file's lines, the index of its header row and its invocations (comment lines).

    Raises
    ------
    RawResultsError
        Missing file, an invocation that is not JSON, no header row.
    """
    if not path.is_file():
        raise RawResultsError(f"{path}: raw results file not found")
    lines = path.read_text(encoding="utf-8").splitlines()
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
    return lines, n, invocations


def header_row(path: str | Path) -> tuple[str, ...]:
    """The header row (column names) of a raw file, for telling protocols apart."""
    lines, n, _ = read_preamble(Path(path))
    return tuple(next(csv.reader([lines[n]])))


def _parse(col: str, text: str, where: str):
    if text == "":
        return None
    if col in INT_FIELDS:
        try:
            return int(text)
        except ValueError:
            raise RawResultsError(f"{where}: {col} must be an integer, got {text!r}") from None
    if col in FLOAT_FIELDS:
        try:
            value = float(text)
        except ValueError:
            raise RawResultsError(f"{where}: {col} must be a number, got {text!r}") from None
        if not math.isfinite(value) or value < 0:
            raise RawResultsError(f"{where}: {col} must be finite and >= 0, got {text!r}")
        return value
    if col == "learned":
        if text not in ("true", "false"):
            raise RawResultsError(f"{where}: learned must be 'true' or 'false', got {text!r}")
        return text == "true"
    return text


def _check_row(row: dict, where: str) -> None:
    for col in ("protocol", "env_id", "task", "dataset", "dataset_checksum", "split", "K",
                "run_seed", "config_hash", "label", "method", "target_index", "target_id",
                "repeat", "status", "learned"):  # fmt: skip
        if row[col] is None:
            raise RawResultsError(f"{where}: {col} is empty")
    if row["protocol"] != PROTOCOL:
        raise RawResultsError(
            f"{where}: protocol {row['protocol']!r}, expected {PROTOCOL!r}: the file comes from "
            "another benchmark protocol and cannot be ranked with it; re-export the run"
        )
    if row["split"] not in LEADERBOARD_SPLITS:
        raise RawResultsError(
            f"{where}: split {row['split']!r}; leaderboards use only {list(LEADERBOARD_SPLITS)}"
        )
    if row["status"] == "ok":
        for col in OK_REQUIRED:
            if row[col] is None:
                raise RawResultsError(f"{where}: {col} is empty in an 'ok' row")
        total = row["mse1"] + row["mse2"]
        if abs(row["fitness"] - total) > 1e-12 * max(1.0, total):
            raise RawResultsError(
                f"{where}: fitness {row['fitness']!r} is not mse1 + mse2 = {total!r}"
            )
    elif row["status"] == "failed":
        for col in RESULT_FIELDS:
            if row[col] is not None:
                raise RawResultsError(f"{where}: {col} must be empty in a 'failed' row")
        if not row["error"]:
            raise RawResultsError(f"{where}: a 'failed' row needs its error message")
    else:
        raise RawResultsError(f"{where}: status must be 'ok' or 'failed', got {row['status']!r}")
    if not row["learned"] and (row["train_steps"] is not None or row["train_time"] is not None):
        raise RawResultsError(f"{where}: training cost given for a method that is not learned")


def _check_reference(row: dict, where: str, refs: dict | None = None) -> None:
    key = (row["task"], row["split"])
    ref = None if refs is None else refs.get(key)
    if ref is None:
        try:
            ref = reference(*key)
        except ValueError as exc:
            raise RawResultsError(f"{where}: {exc}") from None
        if refs is not None:  # one look-up per file: the dataset cannot change during a read
            refs[key] = ref
    for col, want in (("env_id", ref.env_id), ("dataset", ref.dataset),
                      ("dataset_checksum", ref.checksum), ("K", ref.K)):  # fmt: skip
        if row[col] != want:
            raise RawResultsError(
                f"{where}: {col} {row[col]!r} but task {ref.task!r} ({ref.split}) has {want!r}: "
                "the results come from another dataset or protocol and are not comparable"
            )
    if row["target_id"] not in ref.index:
        raise RawResultsError(f"{where}: target_id {row['target_id']!r} is not in {ref.split}")
    if ref.index[row["target_id"]] != row["target_index"]:
        raise RawResultsError(
            f"{where}: target_index {row['target_index']} but target {row['target_id']!r} is at "
            f"{ref.index[row['target_id']]}"
        )
    if row["status"] == "ok" and row["optimum"] != ref.optimum_of(row["target_id"]):
        raise RawResultsError(
            f"{where}: optimum {row['optimum']!r} differs from the dataset's reference optimum "
            f"{ref.optimum_of(row['target_id'])!r} of target {row['target_id']!r}"
        )


def read_raw(path: str | Path) -> RawFile:
    """Read and validate one raw file.

    Raises
    ------
    RawResultsError
        The first malformed line, as ``file:line: what is wrong``.
    """
    path = Path(path)
    lines, n, invocations = read_preamble(path)
    out = RawFile(path, [], invocations)
    reader = csv.reader(lines[n:])
    header = next(reader)
    if tuple(header) != COLUMNS:
        raise RawResultsError(
            f"{path}:{n + 1}: header {header} is not the {PROTOCOL} header {list(COLUMNS)}: "
            "the file comes from another protocol"
        )
    first: dict | None = None
    seen: set[tuple] = set()
    refs: dict = {}
    for values in reader:
        offset = n + reader.line_num
        where = f"{path}:{offset}"
        if len(values) != len(COLUMNS):
            raise RawResultsError(f"{where}: {len(values)} fields, expected {len(COLUMNS)}")
        row = {c: _parse(c, v, where) for c, v in zip(COLUMNS, values, strict=True)}
        _check_row(row, where)
        if first is None:
            first = row
            _check_reference(row, where)
        for col in FILE_FIELDS:
            if row[col] != first[col]:
                raise RawResultsError(
                    f"{where}: {col} {row[col]!r} differs from {first[col]!r} of the file's first "
                    "row: one raw file holds one run of one protocol"
                )
        _check_reference(row, where, refs)
        key = (row["label"], row["config_hash"], row["target_id"], row["repeat"])
        if key in seen:
            raise RawResultsError(f"{where}: duplicate trial {key}")
        seen.add(key)
        out.rows.append(row)
        out.lines.append(offset)
    if not out.rows:
        raise RawResultsError(f"{path}:{n + 2}: no trial rows")
    return out
