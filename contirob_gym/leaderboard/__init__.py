"""``contirob leaderboard``: generated leaderboard tables from committed raw results (STYLE item 9).

Two steps, one command:

1. ``contirob leaderboard --export RUN_DIR`` turns a run database (``RUN_DIR/results.sqlite``
   written by ``contirob run``) into the flat raw file ``leaderboards/raw/<run name>.csv``, one
   row per trial, in the format of the run's protocol: protocol 1
   (:mod:`~contirob_gym.leaderboard.export`, :mod:`~contirob_gym.leaderboard.raw`) or protocol 2
   (:mod:`~contirob_gym.leaderboard.export_v2`, :mod:`~contirob_gym.leaderboard.raw_v2`).
2. ``contirob leaderboard`` reads every ``leaderboards/raw/*.csv`` (its header row tells the
   protocol) and writes

   - protocol 1, per env id: ``leaderboards/<env id>.md`` and ``.csv``
     (:mod:`~contirob_gym.leaderboard.tables`, :mod:`~contirob_gym.leaderboard.markdown`);
   - protocol 2, per task: ``leaderboards/<task>.md`` and ``.csv``
     (:mod:`~contirob_gym.leaderboard.board_v2`, statistics from :mod:`contirob_gym.scoring`);
   - the index ``leaderboards/README.md`` (protocol 2's headline table, links to every page).

   Regeneration from the same raw files is byte-identical; ``--check`` fails when a generated
   file is stale or missing.
3. The measured robots' pages (``leaderboards/soromox-tentacle-*.md`` and ``.csv``,
   :mod:`~contirob_gym.leaderboard.measured`) are computed, not read from raw files: written
   when they are out of tolerance or missing, and checked by value within stated tolerances,
   never by bytes. ``contirob leaderboard`` handles them in a folder that carries them (one of
   their files exists or the index links them) or with ``--measured``.

Reference optima come from the dataset and protocol 1's success rule from the env, in one place
(:mod:`~contirob_gym.leaderboard.reference`); protocol 2's rules are in :mod:`contirob_gym.scoring`.
"""

from __future__ import annotations

import argparse
import csv
import io
import sys
from collections import defaultdict
from pathlib import Path

from contirob_gym.leaderboard import measured as measured_pages
from contirob_gym.leaderboard import raw_v2
from contirob_gym.leaderboard.board_v2 import INDEX, generate_v2, render_index
from contirob_gym.leaderboard.export import ExportError, export_run, load_training_cost
from contirob_gym.leaderboard.markdown import render
from contirob_gym.leaderboard.raw import (
    RawFile,
    RawResultsError,
    format_value,
    header_row,
    read_raw,
)
from contirob_gym.leaderboard.raw_v2 import read_raw_v2
from contirob_gym.leaderboard.tables import CSV_COLUMNS, aggregate, csv_rows

__all__ = ["ExportError", "RawResultsError", "export_run", "generate", "main", "read_any",
           "read_raw", "read_raw_v2"]  # fmt: skip


def read_any(path: str | Path) -> tuple[int, RawFile]:
    """Read a raw file of either protocol (told apart by its header row): ``(protocol, file)``.

    Raises
    ------
    RawResultsError
        A malformed file, or the header of neither protocol (named as file:line).
    """
    if header_row(path) == raw_v2.COLUMNS:
        return 2, read_raw_v2(path)
    return 1, read_raw(path)


def generate(root: str | Path = "leaderboards", measured: bool | None = None) -> dict[Path, str]:
    """Text of every generated file from ``<root>/raw``: protocol 1's ``<root>/<env id>.md`` and
    ``.csv``, protocol 2's ``<root>/<task>.md`` and ``.csv``, and the index ``<root>/README.md``.

    ``measured``: whether the index links the measured robots' pages (default: when ``root``
    carries them, :func:`~contirob_gym.leaderboard.measured.enabled`); the pages themselves are
    computed and checked by :func:`~contirob_gym.leaderboard.measured.update`.

    Raises
    ------
    RawResultsError
        No raw files, or a malformed one (the message names file and line).
    """
    root = Path(root)
    paths = sorted((root / "raw").glob("*.csv"))
    if not paths:
        raise RawResultsError(
            f"{root / 'raw'}: no raw results (*.csv); add some with "
            "`contirob leaderboard --export RUN_DIR`"
        )
    by_env = defaultdict(list)
    v2_files = []
    for path in paths:
        protocol, raw = read_any(path)
        if protocol == 2:
            v2_files.append(raw)
        else:
            by_env[raw.rows[0]["env_id"]].append(raw)
    out: dict[Path, str] = {}
    for env_id in sorted(by_env):
        files = by_env[env_id]
        tracks = aggregate(files)
        out[root / f"{env_id}.md"] = render(env_id, files, tracks, root)
        buf = io.StringIO()
        writer = csv.writer(buf, lineterminator="\n")
        writer.writerow(CSV_COLUMNS)
        for row in csv_rows(tracks):
            writer.writerow([format_value(v) for v in row])
        out[root / f"{env_id}.csv"] = buf.getvalue()
    pages, boards = generate_v2(v2_files, root)
    out.update(pages)
    tracking = (root / "tracking.md").exists()
    with_measured = measured_pages.enabled(root) if measured is None else measured
    stems = measured_pages.PAGES if with_measured else ()
    out[root / INDEX] = render_index(boards, sorted(by_env), tracking, stems)
    return out


def _parse_costs(items: list[str], parser: argparse.ArgumentParser) -> dict:
    costs = {}
    for item in items:
        label, sep, path = item.partition("=")
        if not sep or not label or not path:
            parser.error(f"--training-cost must be LABEL=FILE.json, got {item!r}")
        costs[label] = load_training_cost(path)
    return costs


def main(argv: list[str], prog: str = "contirob leaderboard") -> int:
    """Regenerate the leaderboards (or export a run with ``--export``); 0 on success, 1 when
    ``--check`` finds stale files, 2 on bad input."""
    parser = argparse.ArgumentParser(
        prog=prog,
        description="Regenerate the leaderboards from the raw results in leaderboards/raw/*.csv "
        "(byte-identical for the same raw files): protocol 1's <env id>.md and .csv, protocol "
        "2's <task>.md and .csv, and the index README.md; or export a run folder's database "
        "into a raw file of its protocol with --export.",
    )
    parser.add_argument("--root", type=Path, default=Path("leaderboards"),
                        help="leaderboards folder (default: leaderboards)")  # fmt: skip
    parser.add_argument("--export", type=Path, metavar="RUN_DIR", default=None,
                        help="write <root>/raw/<run name>.csv from RUN_DIR/results.sqlite, "
                        "then regenerate")  # fmt: skip
    parser.add_argument(
        "--name",
        default=None,
        help="stem of the exported raw file (default: the run config's name)",
    )
    parser.add_argument(
        "--training-cost",
        action="append",
        default=[],
        metavar="LABEL=FILE",
        help="training cost JSON of a learned method (repeatable; default: the "
        "<model>.training.json beside the evaluated model)",
    )
    parser.add_argument(
        "--check",
        action="store_true",
        help="write nothing; exit 1 if a generated file is missing or stale, or a protocol-2 "
        "page has no raw results any more (the measured robots' pages: recomputed and compared "
        "by value within their tolerances)",
    )
    parser.add_argument(
        "--measured",
        action="store_true",
        help="also compute the measured robots' pages (soromox-tentacle-*) in a folder that does "
        "not carry them yet (a folder that does always gets them)",
    )
    args = parser.parse_args(argv)
    try:
        if args.export is not None:
            costs = _parse_costs(args.training_cost, parser)
            path = export_run(args.export, args.root, args.name, costs)
            rows = _exported_rows(path)
            failed = sum(r["status"] != "ok" for r in rows)
            print(f"exported {len(rows)} trials to {path}")
            if failed:
                print(f"{prog}: warning: {failed} failed trial(s) exported as 'failed' rows "
                      "(counted in the tables' 'failed' column)", file=sys.stderr)  # fmt: skip
        elif args.training_cost or args.name:
            parser.error("--name and --training-cost go with --export")
        with_measured = args.measured or measured_pages.enabled(args.root)
        texts = generate(args.root, measured=with_measured)
    except (ExportError, RawResultsError) as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return 2
    stale = []
    for path, text in texts.items():
        if args.check:
            if not path.is_file() or path.read_text(encoding="utf-8") != text:
                stale.append(path)
        else:
            path.write_text(text, encoding="utf-8")
            print(f"wrote {path}")
    orphans = orphan_pages(args.root, texts)
    for path in orphans:
        print(f"{prog}: {'' if args.check else 'warning: '}{path} is a protocol-2 page without "
              "raw results (its raw file was removed?); delete it or restore the raw file",
              file=sys.stderr)  # fmt: skip
    measured_stale = False
    if with_measured:
        written, problems = measured_pages.update(args.root, check=args.check)
        for path in written:
            print(f"wrote {path}")
        if args.check:
            for why in problems:
                print(f"{prog}: measured page does not hold: {why}; run `{prog}`",
                      file=sys.stderr)  # fmt: skip
            measured_stale = bool(problems)
    from contirob_gym.protocols.protocol3 import board as board3

    try:  # protocol 3's pages (leaderboards/protocol3/), from raw/protocol3/*.csv.gz
        protocol3_stale = board3.leaderboard(args.root, check=args.check)
    except RawResultsError as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return 2
    if stale:
        for path in stale:
            print(f"{prog}: {path} is stale or missing; run `{prog}`", file=sys.stderr)
    return 1 if stale or measured_stale or protocol3_stale or (args.check and orphans) else 0


def _exported_rows(path: Path) -> list[dict]:
    """The rows of an exported raw file of any protocol."""
    if path.parent.name == "protocol3":
        from contirob_gym.protocols.protocol3.raw import read_raw as read_raw3

        return read_raw3(path).rows
    return read_any(path)[1].rows


def orphan_pages(root: str | Path, texts: dict[Path, str]) -> list[Path]:
    """Protocol-2 task pages in ``root`` that no raw file generates any more."""
    from contirob_gym.tasks import TASKS

    root = Path(root)
    candidates = (root / f"{task}.{ext}" for task in sorted(TASKS) for ext in ("md", "csv"))
    return [p for p in candidates if p.is_file() and p not in texts]
