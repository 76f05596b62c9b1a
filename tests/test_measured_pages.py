"""The measured tentacle's task pages (contirob_gym.leaderboard.measured): the committed pages
hold against a recomputation, the check rule (values within tolerance, the Markdown the
rendering of the CSV, wall times never compared) catches what it must and nothing else, plain
``contirob leaderboard`` rewrites only pages that do not hold, the index links the pages in a
section of its own, and the committed figures say what the issue claims (the anchor, the
calibrated tapered physics beating it)."""

from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path

import pytest

from contirob_gym.datasets.measured import load_measured
from contirob_gym.leaderboard import main, measured
from contirob_gym.leaderboard.board_v2 import render_index
from contirob_gym.leaderboard.measured import (
    PAGES,
    PREDICTION_COLUMNS,
    REPRESENTATION_COLUMNS,
    check_page,
    compare,
    csv_text,
    read_csv,
    render_markdown,
)

ROOT = Path(__file__).resolve().parent.parent / "leaderboards"
COLUMNS = {PAGES[0]: REPRESENTATION_COLUMNS, PAGES[1]: PREDICTION_COLUMNS}


def committed(stem: str) -> measured.Page:
    return read_csv((ROOT / f"{stem}.csv").read_text(encoding="utf-8"), stem, COLUMNS[stem])


def by_label(page: measured.Page) -> dict[str, dict]:
    return {r["row"]: r for r in page.rows}


@pytest.fixture
def board(tmp_path: Path) -> Path:
    """A leaderboards folder holding copies of the committed measured pages."""
    for path in measured.page_paths(ROOT):
        shutil.copy(path, tmp_path / path.name)
    return tmp_path


def with_value(page: measured.Page, index: int, column: str, value: object) -> measured.Page:
    rows = [dict(r) for r in page.rows]
    rows[index][column] = value
    return dataclasses.replace(page, rows=tuple(rows))


# --- the committed pages -------------------------------------------------------------------------


@pytest.mark.parametrize("stem", PAGES)
def test_committed_markdown_is_the_rendering_of_its_csv(stem):
    page = committed(stem)
    assert (ROOT / f"{stem}.md").read_text(encoding="utf-8") == render_markdown(page)
    assert (ROOT / f"{stem}.csv").read_text(encoding="utf-8") == csv_text(page)


def test_the_anchor_row_is_the_manifests_and_the_tapered_physics_beats_it():
    data = load_measured("soromox-tentacle")
    anchor = data.provenance["anchor"]
    rows = by_label(committed(PAGES[1]))
    ref = rows["the authors' identified model (anchor)"]
    assert ref["mean_marker_mm"] == pytest.approx(
        1e3 * anchor["identified_held_out_mean_marker_error"], abs=5e-4
    )
    assert ref["tip_mm"] == pytest.approx(1e3 * anchor["identified_held_out_mean_tip_error"],
                                          abs=5e-4)  # fmt: skip
    nominal = rows["the authors' nominal model"]
    assert nominal["calibration_tip_mm"] == pytest.approx(
        1e3 * anchor["nominal_calibration_mean_tip_error"], abs=5e-4
    )
    assert nominal["mean_marker_mm"] is None  # published for 0-7 only
    tapered = [r for r in rows.values() if r["row"].startswith("tapered, calibrated")]
    assert len(tapered) == 3 and all(r["solved"] == 14 for r in tapered)
    assert all(r["mean_marker_mm"] < ref["mean_marker_mm"] for r in tapered)
    assert all(r["tip_mm"] < ref["tip_mm"] for r in tapered)
    # the uncalibrated nominal physics misses by decimetres at the tip, as the authors' does
    assert rows["uniform, nominal material, not calibrated"]["tip_mm"] > 100.0


def test_representation_offsets_and_k_behave():
    rows = committed(PAGES[0]).rows
    by = {(r["K"], r["offsets"], r["base"]): r for r in rows}
    for K in (2, 3):
        assert (
            by[(K, "yes", "none")]["mean_marker_mm"] < 0.5 * by[(K, "no", "none")]["mean_marker_mm"]
        )
    given = [by[(K, "yes", "none")]["mean_marker_mm"] for K in (2, 3, 4, 6)]
    assert given == sorted(given, reverse=True)  # more modes, a smaller fit error
    assert all(r["unknowns"] <= 12 for r in rows)  # 4 markers x 3 components


def test_index_section_is_appended_and_the_protocol_2_text_is_unchanged():
    plain = render_index({}, ["ContinuumFit-v0"], True)
    with_pages = render_index({}, ["ContinuumFit-v0"], True, PAGES)
    assert with_pages.startswith(plain[:-1])
    tail = with_pages[len(plain) - 1 :]
    assert tail.startswith("\n\n## Measured robots\n")
    for stem in PAGES:
        assert f"[{stem}]({stem}.md)" in tail
    index = (ROOT / "README.md").read_text(encoding="utf-8")
    assert index.endswith(tail[tail.index("## Measured robots") :])


# --- the check rule ------------------------------------------------------------------------------


@pytest.mark.parametrize("stem", PAGES)
def test_committed_page_holds_against_itself_and_tolerances_decide(stem, board):
    page = committed(stem)
    assert check_page(board, page) == []
    i = 2 if stem == PAGES[0] else 6  # a row with every value
    mm = page.rows[i]["mean_marker_mm"]
    assert compare(page, with_value(page, i, "mean_marker_mm", mm + 0.009)) == []
    assert compare(page, with_value(page, i, "mean_marker_mm", mm + 0.011))
    assert compare(page, with_value(page, i, "wall_s", 1e6)) == []  # informational
    count = "converged" if stem == PAGES[0] else "solved"
    assert compare(page, with_value(page, i, count, page.rows[i][count] - 1))
    cost = "mean_evaluations" if stem == PAGES[0] else "solves"
    assert compare(page, with_value(page, i, cost, 1.2 * page.rows[i][cost])) == []
    assert compare(page, with_value(page, i, cost, 1.5 * page.rows[i][cost]))
    assert compare(page, with_value(page, i, "row", "another model"))
    assert compare(page, dataclasses.replace(page, rows=page.rows[:-1]))


def test_calibrated_factors_are_compared_relatively(board):
    page = committed(PAGES[1])
    i = next(k for k, r in enumerate(page.rows) if r["stiffness"] is not None)
    f = page.rows[i]["stiffness"]
    assert compare(page, with_value(page, i, "stiffness", f * (1 + 5e-5))) == []
    assert compare(page, with_value(page, i, "stiffness", f * (1 + 2e-4)))
    assert compare(page, with_value(page, i, "stiffness", None))


def test_an_edited_markdown_or_a_missing_file_does_not_hold(board):
    page = committed(PAGES[0])
    md = board / f"{PAGES[0]}.md"
    md.write_text(md.read_text(encoding="utf-8").replace("| 2 |", "| 9 |", 1), encoding="utf-8")
    assert any("is not the rendering" in p for p in check_page(board, page))
    (board / f"{PAGES[0]}.csv").unlink()
    assert any("missing" in p for p in check_page(board, page))


def test_a_malformed_csv_is_named(board):
    path = board / f"{PAGES[1]}.csv"
    lines = path.read_text(encoding="utf-8").splitlines()
    lines[3] = lines[3].replace(",", ",x", 1)  # the fitted column keeps its text; shift a number
    path.write_text("\n".join(lines).replace("stiffness", "stiff", 1) + "\n", encoding="utf-8")
    problems = check_page(board, committed(PAGES[1]))
    assert problems and "header" in problems[0]


# --- writing -------------------------------------------------------------------------------------


def test_update_rewrites_only_pages_that_do_not_hold(board, monkeypatch):
    pages = (committed(PAGES[0]), committed(PAGES[1]))
    monkeypatch.setattr(measured, "compute", lambda: pages)
    before = {p: p.read_bytes() for p in measured.page_paths(board)}
    assert measured.update(board) == ([], [])
    assert {p: p.read_bytes() for p in measured.page_paths(board)} == before
    changed = (with_value(pages[0], 1, "mean_marker_mm", 99.0), pages[1])
    monkeypatch.setattr(measured, "compute", lambda: changed)
    written, problems = measured.update(board, check=True)
    assert written == [] and len(problems) == 1
    written, _ = measured.update(board)
    assert written == [board / f"{PAGES[0]}.csv", board / f"{PAGES[0]}.md"]
    assert read_csv((board / f"{PAGES[0]}.csv").read_text(), PAGES[0],
                    REPRESENTATION_COLUMNS).rows[1]["mean_marker_mm"] == 99.0  # fmt: skip
    assert measured.update(board, check=True) == ([], [])


def test_cli_writes_checks_and_links_the_pages(tmp_path, monkeypatch, capsys):
    """``contirob leaderboard --measured`` on a folder with only a protocol-1 raw file: the
    measured pages are written and linked, ``--check`` passes, fails on a page out of
    tolerance, and a folder that carries them gets them without the flag."""
    pages = (committed(PAGES[0]), committed(PAGES[1]))
    monkeypatch.setattr(measured, "compute", lambda: pages)
    (tmp_path / "raw").mkdir()
    lines = (ROOT / "raw" / "paper.csv").read_text(encoding="utf-8").splitlines(keepends=True)
    (tmp_path / "raw" / "paper.csv").write_text("".join(lines[:17]), encoding="utf-8")  # 12 trials
    args = ["--root", str(tmp_path)]
    assert main(args) == 0
    assert not measured.enabled(tmp_path)  # no flag, no pages: nothing measured
    assert main([*args, "--measured"]) == 0
    for path in measured.page_paths(tmp_path):
        assert path.read_bytes() == (ROOT / path.name).read_bytes()
    index = (tmp_path / "README.md").read_text(encoding="utf-8")
    assert "## Measured robots" in index and f"({PAGES[1]}.md)" in index
    assert main([*args, "--check"]) == 0
    monkeypatch.setattr(measured, "compute",
                        lambda: (pages[0], with_value(pages[1], 6, "tip_mm", 1.0)))  # fmt: skip
    capsys.readouterr()
    assert main([*args, "--check"]) == 1
    assert "measured page does not hold" in capsys.readouterr().err
    for path in measured.page_paths(tmp_path):
        path.unlink()
    assert measured.enabled(tmp_path)  # the index still links them
    assert main([*args, "--check"]) == 1


# --- the computation itself (slow: every fit and solve, about 15 s of CPU) -----------------------


@pytest.mark.slow
@pytest.mark.portability
def test_committed_pages_hold_against_a_recomputation():
    assert measured.update(ROOT, check=True) == ([], [])
