"""The measured robots' task pages: the SoRoMoX tentacle's representation and prediction tables.

Two tasks of the measured dataset ``soromox-tentacle``
(:func:`~contirob_gym.datasets.measured.load_measured`: 22 static configurations, four
motion-capture markers each, two tendon tensions), each a page
``leaderboards/soromox-tentacle-<task>.md`` with its ``.csv``:

- **representation**: identify each configuration's shape from its markers with
  :class:`~contirob_gym.measurements.Measurements` and :func:`~contirob_gym.identify` (the general
  path: TRF per shape, default budget), at several ``K``, with and without the markers'
  body-frame offsets, with the base pose given (the dataset's) or estimated. Scored on the 22
  configurations by the distance of each predicted marker (the row's own marker model) to the
  measured one.
- **prediction**: calibrate the physics (:func:`~contirob_gym.physics.calibrate`) on
  configurations 0-7 and predict the held-out 8-21 from their tensions alone (each solved
  cold, :func:`~contirob_gym.physics.solve_statics` at 64 nodes); nominal and identified
  material uncalibrated, uniform and tapered rods, and the dataset authors' own models (their
  identified tapered model is the anchor: 13.8 mm mean marker error, 25.6 mm at the tip on
  8-21).

The rows are computed, not read from trial files: :func:`compute` runs every fit and solve
(deterministic: no seed, no clock in any value; wall times are informational). Every value is
rounded by :func:`contirob_gym.leaderboard.precision.rounded` (10 significant digits) before it
is written to the CSV, and the Markdown page is rendered from the CSV's values alone.

Check rule (docs/design.md §6)
------------------------------
Iterative fits and solves differ in their last bits between instruction sets, and a fit's path
can branch on them, so a recomputed value agrees with the committed one only within a
tolerance. ``contirob leaderboard --check`` (:func:`update` with ``check=True``) therefore

1. recomputes every row on this machine;
2. requires the committed CSV to have the same columns, the same rows in the same order and
   the same text in every text column, and every numeric column within its tolerance
   (:data:`TOLERANCES`): 0.01 mm absolute for marker errors, 1e-4 relative for calibrated
   factors, 1e-3 degree for tilts, every converged/solved count exactly, evaluations and static
   solves within 25 % (a count, read as a cost, whose path may branch); the wall time is
   informational and never compared;
3. requires the committed Markdown to be byte for byte the rendering of the committed CSV
   (pure Python formatting of the CSV's numbers: the same text on every machine).

Plain ``contirob leaderboard`` rewrites the two files only when that check fails; pages within
tolerance are left as they are, so they are never rewritten to match another machine.
"""

from __future__ import annotations

import csv
import functools
import io
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from contirob_gym.leaderboard.precision import rounded

__all__ = [
    "ANCHOR_MEAN_MM",
    "ANCHOR_TIP_MM",
    "DATASET",
    "PAGES",
    "TOLERANCES",
    "Page",
    "check_page",
    "compute",
    "enabled",
    "page_paths",
    "render_markdown",
    "update",
]

#: The measured dataset of these pages.
DATASET = "soromox-tentacle"
#: The page stems, one per task (``leaderboards/<stem>.md`` and ``.csv``).
PAGES: tuple[str, ...] = (f"{DATASET}-representation", f"{DATASET}-prediction")
#: The dataset authors' identified model on configurations 8-21 (their own figures, rounded).
ANCHOR_MEAN_MM = 13.8
ANCHOR_TIP_MM = 25.6
#: The command that writes and checks the pages.
COMMAND = "contirob leaderboard"

#: Tolerance of each numeric column kind: ``("abs", a)`` or ``("rel", r)`` (``("exact", 0)``
#: for counts, ``None``: informational, not compared).
TOLERANCES: dict[str, tuple[str, float] | None] = {
    "mm": ("abs", 0.01),
    "factor": ("rel", 1e-4),
    "deg": ("abs", 1e-3),
    "count": ("exact", 0.0),
    "cost": ("rel", 0.25),
    "seconds": None,
    "text": ("exact", 0.0),
}


@dataclass(frozen=True)
class Column:
    """A CSV column: its name and kind (a key of :data:`TOLERANCES`)."""

    name: str
    kind: str


REPRESENTATION_COLUMNS: tuple[Column, ...] = (
    Column("row", "text"),
    Column("K", "count"),
    Column("offsets", "text"),
    Column("base", "text"),
    Column("unknowns", "count"),
    Column("mean_marker_mm", "mm"),
    Column("tip_mm", "mm"),
    Column("worst_config_mm", "mm"),
    Column("worst_config", "text"),
    Column("converged", "count"),
    Column("mean_evaluations", "cost"),
    Column("wall_s", "seconds"),
)

PREDICTION_COLUMNS: tuple[Column, ...] = (
    Column("row", "text"),
    Column("rod", "text"),
    Column("start", "text"),
    Column("fitted", "text"),
    Column("stiffness", "factor"),
    Column("offset", "factor"),
    Column("density", "factor"),
    Column("efficiency", "factor"),
    Column("tilt_x_deg", "deg"),
    Column("tilt_y_deg", "deg"),
    Column("calibration_mean_mm", "mm"),
    Column("calibration_tip_mm", "mm"),
    Column("mean_marker_mm", "mm"),
    Column("tip_mm", "mm"),
    Column("worst_config_mm", "mm"),
    Column("worst_config", "text"),
    Column("solved", "count"),
    Column("solves", "cost"),
    Column("wall_s", "seconds"),
)

Row = dict[str, Any]


@dataclass(frozen=True)
class Page:
    """One task page: its stem, columns and rows (values as written to the CSV)."""

    stem: str
    columns: tuple[Column, ...]
    rows: tuple[Row, ...]


# --- representation ------------------------------------------------------------------------------

#: Representation rows: (K, marker offsets modelled, base estimation).
REPRESENTATION_ROWS: tuple[tuple[int, bool, str], ...] = (
    (2, True, "none"),
    (3, True, "none"),
    (4, True, "none"),
    (6, True, "none"),
    (2, False, "none"),
    (3, False, "none"),
    (3, True, "offset"),
    (2, True, "tilt"),
)
_BASE_PARAMETERS = {"none": 0, "offset": 3, "tilt": 5, "pose": 6}


def _errors_summary(err: np.ndarray, ids: np.ndarray) -> dict[str, Any]:
    """Mean, tip-marker mean and worst configuration of marker errors ``err`` (n, M) [m], over
    the configurations whose markers are all finite (``ids``: their dataset ids)."""
    ok = np.isfinite(err).all(axis=1)
    if not ok.any():
        return {"mean_marker_mm": None, "tip_mm": None, "worst_config_mm": None,
                "worst_config": ""}  # fmt: skip
    per_config = err[ok].mean(axis=1)
    worst = int(np.argmax(per_config))
    return {
        "mean_marker_mm": 1e3 * float(err[ok].mean()),
        "tip_mm": 1e3 * float(err[ok, -1].mean()),
        "worst_config_mm": 1e3 * float(per_config[worst]),
        "worst_config": str(int(ids[ok][worst])),
    }


def _representation_row(data: Any, K: int, offsets: bool, base: str) -> Row:
    import contirob_gym as cg
    from contirob_gym.measurements import MeasurementFit, Measurements, evaluate

    off = np.asarray(data.marker_offsets) if offsets else None
    seen = Measurements(
        length=data.length,
        s=data.marker_s,
        points=data.markers,
        offsets=off,
        base_rotation=data.base_rotation,
        base_position=data.base_position,
        estimate_base=base,  # type: ignore[arg-type]
    )
    t0 = time.perf_counter()
    fit = cg.identify(seen, K=K)
    wall = time.perf_counter() - t0
    assert isinstance(fit, MeasurementFit)  # a Measurements always takes the general path
    where = Measurements(length=data.length, s=data.marker_s, offsets=off)
    pred = evaluate(
        fit.coeffs, where, base_rotation=fit.base_rotation, base_position=fit.base_position
    ).points
    err = np.linalg.norm(pred - np.asarray(data.markers), axis=-1)
    label = (f"K = {K}, " + ("marker offsets" if offsets else "markers on the centre line")
             + {"none": ", base given", "offset": ", base offset estimated",
                "tilt": ", base offset and tilt estimated"}[base])  # fmt: skip
    return {
        "row": label,
        "K": K,
        "offsets": "yes" if offsets else "no",
        "base": base,
        "unknowns": 2 * K + _BASE_PARAMETERS[base],
        **_errors_summary(err, np.asarray(data.ids)),
        "converged": int(np.sum(fit.converged)),
        "mean_evaluations": float(np.mean(fit.evaluations)),
        "wall_s": wall,
    }


# --- prediction ----------------------------------------------------------------------------------

#: Prediction rows that calibrate: (rod, start material, fitted parameters).
CALIBRATED_ROWS: tuple[tuple[str, str, tuple[str, ...]], ...] = (
    ("uniform", "nominal", ("stiffness", "efficiency")),
    ("tapered", "nominal", ("stiffness", "efficiency")),
    ("tapered", "nominal", ("stiffness", "density", "base_tilt")),
    ("tapered", "nominal", ("stiffness", "offset", "density", "base_tilt")),
)
#: Uncalibrated prediction rows: (rod, material).
UNCALIBRATED_ROWS: tuple[tuple[str, str], ...] = (
    ("uniform", "nominal"),
    ("tapered", "nominal"),
    ("tapered", "identified"),
)
_N_NODES = 64


def _robot(data: Any, rod: str, material: str) -> Any:
    from contirob_gym.physics.geometry import soromox_tentacle_robot

    p = data.robot
    suffix = "nominal" if material == "nominal" else "model"
    return soromox_tentacle_robot(
        p,
        youngs_modulus=float(p[f"young_modulus_{suffix}"]),
        poisson_ratio=float(p[f"poisson_ratio_{suffix}"]),
        density=float(p[f"density_{suffix}"]),
        taper=rod == "tapered",
    )


def _predict(
    data: Any,
    robot: Any,
    ids: np.ndarray,
    efficiency: float,
    base_rotation: np.ndarray,
) -> tuple[np.ndarray, int]:
    """Marker errors (len(ids), M) [m] of cold solves (NaN rows: not solved) and the solves."""
    from contirob_gym.physics import StaticsConvergenceError, sample_backbone, solve_statics

    err = np.full((len(ids), len(data.marker_s)), np.nan)
    for row, c in enumerate(ids):
        try:
            res = solve_statics(
                robot,
                tensions=efficiency * np.asarray(data.tensions[c], dtype=float),
                gravity=np.asarray(data.gravity, dtype=float),
                base_rotation=base_rotation,
                base_position=np.asarray(data.base_position, dtype=float),
                n_nodes=_N_NODES,
            )
        except StaticsConvergenceError:
            continue
        pos, rot = sample_backbone(res, data.marker_s)
        pred = pos + np.einsum("mij,mj->mi", rot, np.asarray(data.marker_offsets))
        err[row] = np.linalg.norm(pred - np.asarray(data.markers[c]), axis=-1)
    return err, len(ids)


def _prediction_summary(
    data: Any, cal_err: np.ndarray | None, held_err: np.ndarray | None
) -> dict[str, Any]:
    held_ids = np.asarray(data.held_out)
    out: dict[str, Any] = {"calibration_mean_mm": None, "calibration_tip_mm": None}
    if cal_err is not None:
        c = _errors_summary(cal_err, np.asarray(data.calibration))
        out["calibration_mean_mm"], out["calibration_tip_mm"] = c["mean_marker_mm"], c["tip_mm"]
    if held_err is None:
        out.update(mean_marker_mm=None, tip_mm=None, worst_config_mm=None, worst_config="",
                   solved=None)  # fmt: skip
    else:
        out.update(_errors_summary(held_err, held_ids))
        out["solved"] = int(np.isfinite(held_err).all(axis=1).sum())
    return out


def _empty_values() -> Row:
    return {k: None for k in ("stiffness", "offset", "density", "efficiency", "tilt_x_deg",
                              "tilt_y_deg")}  # fmt: skip


def _authors_rows(data: Any) -> list[Row]:
    ref = data.reference
    ident = np.linalg.norm(
        np.asarray(ref["identified_markers"]) - np.asarray(data.markers), axis=-1
    )
    cal, held = np.asarray(data.calibration), np.asarray(data.held_out)
    nominal = np.linalg.norm(np.asarray(ref["nominal_errors"]), axis=-1)
    base = {"rod": "tapered (authors)", "fitted": "", **_empty_values(), "solves": None,
            "wall_s": None}  # fmt: skip
    return [
        {"row": "the authors' identified model (anchor)", "start": "identified",
         **base, **_prediction_summary(data, ident[cal], ident[held])},
        {"row": "the authors' nominal model", "start": "nominal",
         **base, **_prediction_summary(data, nominal, None)},
    ]  # fmt: skip


def _uncalibrated_row(data: Any, rod: str, material: str) -> Row:
    robot = _robot(data, rod, material)
    t0 = time.perf_counter()
    rb = np.asarray(data.base_rotation, dtype=float)
    cal_err, n1 = _predict(data, robot, np.asarray(data.calibration), 1.0, rb)
    held_err, n2 = _predict(data, robot, np.asarray(data.held_out), 1.0, rb)
    return {
        "row": f"{rod}, {material} material, not calibrated",
        "rod": rod,
        "start": material,
        "fitted": "",
        **_empty_values(),
        **_prediction_summary(data, cal_err, held_err),
        "solves": n1 + n2,
        "wall_s": time.perf_counter() - t0,
    }


def _calibrated_row(data: Any, rod: str, material: str, params: tuple[str, ...]) -> Row:
    from contirob_gym.physics import calibrate

    robot = _robot(data, rod, material)
    cal, held = np.asarray(data.calibration), np.asarray(data.held_out)
    t0 = time.perf_counter()
    fit = calibrate(
        robot,
        np.asarray(data.markers)[cal],
        np.asarray(data.tensions)[cal],
        params=params,
        s=data.marker_s,
        offsets=data.marker_offsets,
        gravity=data.gravity,
        base_rotation=data.base_rotation,
        base_position=data.base_position,
        n_nodes=_N_NODES,
    )
    held_err, n2 = _predict(data, fit.robot, held, fit.efficiency, fit.base_rotation)
    wall = time.perf_counter() - t0
    fitted = set(fit.names)
    values = _empty_values()
    for k in ("stiffness", "offset", "density", "efficiency"):
        if k in fitted:
            values[k] = fit.values[k]
    for k in ("tilt_x", "tilt_y"):
        if k in fitted:
            values[f"{k}_deg"] = math.degrees(fit.values[k])
    return {
        "row": f"{rod}, calibrated: {', '.join(params).replace('_', ' ')}",
        "rod": rod,
        "start": material,
        "fitted": " ".join(fit.names),
        **values,
        **_prediction_summary(data, fit.residuals, held_err),
        "solves": fit.n_solves + n2,
        "wall_s": wall,
    }


# --- computing, writing, checking ----------------------------------------------------------------


def _rounded_row(row: Row, columns: Sequence[Column]) -> Row:
    out: Row = {}
    for col in columns:
        v = row[col.name]
        if isinstance(v, float):
            v = rounded(v)
        out[col.name] = v
    return out


@functools.lru_cache(maxsize=1)
def compute() -> tuple[Page, Page]:
    """Every row of both pages, computed from the shipped dataset (cached per process).

    Returns
    -------
    (Page, Page)
        The representation and the prediction page, values rounded to 10 significant digits.
    """
    from contirob_gym.datasets.measured import load_measured

    data = load_measured(DATASET)
    rep = [_representation_row(data, K, off, base) for K, off, base in REPRESENTATION_ROWS]
    pred = _authors_rows(data)
    pred += [_uncalibrated_row(data, rod, mat) for rod, mat in UNCALIBRATED_ROWS]
    pred += [_calibrated_row(data, rod, mat, params) for rod, mat, params in CALIBRATED_ROWS]
    return (
        Page(PAGES[0], REPRESENTATION_COLUMNS,
             tuple(_rounded_row(r, REPRESENTATION_COLUMNS) for r in rep)),
        Page(PAGES[1], PREDICTION_COLUMNS,
             tuple(_rounded_row(r, PREDICTION_COLUMNS) for r in pred)),
    )  # fmt: skip


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    return str(value)


def csv_text(page: Page) -> str:
    """The CSV of a page: a header row, then one row per table row (floats as ``repr``, a
    missing value empty)."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow([c.name for c in page.columns])
    for row in page.rows:
        writer.writerow([_cell(row[c.name]) for c in page.columns])
    return buf.getvalue()


def read_csv(text: str, stem: str, columns: Sequence[Column]) -> Page:
    """Parse a page's CSV (as written by :func:`csv_text`).

    Raises
    ------
    ValueError
        A header other than ``columns``, a row of the wrong length or a bad number.
    """
    rows = list(csv.reader(io.StringIO(text)))
    names = [c.name for c in columns]
    if not rows or rows[0] != names:
        raise ValueError(f"{stem}.csv: header {rows[0] if rows else []} is not {names}")
    out = []
    for i, raw in enumerate(rows[1:], start=2):
        if len(raw) != len(columns):
            raise ValueError(f"{stem}.csv:{i}: {len(raw)} fields, expected {len(columns)}")
        row: Row = {}
        for col, cell in zip(columns, raw, strict=True):
            if col.kind == "text" or cell == "":
                row[col.name] = cell if col.kind == "text" else None
            elif col.kind == "count":
                try:
                    row[col.name] = int(cell)
                except ValueError:
                    msg = f"{stem}.csv:{i}: {col.name} = {cell!r} is not an integer"
                    raise ValueError(msg) from None
            elif col.kind == "cost" and cell.lstrip("-").isdigit():
                row[col.name] = int(cell)
            else:
                try:
                    row[col.name] = float(cell)
                except ValueError:
                    msg = f"{stem}.csv:{i}: {col.name} = {cell!r} is not a number"
                    raise ValueError(msg) from None
        out.append(row)
    return Page(stem, tuple(columns), tuple(out))


def _within(a: Any, b: Any, kind: str) -> bool:
    tol = TOLERANCES[kind]
    if tol is None:
        return True
    if a is None or b is None:
        return a is None and b is None
    how, t = tol
    if how == "exact":
        return bool(a == b)
    if not (math.isfinite(a) and math.isfinite(b)):
        return bool(a == b)
    if how == "abs":
        return abs(a - b) <= t
    return abs(a - b) <= t * max(abs(a), abs(b))


def compare(committed: Page, fresh: Page) -> list[str]:
    """Differences of a committed page from a fresh computation beyond :data:`TOLERANCES`
    (empty: the committed page holds)."""
    problems: list[str] = []
    if len(committed.rows) != len(fresh.rows):
        return [f"{len(committed.rows)} rows, the computation gives {len(fresh.rows)}"]
    for i, (a, b) in enumerate(zip(committed.rows, fresh.rows, strict=True), start=2):
        for col in fresh.columns:
            if not _within(a[col.name], b[col.name], col.kind):
                problems.append(
                    f"line {i} ({b['row']}): {col.name} = {_cell(a[col.name]) or 'empty'}, "
                    f"recomputed {_cell(b[col.name]) or 'empty'} (tolerance "
                    f"{TOLERANCES[col.kind]})"
                )
    return problems


# --- Markdown ------------------------------------------------------------------------------------


def _mm(v: float | None) -> str:
    return "—" if v is None else f"{v:.2f}"


def _factor(v: float | None) -> str:
    return "" if v is None else f"{v:.3f}"


def _header(title: str, data_line: str) -> list[str]:
    return [
        f"<!-- Generated by `{COMMAND}` (computed from the shipped dataset): do not edit. -->",
        f"# {title}",
        "",
        f"**Generated file: do not edit.** `{COMMAND}` computes every row from the shipped "
        f"measured dataset `{DATASET}` and writes this page and its CSV; `{COMMAND} --check` "
        "recomputes them and compares by value: marker errors within 0.01 mm, calibrated "
        "factors within 1e-4 relative, tilts within 0.001°, counts exactly, evaluations and "
        "solves within 25 %; wall times are those of the machine that wrote the page and are "
        "not compared (docs/design.md §6). The page is rendered from the CSV's values alone. "
        "Index of all leaderboards: [README.md](README.md).",
        "",
        "## Task",
        "",
        data_line,
    ]


def _data_line() -> str:
    from contirob_gym.datasets.measured import MEASURED, SOROMOX_COMMIT

    return (
        f"- **Dataset**: `{DATASET}`, checksum `{MEASURED[DATASET]}`: the soft tapered "
        "tendon-driven tentacle of the SoRoMoX authors (tud-phi/soromox at "
        f"`{SOROMOX_COMMIT[:7]}`, MIT licence), 22 static configurations, four motion-capture "
        "markers each (arc lengths 129.1, 219.5, 280.0 and 360.0 mm, mounted 25, 21, 20 and 8 mm "
        "off the centre line), two tendon tensions; L = 0.36 m. Errors are Euclidean distances "
        "of predicted to measured markers, in mm; *tip* is the marker at the tip (s = L)."
    )


def render_representation(page: Page) -> str:
    """The representation page's Markdown, from its rows alone."""
    out = _header(f"{DATASET}: representation (identify the shape from the markers)",
                  _data_line())  # fmt: skip
    out += [
        "- **Task**: per configuration, fit the Chebyshev shape model (docs/design.md §1) to "
        "the four measured markers with `Measurements` and `identify` (the general path: "
        "`scipy.optimize.least_squares` TRF per configuration, the default budget of 1000 "
        "evaluations with its fallback starts), the base pose given (the dataset's robot-base "
        "frame) or estimated. Each row predicts the markers with its own marker model (with "
        "the body-frame offsets, or on the centre line) and is scored on all 22 "
        "configurations.",
        "- **Columns**: *unknowns* = 2K coefficients + estimated base parameters, against 12 "
        "measured components (4 markers × 3): a fit with as many unknowns as components can "
        "pass through every marker, so a small error at high K shows the model's flexibility, "
        "not its accuracy between the markers; K ≥ 7 (14 unknowns) is under-determined "
        "without a prior. *worst config* = the configuration of the largest mean marker "
        "error; *converged* = configurations whose TRF run met its tolerance (of 22); "
        "*evaluations* = mean per configuration (a Jacobian costs 6).",
        "",
        "## Results",
        "",
        "| model | K | marker offsets | base | unknowns | mean marker mm | tip mm | worst config "
        "mm (id) | converged | evaluations | wall s |",
        "|" + "---|" * 11,
    ]
    for r in page.rows:
        out.append(
            f"| {r['row']} | {r['K']} | {r['offsets']} | {r['base']} | {r['unknowns']} "
            f"| {_mm(r['mean_marker_mm'])} | {_mm(r['tip_mm'])} "
            f"| {_mm(r['worst_config_mm'])} ({r['worst_config']}) | {r['converged']} / 22 "
            f"| {r['mean_evaluations']:.0f} | {r['wall_s']:.1f} |"
        )
    return "\n".join(out) + "\n"


def _fitted_text(r: Row) -> str:
    parts = [f"{k} {_factor(r[k])}" for k in ("stiffness", "offset", "density", "efficiency")
             if r[k] is not None]  # fmt: skip
    if r["tilt_x_deg"] is not None:
        parts.append(f"tilt ({r['tilt_x_deg']:.2f}°, {r['tilt_y_deg']:.2f}°)")
    return ", ".join(parts) if parts else "—"


def render_prediction(page: Page) -> str:
    """The prediction page's Markdown, from its rows alone."""
    out = _header(f"{DATASET}: prediction (calibrate on 0-7, predict 8-21 from tensions)",
                  _data_line())  # fmt: skip
    out += [
        "- **Task**: fit effective physical parameters with `physics.calibrate` "
        "(`scipy.optimize.least_squares` TRF over warm-started static solves, its default "
        "budget, 64 nodes) to the markers of configurations 0-7 with their known tensions, "
        "then predict configurations 8-21 from their tensions alone (each solved cold with "
        "the calibrated robot, efficiency and base tilt). *stiffness* scales E and G, "
        "*offset* the tendon offsets, *density* the rod's density, *efficiency* the tensions; "
        "the tilts rotate the base about its x and y axes.",
        f"- **Anchor**: the dataset authors' identified tapered model (their `markers_orig.npy`"
        f"): {ANCHOR_MEAN_MM} mm mean marker error and {ANCHOR_TIP_MM} mm at the tip on "
        "8-21; their nominal model (`errors_before.npy`, published for 0-7 only) misses the "
        "tip by about 100 mm. *Nominal* material: E = 505 kPa, ν = 0.45, ρ = 1500 kg/m³ (the "
        "authors' initial guess); *identified*: their identified E = 315 kPa, ρ = 1320 kg/m³. "
        "*Uniform*: a rod of the taper's mean radius with constant tendon offsets at their "
        "mean; *tapered*: the two linear tapers and the converging tendons.",
        "- **Columns**: errors on 0-7 (the calibration's fit) and on 8-21 (held out); *worst "
        "config* = the held-out configuration of the largest mean marker error; *solved* = "
        "held-out configurations whose static solve converged (of 14; the means are over "
        "those); *solves* = static solves in total, calibration's finite differences "
        "included.",
        "",
        "## Results",
        "",
        "| model | fitted on 0-7 (from the start material) | 0-7 mean mm | 0-7 tip mm "
        "| 8-21 mean marker mm | 8-21 tip mm | worst 8-21 config mm (id) | solved | solves "
        "| wall s |",
        "|" + "---|" * 10,
    ]
    for r in page.rows:
        worst = "—" if r["worst_config_mm"] is None else (
            f"{_mm(r['worst_config_mm'])} ({r['worst_config']})")  # fmt: skip
        solved = "—" if r["solved"] is None else f"{r['solved']} / 14"
        solves = "—" if r["solves"] is None else f"{r['solves']:.0f}"
        wall = "—" if r["wall_s"] is None else f"{r['wall_s']:.1f}"
        out.append(
            f"| {r['row']} | {_fitted_text(r)} | {_mm(r['calibration_mean_mm'])} "
            f"| {_mm(r['calibration_tip_mm'])} | {_mm(r['mean_marker_mm'])} | {_mm(r['tip_mm'])} "
            f"| {worst} | {solved} | {solves} | {wall} |"
        )
    return "\n".join(out) + "\n"


_RENDER: dict[str, tuple[tuple[Column, ...], Callable[[Page], str]]] = {
    PAGES[0]: (REPRESENTATION_COLUMNS, render_representation),
    PAGES[1]: (PREDICTION_COLUMNS, render_prediction),
}


def render_markdown(page: Page) -> str:
    """A page's Markdown (from its values alone: the same text on every machine)."""
    return _RENDER[page.stem][1](page)


def page_paths(root: str | Path) -> list[Path]:
    """Every file of the measured pages under ``root`` (``.md`` and ``.csv`` of each)."""
    return [Path(root) / f"{stem}.{ext}" for stem in PAGES for ext in ("md", "csv")]


def enabled(root: str | Path) -> bool:
    """Whether ``root`` carries the measured pages: one of their files exists, or its index
    links one (so deleting the pages leaves the index stale)."""
    root = Path(root)
    if any(p.exists() for p in page_paths(root)):
        return True
    index = root / "README.md"
    if not index.is_file():
        return False
    text = index.read_text(encoding="utf-8")
    return any(f"({stem}.md)" in text for stem in PAGES)


def check_page(root: str | Path, fresh: Page) -> list[str]:
    """Why the committed files of ``fresh``'s page in ``root`` do not hold (empty: they do).

    The rule of the module docstring: the CSV within :data:`TOLERANCES` of ``fresh``, the
    Markdown the rendering of the committed CSV byte for byte.
    """
    root = Path(root)
    columns = _RENDER[fresh.stem][0]
    csv_path, md_path = root / f"{fresh.stem}.csv", root / f"{fresh.stem}.md"
    if not csv_path.is_file() or not md_path.is_file():
        return [f"{csv_path if not csv_path.is_file() else md_path} is missing"]
    try:
        committed = read_csv(csv_path.read_text(encoding="utf-8"), fresh.stem, columns)
    except ValueError as exc:
        return [str(exc)]
    problems = [f"{csv_path}: {p}" for p in compare(committed, fresh)]
    if md_path.read_text(encoding="utf-8") != render_markdown(committed):
        problems.append(f"{md_path} is not the rendering of {csv_path.name}")
    return problems


def update(root: str | Path, check: bool = False) -> tuple[list[Path], list[str]]:
    """Recompute the measured pages and write (or, with ``check``, only check) them.

    Parameters
    ----------
    root : path
        The leaderboards folder.
    check : bool
        Write nothing; report the pages that do not hold.

    Returns
    -------
    written : list of Path
        Files written (none with ``check``, none for pages that hold).
    problems : list of str
        Why a page did not hold (with ``check``: the failures; otherwise what was rewritten).
    """
    root = Path(root)
    written: list[Path] = []
    problems: list[str] = []
    for fresh in compute():
        why = check_page(root, fresh)
        problems += why
        if why and not check:
            for path, text in ((root / f"{fresh.stem}.csv", csv_text(fresh)),
                               (root / f"{fresh.stem}.md", render_markdown(fresh))):  # fmt: skip
                path.write_text(text, encoding="utf-8")
                written.append(path)
    return written, problems


def index_lines(stems: Sequence[str]) -> list[str]:
    """The index's "Measured robots" section linking ``stems`` (empty: no section)."""
    if not stems:
        return []
    titles: Mapping[str, str] = {
        PAGES[0]: "identify the shape from the markers (with their offsets)",
        PAGES[1]: "calibrate on configurations 0-7, predict 8-21 from tensions, against the "
        "dataset authors' identified model",
    }
    out = ["", "## Measured robots", "",
           f"The SoRoMoX tentacle (measured dataset `{DATASET}`), computed by `{COMMAND}` and "
           "checked by value (docs/design.md §6):", ""]  # fmt: skip
    out += [f"- [{s}]({s}.md): {titles.get(s, s)}" for s in stems]
    return out
