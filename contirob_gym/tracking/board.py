"""``contirob track CONFIG``: the tracking leaderboard, from a committed raw file of every frame.

A tracking config (``configs/tracking/v1.yaml``) names the dataset and split, the robots with
their ``K``, the sensing variants and the trackers with their settings. Running it writes the
raw file (gzip CSV, one row per tracker, robot, sensing and frame: the true fitness and its
terms, the frame's optimum, evaluations, wall time and whether the tip reverses there) and
renders the page (``leaderboards/tracking.md``) from that file alone; ``--check`` re-renders the
page from the committed raw file and fails if it differs, so every number on the page is
reproducible from the raw file. Wall times are measured on the machine that ran the config (one
process, one tracker at a time).
"""

from __future__ import annotations

import argparse
import csv
import gzip
import io
import json
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from contirob_gym._cli_text import doc_summary
from contirob_gym._config_io import ConfigError, check_keys, read_yaml, resolve_config
from contirob_gym.tracking.metrics import SOLVED_FRACTION, TrackingScores, score_frames
from contirob_gym.tracking.run import SENSING, FrameRecords, track
from contirob_gym.tracking.trackers import TRACKERS, NearestFrameTracker, Tracker, make_tracker

__all__ = [
    "TrackingConfig",
    "load_config",
    "main",
    "read_raw",
    "read_raw_versions",
    "render",
    "render_v2",
    "run_config",
]

#: Columns of the raw file, in order.
COLUMNS = ("tracker", "robot", "K", "sensing", "trajectory", "kind", "frame", "fitness", "mse1",
           "mse2", "optimum", "evaluations", "wall_us", "reversal")  # fmt: skip
#: Columns of a version-2 raw file: the CPU time per update as well.
COLUMNS_V2 = (*COLUMNS, "cpu_us")
#: Board versions: 1 (``tracking.md``, published, immutable) and 2 (CPU time per update, the
#: estimation floors of :mod:`contirob_gym.tracking.floor`, statistics rounded before ranking).
VERSIONS = (1, 2)
#: Name of the config entries that add an estimation floor (``bound``: crb or bcrb).
FLOOR = "floor"


@dataclass(frozen=True)
class TrackingConfig:
    """A tracking leaderboard: dataset split, robots (name -> K), sensing, trackers."""

    dataset: str
    split: str
    robots: dict[str, int]
    sensing: list[str]
    trackers: list[dict] = field(default_factory=list)
    raw: str = "leaderboards/raw/tracking-v1.csv.gz"
    page: str = "leaderboards/tracking.md"
    version: int = 1
    source: str = "configs/tracking/v1.yaml"


def load_config(path: str | Path) -> TrackingConfig:
    """Read and validate a tracking config (errors name the key and the file)."""
    path = Path(path)
    data = read_yaml(path)
    check_keys(
        data, {"dataset", "split", "robots", "sensing", "trackers", "raw", "page", "version"}, "",
        path,
    )  # fmt: skip
    for key in ("dataset", "split", "robots", "sensing", "trackers"):
        if key not in data:
            raise ConfigError(f"{path}: missing required key {key!r}")
    if data["split"] == "train":
        raise ConfigError(f"{path}: split must be val or test (trackers may learn from train)")
    bad = [s for s in data["sensing"] if s not in SENSING]
    if bad:
        raise ConfigError(f"{path}: unknown sensing {bad}; valid: {list(SENSING)}")
    version = data.get("version", 1)
    if version not in VERSIONS:
        raise ConfigError(f"{path}: version must be one of {list(VERSIONS)}, got {version!r}")
    names = sorted([*TRACKERS, "ppo", *([FLOOR] if version >= 2 else [])])
    for i, entry in enumerate(data["trackers"]):
        if not isinstance(entry, dict) or entry.get("name") not in names:
            raise ConfigError(f"{path}: trackers[{i}] must be a mapping with a name of {names}")
        if entry["name"] == FLOOR:
            from contirob_gym.tracking.floor import BOUNDS

            check_keys(entry, {"name", "bound", "tuned"}, f"trackers[{i}].", path)
            if entry.get("bound") not in BOUNDS:
                raise ConfigError(f"{path}: trackers[{i}].bound must be one of {list(BOUNDS)}")
            if entry["bound"] == "pcrb" and not isinstance(entry.get("tuned"), dict):
                raise ConfigError(
                    f"{path}: trackers[{i}]: bound pcrb needs the filters' tuned values "
                    "(tuned: {robot: {sensing: {q, rho, floor, strength}}})"
                )
    robots = data["robots"]
    if not isinstance(robots, dict) or not all(
        isinstance(k, int) and k >= 1 for k in robots.values()
    ):
        raise ConfigError(f"{path}: robots must map robot names to K >= 1")
    extra = {k: data[k] for k in ("raw", "page") if k in data}
    return TrackingConfig(
        data["dataset"], data["split"], dict(robots), list(data["sensing"]),
        [dict(t) for t in data["trackers"]], **extra, version=int(version),
        source=_source(path),
    )  # fmt: skip


def _source(path: Path) -> str:
    """The config's path as the page names it (relative to the repository when inside it)."""
    parts = path.resolve().parts
    if "configs" in parts:
        return "/".join(parts[len(parts) - 1 - parts[::-1].index("configs") :])
    return path.name


def _tracker(entry: dict, dataset: str, robot: str, K: int, root: Path) -> Tracker | None:
    """The tracker of a config entry for ``robot`` (``None``: the entry has no model for it).

    A ``regressor`` entry maps robots to model files (``models``, relative to ``root``).
    """
    settings = {k: v for k, v in entry.items() if k != "name"}
    if entry["name"] == "regressor":
        models = settings.pop("models", {})
        if robot not in models:
            return None
        return make_tracker("regressor", model=str(root / models[robot]), **settings)
    if entry["name"] != NearestFrameTracker.name:
        return make_tracker(entry["name"], **settings)
    from contirob_gym import datasets

    # the look-up table: every train frame and static train shape of the robot
    frames = datasets.load_trajectories(dataset, "train", robot).frames()
    static = datasets.load(dataset, "train", robot)
    points = np.concatenate([frames.division_points, static.division_points])
    tcp = np.concatenate([frames.tcp, static.tcp])
    coeffs = np.concatenate([frames.optimum(K).coeffs, static.optimum(K).coeffs])
    return NearestFrameTracker(points, tcp, coeffs, **settings)


def run_config(
    config: TrackingConfig, *, progress: bool = True, root: Path = Path(".")
) -> list[dict]:
    """Run every tracker on every robot and sensing variant; the raw rows (see COLUMNS)."""
    from contirob_gym import datasets

    rows: list[dict] = []
    for robot, K in config.robots.items():
        trajectories = datasets.load_trajectories(config.dataset, config.split, robot)
        for entry in config.trackers:
            if entry["name"] == FLOOR:  # a bound, not a tracker: no time, no evaluations
                rows.extend(_floor_rows(entry, config, trajectories, robot, K))
                continue
            if entry["name"] == "ppo":  # a policy of ContinuumTrack-v0, run through the env
                model = entry.get("models", {}).get(robot)
                if model is None:
                    continue
                from contirob_gym.tracking.ppo import track_policy

                for sensing in config.sensing:
                    rec = track_policy(root / model, trajectories, K, sensing)
                    rows.extend(_rows(rec, f"ppo({Path(model).name})", robot, K, sensing))
                continue
            tracker = _tracker(entry, config.dataset, robot, K, root)
            if tracker is None:
                continue
            for sensing in config.sensing:
                tracker.configure(robot, SENSING[sensing])
                rec = track(tracker, trajectories, K, sensing, progress=progress)
                rows.extend(_rows(rec, tracker.label, robot, K, sensing))
    return rows


def _floor_rows(
    entry: dict, config: TrackingConfig, trajectories: Any, robot: str, K: int
) -> list[dict]:
    """Raw rows of an estimation floor (``floor(<bound>)``) under every sensing variant."""
    from contirob_gym.tracking.floor import floor_records
    from contirob_gym.tracking.run import frame_records

    rows = []
    bound = entry["bound"]
    n, t = len(trajectories), trajectories.n_frames
    for sensing in config.sensing:
        values = entry.get("tuned", {}).get(robot, {}).get(sensing)
        if bound == "pcrb" and values is None:
            continue
        mse1, mse2 = floor_records(trajectories, K, SENSING[sensing], bound, config.dataset, values)
        nan = np.full((n, t), np.nan)
        rec = frame_records(
            trajectories, K, np.zeros((n, t, 2, K)), mse1 + mse2, mse1, mse2,
            np.zeros((n, t), dtype=np.int64), nan, nan,
        )  # fmt: skip
        rows.extend(_rows(rec, f"{FLOOR}({bound})", robot, K, sensing))
    return rows


def _rows(rec: FrameRecords, label: str, robot: str, K: int, sensing: str) -> list[dict]:
    rows = [
        {
            "tracker": label, "robot": robot, "K": K, "sensing": sensing,
            "trajectory": int(rec.trajectory[i]), "kind": int(rec.kind[i]),
            "frame": int(rec.frame[i]), "fitness": f"{rec.fitness[i]:.6e}",
            "mse1": f"{rec.mse1[i]:.6e}", "mse2": f"{rec.mse2[i]:.6e}",
            "optimum": f"{rec.optimum[i]:.6e}", "evaluations": int(rec.evaluations[i]),
            "wall_us": f"{rec.wall[i] * 1e6:.1f}", "reversal": int(rec.reversal[i]),
        }
        for i in range(rec.fitness.size)
    ]  # fmt: skip
    if rec.cpu is not None:
        for row, cpu in zip(rows, rec.cpu, strict=True):
            row["cpu_us"] = f"{cpu * 1e6:.1f}"
    return rows


#: Prefix of the raw file's first line, which records the package versions that produced it.
VERSIONS_PREFIX = "# versions: "


def write_raw(path: Path, rows: list[dict], versions: dict[str, str] | None = None) -> None:
    """Write the raw rows as deterministic gzip CSV (no timestamp in the gzip header), after a
    comment line with the package versions that produced them (when given)."""
    text = io.StringIO()
    if versions is not None:
        text.write(VERSIONS_PREFIX + json.dumps(versions, sort_keys=True) + "\n")
    columns = COLUMNS_V2 if rows and "cpu_us" in rows[0] else COLUMNS
    writer = csv.DictWriter(text, fieldnames=columns, lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as fh, gzip.GzipFile(fileobj=fh, mode="wb", mtime=0) as gz:
        gz.write(text.getvalue().encode())


def read_raw(path: str | Path) -> list[dict]:
    """The rows of a raw file (values as strings)."""
    return read_raw_versions(path)[0]


def read_raw_versions(path: str | Path) -> tuple[list[dict], dict[str, str] | None]:
    """The rows of a raw file and the package versions it records (``None`` in raw files
    written before the versions were recorded)."""
    with gzip.open(path, "rt", newline="") as fh:
        text = fh.read()
    versions = None
    if text.startswith(VERSIONS_PREFIX):
        first, text = text.split("\n", 1)
        versions = json.loads(first.removeprefix(VERSIONS_PREFIX))
    return list(csv.DictReader(io.StringIO(text, newline=""))), versions


def _records(rows: list[dict]) -> FrameRecords:
    def col(name: str, dtype: np.typing.DTypeLike) -> np.ndarray:
        return np.array([r[name] for r in rows], dtype=dtype)

    return FrameRecords(
        trajectory=col("trajectory", np.int64), frame=col("frame", np.int64),
        kind=col("kind", np.int64), fitness=col("fitness", float), mse1=col("mse1", float),
        mse2=col("mse2", float), optimum=col("optimum", float),
        evaluations=col("evaluations", np.int64), wall=col("wall_us", float) * 1e-6,
        reversal=col("reversal", np.int64).astype(bool), coeffs=None,
        cpu=col("cpu_us", float) * 1e-6 if rows and "cpu_us" in rows[0] else None,
    )  # fmt: skip


def scores(
    rows: list[dict], lengths: dict[str, float]
) -> dict[tuple[str, str, str], TrackingScores]:
    """Scores per (robot, sensing, tracker) of raw rows; ``lengths`` maps robot to L [m]."""
    groups: dict[tuple[str, str, str], list[dict]] = {}
    for r in rows:
        groups.setdefault((r["robot"], r["sensing"], r["tracker"]), []).append(r)
    return {key: score_frames(_records(g), lengths[key[0]]) for key, g in groups.items()}


def _fmt(x: float, digits: int = 3) -> str:
    if isinstance(x, float) and math.isnan(x):
        return "-"
    return f"{x:.{digits}g}"


def render(
    rows: list[dict],
    config: TrackingConfig,
    lengths: dict[str, float],
    versions: dict[str, str] | None = None,
) -> str:
    """The tracking leaderboard page (markdown) from raw rows and the versions they record."""
    if config.version >= 2:
        return render_v2(rows, config, lengths, versions)
    table = scores(rows, lengths)
    if versions is None:
        provenance = ("Package versions: not recorded in this raw file (it predates the "
                      "versions line that `contirob track` now writes).")  # fmt: skip
    else:
        provenance = "Package versions: " + ", ".join(f"{k} {v}" for k, v in versions.items())
    lines = [
        "# Tracking leaderboard",
        "",
        f"Dataset `{config.dataset}`, split `{config.split}`: closed-loop trajectories at 50 Hz, "
        "every frame identified before the next arrives, scored against the noise-free frame. "
        f"A frame is *solved* when its RMS backbone error is at most {100 * SOLVED_FRACTION:g} % "
        "of L. Generated by `contirob track configs/tracking/v1.yaml` from "
        f"`{config.raw}` (one row per frame); `contirob track ... --check` regenerates it.",
        "",
        "Columns: mean and 95th-percentile true fitness (MSE1 + MSE2) and RMS backbone error "
        "[mm]; share of frames solved; frames until first solved (median over trajectories); "
        "share of tip reversals after lock at which the frame is solved (number of such "
        "reversals); median fitness / reference optimum; evaluations per frame (a Jacobian "
        "counts 6); wall time per update (mean / p99, microseconds) and the share of one core "
        "it takes at 50 Hz.",
        "",
        provenance,
        "",
    ]
    for robot, K in config.robots.items():
        for sensing in config.sensing:
            keys = [k for k in table if k[0] == robot and k[1] == sensing]
            if not keys:
                continue
            keys.sort(key=lambda k: (table[k].mean_fitness, k[2]))
            first = table[keys[0]]
            lines += [
                f"## {robot}, K = {K}, sensing `{sensing}`",
                "",
                f"{first.trajectories} trajectories, {first.frames} frames, L = "
                f"{lengths[robot]:g} m.",
                "",
                "| # | tracker | mean fitness | p95 fitness | mean RMS mm | p95 RMS mm "
                "| solved | first solved | lock at reversals | gap | evals/frame | wall us "
                "| core at 50 Hz |",
                "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
            ]
            for rank, key in enumerate(keys, 1):
                s = table[key]
                lines.append(
                    f"| {rank} | `{key[2]}` | {_fmt(s.mean_fitness)} | {_fmt(s.p95_fitness)} | "
                    f"{_fmt(s.mean_rms_mm)} | {_fmt(s.p95_rms_mm)} | {100 * s.solved:.1f} % | "
                    f"{s.first_solved:g} | {_fmt(100 * s.lock_at_reversals, 3)} % "
                    f"({s.reversals}) | {_fmt(s.gap)} | {s.evaluations:.1f} | "
                    f"{s.wall_mean_us:.0f} / {s.wall_p99_us:.0f} | {100 * s.core_share:.2f} % |"
                )
            lines.append("")
    return "\n".join(lines)


def _rounded_scores(s: TrackingScores) -> TrackingScores:
    """Every statistic rounded (:func:`contirob_gym.leaderboard.precision.rounded`), so that
    a page ranks and prints the same on any CPU (docs/design.md §6)."""
    import dataclasses

    from contirob_gym.leaderboard.precision import rounded

    values: dict[str, Any] = {
        f.name: rounded(getattr(s, f.name))
        for f in dataclasses.fields(s)
        if isinstance(getattr(s, f.name), float)
    }
    return dataclasses.replace(s, **values)


def _us(mean: float, p99: float) -> str:
    return "-" if math.isnan(mean) else f"{mean:.0f} / {p99:.0f}"


def _share(x: float) -> str:
    return "-" if math.isnan(x) else f"{100 * x:.2f} %"


def render_v2(
    rows: list[dict],
    config: TrackingConfig,
    lengths: dict[str, float],
    versions: dict[str, str] | None = None,
) -> str:
    """The version-2 page: the version-1 columns, the CPU time per update, and the estimation
    floors of every variant above the ranked trackers (statistics rounded before they are
    ranked or printed; rows equal at that precision share a rank, listed by label)."""
    from contirob_gym.leaderboard.precision import shared_ranks

    table = {k: _rounded_scores(v) for k, v in scores(rows, lengths).items()}
    provenance = (
        "Package versions: not recorded."
        if versions is None
        else "Package versions: " + ", ".join(f"{k} {v}" for k, v in versions.items())
    )
    lines = [
        f"# Tracking leaderboard, version {config.version}",
        "",
        f"Dataset `{config.dataset}`, split `{config.split}`: closed-loop trajectories at 50 Hz, "
        "every frame identified before the next arrives, scored against the noise-free frame. "
        f"A frame is *solved* when its RMS backbone error is at most {100 * SOLVED_FRACTION:g} % "
        f"of L. Generated by `contirob track {config.source}` from `{config.raw}` (one row per "
        "frame); `contirob track ... --check` regenerates it from that file, on any CPU (every "
        "statistic is rounded to 10 significant digits before it is ranked or printed). "
        "Version 1 (`leaderboards/tracking.md`) is unchanged; this version adds the temporal "
        "filters (`contirob_gym.tracking.filters`), the CPU time per update and the estimation "
        "floor of every variant.",
        "",
        "Columns: as version 1 (mean and 95th-percentile true fitness and RMS backbone error "
        "[mm]; share of frames solved; frames until first solved; share of tip reversals after "
        "lock at which the frame is solved; median fitness / reference optimum; evaluations per "
        "frame, a Jacobian counting 6; wall time per update, mean / p99 us), then the CPU time "
        "of the process per update (mean / p99 us, `time.process_time`: it leaves out the time "
        "other processes hold the CPU, though contention for shared cores and caches on a "
        "loaded machine still inflates it) and the share of one core that CPU time takes at "
        "50 Hz (the budget is 1 %, 200 us). Floors have no time or evaluations.",
        "",
        "Floors (`floor(...)` rows, not trackers; `contirob_gym.tracking.floor`): per frame, the "
        "reference optimum's error plus the Cramer-Rao spread `tr(J_p C J_p^T)` of the shape "
        "at the truth. `floor(crb)`: `C` the CRB of the stated noise (the TCP vector, and the "
        "points when noise-free, as exact constraints; `inf` where a direction is neither "
        "sensed nor fixed). `floor(bcrb)`: the Bayesian (Van Trees) bound with the learned "
        "prior of the train optima and the model's own error as noise. Both bound one-frame "
        "estimators; a temporal filter, which also assumes a smooth motion, can go below them.",
        "",
        provenance,
        "",
    ]
    for robot, K in config.robots.items():
        for sensing in config.sensing:
            keys = [k for k in table if k[0] == robot and k[1] == sensing]
            if not keys:
                continue
            floors = sorted(k for k in keys if k[2].startswith(f"{FLOOR}("))
            ranked = sorted(
                (k for k in keys if k not in floors), key=lambda k: (table[k].mean_fitness, k[2])
            )
            ranks = shared_ranks([table[k].mean_fitness for k in ranked])
            first = table[keys[0]]
            lines += [
                f"## {robot}, K = {K}, sensing `{sensing}`",
                "",
                f"{first.trajectories} trajectories, {first.frames} frames, L = "
                f"{lengths[robot]:g} m.",
                "",
                "| # | tracker | mean fitness | p95 fitness | mean RMS mm | p95 RMS mm "
                "| solved | first solved | lock at reversals | gap | evals/frame | wall us "
                "| CPU us | CPU core at 50 Hz |",
                "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
            ]
            for rank, key in [*(("-", k) for k in floors), *zip(ranks, ranked, strict=True)]:
                s = table[key]
                lines.append(
                    f"| {rank} | `{key[2]}` | {_fmt(s.mean_fitness)} | {_fmt(s.p95_fitness)} | "
                    f"{_fmt(s.mean_rms_mm)} | {_fmt(s.p95_rms_mm)} | {100 * s.solved:.1f} % | "
                    f"{s.first_solved:g} | {_fmt(100 * s.lock_at_reversals, 3)} % "
                    f"({s.reversals}) | {_fmt(s.gap)} | {s.evaluations:.1f} | "
                    f"{_us(s.wall_mean_us, s.wall_p99_us)} | {_us(s.cpu_mean_us, s.cpu_p99_us)} "
                    f"| {_share(s.cpu_core_share)} |"
                )
            lines.append("")
    return "\n".join(lines)


def _lengths(config: TrackingConfig) -> dict[str, float]:
    from contirob_gym import datasets

    meta = datasets.manifest(config.dataset)
    return {robot: float(meta["robots"][robot]["length"]) for robot in config.robots}


def main(argv: list[str] | None = None, prog: str = "contirob track") -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(prog=prog, description=doc_summary(__doc__))
    parser.add_argument(
        "config", help="tracking config or shipped name, e.g. v1 (configs/tracking/v1.yaml)"
    )
    parser.add_argument(
        "--check",
        action="store_true",
        help="re-render the page from the committed raw file; exit 1 if it differs",
    )
    parser.add_argument(
        "--render", action="store_true", help="re-render the page from the raw file without running"
    )
    parser.add_argument(
        "--root",
        type=Path,
        default=Path("."),
        help="folder the config's raw and page paths are relative to",
    )
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bars")
    args = parser.parse_args(argv)  # fmt: skip
    try:
        config = load_config(resolve_config(args.config, "tracking"))
    except ConfigError as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return 2
    raw, page = args.root / config.raw, args.root / config.page
    if args.check or args.render:
        if not raw.exists():
            print(f"{prog}: no raw file {raw}; run the config first", file=sys.stderr)
            return 2
        rows, versions = read_raw_versions(raw)
        text = render(rows, config, _lengths(config), versions)
        if args.check:
            same = page.exists() and page.read_text() == text
            print(f"{page}: {'up to date' if same else 'DIFFERS from its raw file'}")
            return 0 if same else 1
        page.write_text(text)
        print(f"wrote {page}")
        return 0
    from contirob_gym._machine import package_versions

    rows = run_config(config, progress=not args.no_progress, root=args.root)
    write_raw(raw, rows, package_versions())
    page.parent.mkdir(parents=True, exist_ok=True)
    rows, versions = read_raw_versions(raw)
    page.write_text(render(rows, config, _lengths(config), versions))
    print(f"wrote {raw} ({len(rows)} frames) and {page}")
    return 0
