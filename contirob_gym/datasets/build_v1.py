"""Dataset v1 build: loaded, twisted static shapes and closed-loop trajectories.

``contirob generate-dataset configs/dataset_v1.yaml`` dispatches here for every config with a
``trajectories`` section. For each robot of the config (straight or helical tendon routing):

**Static shapes.** Shape ``i`` of a split draws a scenario from its own seed
``SeedSequence([seed, robot index, split index, 0, i, attempt])``: set-points as in v0
(:func:`~contirob_gym.control.scenarios.sample_setpoints`), gravity in any base orientation
(uniform on the sphere: upright, horizontal or hanging robots), a tip payload and an unknown
tip force (uniform direction, magnitude uniform up to ``loads.tip_force_max``) that the
controller does not model. The fractional-order closed loop settles the robot
(:func:`~contirob_gym.control.simulate_closed_loop`).

**Trajectories.** Trajectory ``i`` (seed ``[..., 1, i, attempt]``) draws loads the same way and
a set-point schedule of kind ``kinds[i % len(kinds)]``
(:func:`~contirob_gym.control.trajectory.sample_schedule`: steps, ramps, fast zigzags), and the
closed loop runs it for ``duration`` seconds at 50 Hz
(:func:`~contirob_gym.control.trajectory.simulate_trajectory`); every frame is stored.
Splits are made by trajectory, so no train frame is a near-copy of a test frame.

**Reference optima** (:func:`contirob_gym.optimum.batch_optimum`): at every ``K``,
:func:`contirob_gym.identify` from the straight rod (with its fallback), from ``starts``
deterministic random starts and from the optimum at the previous ``K``; the best wins and
``hits`` counts the starts that reached it. Along a trajectory every frame's optimum is also
checked from the previous frame's coefficients, frame by frame.

**Reliability.** A scenario whose statics do not converge, whose static loop does not settle, or
whose trajectory needs more than Newton's method warm-started from the previous frame at some
frame (``strict``: load continuation could land on another equilibrium branch, and the shape
would jump between frames) is recorded in the build log (``{version}.build-log.jsonl`` beside
the archive: robot, split, index, attempt, reason and the inputs) and replaced deterministically
by the next attempt's draw, never stored. Every finished job is kept in ``{version}.parts/``
(one ``.npz`` each, written atomically, beside the config they were built with), so a killed
build resumes where it stopped and produces the same bytes; parts of another config are refused.

Storage: division points, TCP vectors and optima are float64 (the metrics and the stored optima
need them); the drawn backbone, tensions and tilts are float32 (drawing and provenance only).
"""

from __future__ import annotations

import concurrent.futures as cf
import json
import math
import os
import sys
import time
from collections.abc import Iterable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypedDict

import numpy as np
from tqdm import tqdm

from contirob_gym._config_io import ConfigError, check_keys, resolve_config, validate_settings
from contirob_gym._machine import fingerprint
from contirob_gym.datasets import FRAME_DT, SPLITS
from contirob_gym.datasets._store import write_archive
from contirob_gym.kinematics import N_DIVISIONS

if TYPE_CHECKING:
    from contirob_gym.physics import Robot

#: One job's fields: arrays, and numpy scalars for the per-shape numbers.
Fields = dict[str, np.ndarray | np.generic]

__all__ = [
    "ROBOTS_V1",
    "DatasetConfigV1",
    "build_static_shape",
    "build_trajectory",
    "build_v1",
    "load_config_v1",
    "main",
]

#: Robots a v1 config may name: (factory in :mod:`contirob_gym.physics`, its keywords). The
#: one-segment helical robot's tendons make half a turn over the segment: a quarter turn is
#: still fitted by K = 3 to about 4e-8 (a near-arc), half a turn leaves about 2e-6.
ROBOTS_V1 = {
    "one_segment": ("one_segment_robot", {}),
    "two_segment": ("two_segment_robot", {}),
    "one_segment_helical": ("one_segment_helical_robot", {"turns": 0.5}),
    "two_segment_helical": ("two_segment_helical_robot", {"turns": 0.25}),
}
#: Attempts per shape or trajectory before the build gives up on a seed.
MAX_ATTEMPTS = 20


@dataclass(frozen=True)
class Sizes:
    """Items per split."""

    train: int = 0
    val: int = 0
    test: int = 0

    def __post_init__(self) -> None:
        for name in SPLITS:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise ValueError(f"{name} must be an integer >= 0, got {value!r}")


@dataclass(frozen=True)
class Loads:
    """Load ranges of every scenario (SI units)."""

    payload_range: list[float] = field(default_factory=lambda: [0.0, 0.02])
    max_gravity_angle: float = math.pi
    gravity_magnitude: float = 9.80665
    tip_force_max: float = 0.1

    def __post_init__(self) -> None:
        lo_hi = self.payload_range
        if len(lo_hi) != 2 or not 0.0 <= lo_hi[0] <= lo_hi[1]:
            raise ValueError("payload_range must be [low, high] with 0 <= low <= high (kg)")
        if not 0.0 <= self.max_gravity_angle <= math.pi:
            raise ValueError("max_gravity_angle must be in [0, pi]")
        if self.gravity_magnitude < 0.0 or self.tip_force_max < 0.0:
            raise ValueError("gravity_magnitude and tip_force_max must be >= 0")


@dataclass(frozen=True)
class RobotV1:
    """Split sizes of one robot's static shapes and trajectories, and its load ranges
    (``None``: the config's ``loads``)."""

    static: Sizes = field(default_factory=Sizes)
    trajectories: Sizes = field(default_factory=Sizes)
    loads: Loads | None = None


@dataclass(frozen=True)
class Trajectories:
    """Duration, kinds and actuator slew rate [N/s] of the closed-loop trajectories."""

    duration: float = 5.0
    kinds: list[str] = field(default_factory=lambda: ["steps", "ramps", "zigzag"])
    tension_rate: float = 25.0

    def __post_init__(self) -> None:
        from contirob_gym.control.trajectory import TRAJECTORY_KINDS

        if not self.duration > 0.0:
            raise ValueError("duration must be > 0 (s)")
        if not self.tension_rate > 0.0:
            raise ValueError("tension_rate must be > 0 (N/s)")
        bad = [k for k in self.kinds if k not in TRAJECTORY_KINDS]
        if not self.kinds or bad:
            raise ValueError(f"kinds must be a non-empty subset of {TRAJECTORY_KINDS}, got {bad}")

    @property
    def n_frames(self) -> int:
        """Frames per trajectory at 50 Hz (``duration / dt + 1``, the first at t = 0)."""
        return round(self.duration / FRAME_DT) + 1


@dataclass(frozen=True)
class OptimumV1:
    """Reference-optimum settings: ``K`` values, random starts and their scale."""

    K: list[int] = field(default_factory=lambda: [3, 5])
    starts: int = 8
    start_scale: float = math.pi / 2

    def __post_init__(self) -> None:
        if not self.K or any(k < 1 for k in self.K):
            raise ValueError(f"K must be a non-empty list of integers >= 1, got {self.K}")
        if self.starts < 0 or not self.start_scale > 0:
            raise ValueError("starts must be >= 0 and start_scale > 0")


@dataclass(frozen=True)
class DatasetConfigV1:
    """A v1-format dataset build (see the module docstring)."""

    version: str
    seed: int
    robots: dict[str, RobotV1]
    loads: Loads = field(default_factory=Loads)
    trajectories: Trajectories = field(default_factory=Trajectories)
    optimum: OptimumV1 = field(default_factory=OptimumV1)
    backbone_stride: int = 4
    max_time: float = 5.0

    def as_dict(self) -> dict:
        return asdict(self)

    def robot_loads(self, name: str) -> Loads:
        """The load ranges of robot ``name`` (its own, else the config's)."""
        own = self.robots[name].loads
        return self.loads if own is None else own


def load_config_v1(path: str | Path) -> DatasetConfigV1:
    """Read and validate a v1 dataset YAML (unknown keys are errors naming key and file)."""
    from contirob_gym.datasets.build import read_config_header

    path = Path(path)
    allowed = {"version", "seed", "robots", "loads", "trajectories", "optimum", "backbone_stride",
               "max_time"}  # fmt: skip
    data, stride = read_config_header(path, allowed, 4)
    robots = {}
    try:
        for name, settings in data["robots"].items():
            if name not in ROBOTS_V1:
                raise ConfigError(f"{path}: unknown robot {name!r}; valid: {list(ROBOTS_V1)}")
            settings = settings or {}
            check_keys(settings, {"static", "trajectories", "loads"}, f"robots.{name}.", path)
            robots[name] = RobotV1(
                **{
                    part: Sizes(**validate_settings(Sizes, settings.get(part), f"robots.{name}."
                                                    f"{part}", path))
                    for part in ("static", "trajectories")
                },
                loads=None if settings.get("loads") is None else Loads(
                    **validate_settings(Loads, settings["loads"], f"robots.{name}.loads", path)),
            )  # fmt: skip
        loads = Loads(**validate_settings(Loads, data.get("loads"), "loads", path))
        traj = Trajectories(
            **validate_settings(Trajectories, data.get("trajectories"), "trajectories", path)
        )
        optimum = OptimumV1(**validate_settings(OptimumV1, data.get("optimum"), "optimum", path))
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{path}: {exc}") from exc
    max_time = data.get("max_time", 5.0)
    if not isinstance(max_time, int | float) or not max_time > 0:
        raise ConfigError(f"{path}: max_time must be a number > 0, got {max_time!r}")
    return DatasetConfigV1(
        data["version"], data["seed"], robots, loads, traj, optimum, stride, float(max_time)
    )


def robot_v1(name: str) -> Robot:
    """The :class:`~contirob_gym.physics.Robot` of a v1 robot name."""
    from contirob_gym import physics

    if name not in ROBOTS_V1:
        raise ValueError(f"unknown robot {name!r}; valid: {list(ROBOTS_V1)}")
    factory, kwargs = ROBOTS_V1[name]
    return getattr(physics, factory)(**kwargs)


class _DrawnLoads(TypedDict):
    gravity: np.ndarray
    payload_mass: float
    tip_force: np.ndarray


def _draw_loads(loads: Loads, rng: np.random.Generator) -> _DrawnLoads:
    """Gravity (uniform on the cap within ``max_gravity_angle`` of -z), payload, tip force."""
    cos_a = rng.uniform(math.cos(loads.max_gravity_angle), 1.0)
    azimuth = rng.uniform(-math.pi, math.pi)
    sin_a = math.sqrt(max(0.0, 1.0 - cos_a * cos_a))
    gravity = loads.gravity_magnitude * np.array(
        [sin_a * math.cos(azimuth), sin_a * math.sin(azimuth), -cos_a]
    )
    payload = float(rng.uniform(loads.payload_range[0], loads.payload_range[1]))
    direction = rng.normal(size=3)
    direction /= np.linalg.norm(direction)
    force = float(rng.uniform(0.0, loads.tip_force_max)) * direction
    return {"gravity": gravity, "payload_mass": payload, "tip_force": force}


def _failure(
    robot: str, split: str, part: str, index: int, attempt: int, why: str, **inputs: object
) -> dict[str, Any]:
    return {
        "robot": robot,
        "split": split,
        "part": part,
        "index": int(index),
        "attempt": int(attempt),
        "reason": why,
        "inputs": {k: np.asarray(v).tolist() for k, v in inputs.items()},
    }


def _optima(
    config: DatasetConfigV1,
    points: np.ndarray,
    tcp: np.ndarray,
    length: float,
    key: list[int],
    chain: bool,
    counts: bool = False,
) -> dict[str, np.ndarray]:
    """Reference optima of a batch of shapes (leading shape ``lead``) at every ``K`` of the config,
    by :func:`contirob_gym.optimum.batch_optimum` from the seed ``[*key, 1000 + K]``; with
    ``counts`` also ``optimum_k{K}/forward`` and ``/jacobians``, what each ``K``'s fits cost."""
    from contirob_gym.optimum import batch_optimum

    out: dict[str, np.ndarray] = {}
    previous = None
    lead = points.shape[:-2]
    for K in sorted(config.optimum.K):
        rng = np.random.default_rng(np.random.SeedSequence([*key, 1000 + K]))
        starts = rng.uniform(-1.0, 1.0, (config.optimum.starts, 2, K))
        starts *= config.optimum.start_scale / (np.arange(K) + 1.0)
        extra = None
        if previous is not None:
            extra = np.pad(previous, [(0, 0)] * (previous.ndim - 1) + [(0, K - previous.shape[-1])])
        opt = batch_optimum(
            points.reshape(-1, N_DIVISIONS, 3),
            tcp.reshape(-1, 3),
            length,
            K,
            starts,
            extra=None if extra is None else extra.reshape(-1, 2, K),
            chain=chain,
            counts=counts,
        )
        previous = opt["coeffs"].reshape(*lead, 2, K)
        for name, value in opt.items():
            out[f"optimum_k{K}/{name}"] = value.reshape(*lead, *value.shape[1:])
    return out


def build_static_shape(
    config: DatasetConfigV1, robot_name: str, split: str, index: int
) -> tuple[Fields, list[dict]]:
    """Static shape ``index`` of ``robot_name``/``split``: (fields, build-log records)."""
    from contirob_gym.control import simulate_closed_loop
    from contirob_gym.control.scenarios import sample_setpoints
    from contirob_gym.physics import StaticsConvergenceError

    robot = robot_v1(robot_name)
    key = [config.seed, list(ROBOTS_V1).index(robot_name), SPLITS.index(split), 0, index]
    log: list[dict] = []
    for attempt in range(MAX_ATTEMPTS):
        rng = np.random.default_rng(np.random.SeedSequence([*key, attempt]))
        scenario = sample_setpoints(robot, rng, payload_range=(0.0, 0.0))
        loads = _draw_loads(config.robot_loads(robot_name), rng)
        inputs = {
            "inclination": scenario.setpoints.inclination,
            "orientation": scenario.setpoints.orientation,
            **loads,
        }
        try:
            loop = simulate_closed_loop(
                robot, scenario.setpoints, max_time=config.max_time, **loads
            )
        except StaticsConvergenceError as exc:
            log.append(_failure(robot_name, split, "static", index, attempt, str(exc), **inputs))
            continue
        if loop.settled:
            break
        log.append(
            _failure(robot_name, split, "static", index, attempt, "closed loop did not settle "
                     f"in {config.max_time} s (final tilt error {loop.tilt_error[-1].max():.3g} "
                     "rad)", **inputs)
        )  # fmt: skip
    else:
        raise RuntimeError(
            f"{robot_name}/{split}/{index}: no settled closed loop in {MAX_ATTEMPTS} attempts"
        )
    from contirob_gym.control.trajectory import division_nodes

    st = loop.statics
    length = robot.rod.length
    points = st.positions[division_nodes(st, length)]
    tcp = st.rotations[-1][:, 2]
    out: Fields = {
        "backbone": st.positions[:: config.backbone_stride].astype(np.float32),
        "division_points": points,
        "tcp": tcp,
        "inputs/inclination": scenario.setpoints.inclination,
        "inputs/orientation": scenario.setpoints.orientation,
        "inputs/payload_mass": np.float64(loads["payload_mass"]),
        "inputs/gravity": np.asarray(loads["gravity"], float),
        "inputs/tip_force": np.asarray(loads["tip_force"], float),
        "inputs/tensions": np.asarray(loop.tensions[-1], np.float32),
        "inputs/settle_time": np.float64(loop.time[-1]),
        "inputs/attempts": np.int64(attempt + 1),
    }
    optima = _optima(config, points[None], tcp[None], length, key, chain=False)
    out.update({k: v[0] for k, v in optima.items()})  # (the one shape of the batch)
    return out, log


def build_trajectory(
    config: DatasetConfigV1, robot_name: str, split: str, index: int
) -> tuple[Fields, list[dict]]:
    """Trajectory ``index`` of ``robot_name``/``split``: (fields, build-log records)."""
    from contirob_gym.control.trajectory import sample_schedule, simulate_trajectory
    from contirob_gym.physics import StaticsConvergenceError

    robot = robot_v1(robot_name)
    key = [config.seed, list(ROBOTS_V1).index(robot_name), SPLITS.index(split), 1, index]
    kinds = config.trajectories.kinds
    kind = kinds[index % len(kinds)]
    n_frames = config.trajectories.n_frames
    log: list[dict] = []
    for attempt in range(MAX_ATTEMPTS):
        rng = np.random.default_rng(np.random.SeedSequence([*key, attempt]))
        loads = _draw_loads(config.robot_loads(robot_name), rng)
        schedule = sample_schedule(robot, rng, kind, config.trajectories.duration)
        try:
            traj = simulate_trajectory(
                robot, schedule, n_frames, strict=True,
                tension_rate=config.trajectories.tension_rate, **loads,
            )  # fmt: skip
            break
        except StaticsConvergenceError as exc:
            log.append(
                _failure(robot_name, split, "trajectory", index, attempt, str(exc),
                         schedule_times=schedule.times, schedule_tilts=schedule.tilts, **loads)
            )  # fmt: skip
    else:
        raise RuntimeError(f"{robot_name}/{split}/trajectory {index}: no solve in {MAX_ATTEMPTS}")
    speed = traj.tip_speed
    out: Fields = {
        "division_points": traj.division_points,
        "tcp": traj.tcp,
        "inputs/kind": np.int64(list(config.trajectories.kinds).index(kind)),
        "inputs/setpoint_tilt": traj.setpoint_tilt.astype(np.float32),
        "inputs/tilt": traj.tilt.astype(np.float32),
        "inputs/tensions": traj.tensions.astype(np.float32),
        "inputs/payload_mass": np.float64(loads["payload_mass"]),
        "inputs/gravity": np.asarray(loads["gravity"], float),
        "inputs/tip_force": np.asarray(loads["tip_force"], float),
        "inputs/attempts": np.int64(attempt + 1),
        "inputs/tip_speed_max": np.float64(speed.max()),
        "inputs/tip_speed_mean": np.float64(speed.mean()),
    }
    out.update(_optima(config, traj.division_points, traj.tcp, robot.rod.length, key, chain=True))
    return out, log


def _job(args: tuple) -> tuple[tuple, Fields, list[dict]]:
    config, robot_name, split, part, index = args
    fn = build_static_shape if part == "static" else build_trajectory
    shape, log = fn(config, robot_name, split, index)
    return (robot_name, split, part, index), shape, log


def _part_path(parts: Path, job_key: tuple) -> Path:
    robot_name, split, part, index = job_key
    return parts / f"{robot_name}-{split}-{part}-{index:05d}.npz"


def _save_part(path: Path, shape: Fields, log: list[dict]) -> None:
    tmp = path.with_suffix(".tmp.npz")
    arrays = {k.replace("/", "__"): np.asarray(v) for k, v in shape.items()}
    # numpy's stubs: a ``**`` mapping might name savez's allow_pickle keyword
    np.savez(tmp, __log__=np.array(json.dumps(log, sort_keys=True)), **arrays)  # type: ignore[arg-type]
    os.replace(tmp, path)


def _load_part(path: Path) -> tuple[Fields, list[dict]]:
    with np.load(path, allow_pickle=False) as data:
        log = json.loads(str(data["__log__"]))
        shape = {k.replace("__", "/"): data[k] for k in data.files if k != "__log__"}
    return shape, log


def build_v1(
    config: DatasetConfigV1,
    parts: Path,
    *,
    workers: int | None = None,
    progress: bool = True,
    limit: int | None = None,
) -> tuple[dict[str, np.ndarray], list[dict]]:
    """Build (or resume) every job of ``config``; return (archive arrays, build-log records).

    Parameters
    ----------
    config : DatasetConfigV1
    parts : Path
        Folder of the finished jobs (created; existing parts are reused, not recomputed).
    workers : int, optional
        Worker processes (default: all cores); 1 runs in this process.
    progress : bool
        Show a tqdm progress bar.
    limit : int, optional
        Only the first ``limit`` items of every split and part.

    Returns
    -------
    arrays : dict of str to ndarray
        ``{robot}/{split}/{field}`` (static) and ``{robot}/{split}/trajectories/{field}``.
    log : list of dict
        Every replaced scenario, in job order.
    """
    parts.mkdir(parents=True, exist_ok=True)
    stamp = parts / "config.json"
    text = json.dumps(config.as_dict(), sort_keys=True, indent=1) + "\n"
    if stamp.exists() and stamp.read_text() != text:
        raise ValueError(
            f"{parts} holds the parts of another config (see {stamp.name}); resume only with the "
            "same config, or delete the folder to start over"
        )
    stamp.write_text(text)
    jobs: list[tuple[DatasetConfigV1, str, str, str, int]] = []
    for robot_name, settings in config.robots.items():
        for part in ("static", "trajectories"):
            sizes = getattr(settings, part)
            for split in SPLITS:
                n = getattr(sizes, split)
                n = n if limit is None else min(limit, n)
                # trajectories first: they are the longest jobs
                jobs.extend((config, robot_name, split, part, i) for i in range(n))
    jobs.sort(key=lambda j: j[3] != "trajectories")
    results: dict[tuple, tuple[Fields, list[dict]]] = {}
    todo = []
    for job in jobs:
        path = _part_path(parts, job[1:])
        if path.exists():
            results[job[1:]] = _load_part(path)
        else:
            todo.append(job)
    bar = tqdm(total=len(jobs), initial=len(results), desc=f"dataset {config.version}",
               unit="job", disable=not progress)  # fmt: skip
    workers = (os.cpu_count() or 1) if workers is None else workers

    def done(job_key: tuple, shape: Fields, log: list[dict]) -> None:
        _save_part(_part_path(parts, job_key), shape, log)
        results[job_key] = (shape, log)
        bar.update()

    if workers <= 1:
        for job in todo:
            done(*_job(job))
    else:
        with cf.ProcessPoolExecutor(max_workers=workers) as pool:
            for out in pool.map(_job, todo, chunksize=1):
                done(*out)
    bar.close()
    arrays: dict[str, np.ndarray] = {}
    log: list[dict] = []
    for robot_name in config.robots:
        for split in SPLITS:
            for part in ("static", "trajectories"):
                keys = sorted(k for k in results if k[:3] == (robot_name, split, part))
                if not keys:
                    continue
                prefix = f"{robot_name}/{split}/" + ("" if part == "static" else "trajectories/")
                arrays[prefix + "ids"] = np.array([k[3] for k in keys], dtype=np.int64)
                for name in results[keys[0]][0]:
                    arrays[prefix + name] = np.stack([results[k][0][name] for k in keys])
                for k in keys:
                    log.extend(results[k][1])
    return arrays, log


def _statistics(config: DatasetConfigV1, arrays: dict[str, np.ndarray]) -> dict:
    stats: dict = {}
    kinds = list(config.trajectories.kinds)
    for robot_name in config.robots:
        for split in SPLITS:
            for part, sub in (("static", ""), ("trajectories", "trajectories/")):
                prefix = f"{robot_name}/{split}/{sub}"
                if prefix + "ids" not in arrays:
                    continue
                entry: dict = {"n": int(arrays[prefix + "ids"].shape[0])}
                for K in config.optimum.K:
                    f = arrays[f"{prefix}optimum_k{K}/fitness"]
                    hits = arrays[f"{prefix}optimum_k{K}/hits"]
                    entry[f"optimum_k{K}"] = {
                        "median": float(np.median(f)),
                        "min": float(f.min()),
                        "max": float(f.max()),
                        "share_above_1e-6": float(np.mean(f > 1e-6)),
                        "min_hits": int(hits.min()),
                        "median_hits": float(np.median(hits)),
                    }
                entry["mean_attempts"] = float(arrays[prefix + "inputs/attempts"].mean())
                if part == "trajectories":
                    entry["frames"] = int(np.prod(arrays[prefix + "tcp"].shape[:2]))
                    kind = arrays[prefix + "inputs/kind"]
                    vmax = arrays[prefix + "inputs/tip_speed_max"]
                    vmean = arrays[prefix + "inputs/tip_speed_mean"]
                    entry["tip_speed"] = {
                        kinds[k]: {
                            "mean": float(vmean[kind == k].mean()),
                            "max": float(vmax[kind == k].max()),
                        }
                        for k in sorted(set(kind.tolist()))
                    }
                    chain = arrays[f"{prefix}optimum_k{config.optimum.K[0]}/chain_improved"]
                    entry["frames_improved_by_previous_frame"] = int(chain.sum())
                stats[f"{robot_name}/{split}/{part}"] = entry
    return stats


def robots_manifest(names: Iterable[str]) -> dict:
    """Manifest entry of each robot: length, name, segments and tendon routing."""
    out = {}
    for name in names:
        robot = robot_v1(name)
        out[name] = {
            "length": float(robot.rod.length),
            "name": robot.name,
            "n_segments": len(robot.segment_ends),
            "factory": ROBOTS_V1[name][0],
            "factory_kwargs": dict(ROBOTS_V1[name][1]),
            "twist": [float(t.twist) for t in robot.tendons],
        }
    return out


def main(argv: list[str] | None = None, prog: str = "contirob generate-dataset") -> int:
    """Command-line entry point of a v1-format build (see :mod:`contirob_gym.datasets.build`)."""
    from contirob_gym.datasets.build import build_parser, output_folder

    parser = build_parser(prog, __doc__.split("\n\n")[0], "configs/dataset_v1.yaml")
    args = parser.parse_args(argv)
    try:
        config = load_config_v1(resolve_config(args.config, "dataset"))
    except ConfigError as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return 2
    out_dir = output_folder(args, config.version, prog)
    if out_dir is None:
        return 2
    suffix = "" if args.limit is None else f".limit{args.limit}"
    parts = out_dir / f"{config.version}{suffix}.parts"
    start = time.perf_counter()
    arrays, log = build_v1(
        config, parts, workers=args.workers, progress=not args.no_progress, limit=args.limit
    )
    elapsed = time.perf_counter() - start
    n_frames = config.trajectories.n_frames
    manifest = {
        "version": config.version,
        "config": config.as_dict(),
        "robots": robots_manifest(config.robots),
        "trajectories": {"dt": FRAME_DT, "n_frames": n_frames, "kinds": config.trajectories.kinds},
        "limit": args.limit,
        "statistics": _statistics(config, arrays),
        "replaced": len(log),
        "build": {"seconds": round(elapsed, 1), "workers": args.workers or os.cpu_count()},
        # what decides the last bits: a rebuild is compared byte for byte only where it matches
        "platform": fingerprint(),
    }
    path = out_dir / f"{config.version}.zip"
    digest = write_archive(path, arrays, manifest)
    log_path = out_dir / f"{config.version}.build-log.jsonl"
    log_path.write_text("".join(json.dumps(r, sort_keys=True) + "\n" for r in log))
    size = path.stat().st_size / 1e6
    print(f"wrote {path} ({size:.1f} MB, sha256 {digest}) in {elapsed:.0f} s; {len(log)} "
          f"scenarios replaced (see {log_path.name})")  # fmt: skip
    for name, entry in manifest["statistics"].items():
        parts_txt = [f"{name}: n={entry['n']}"]
        for K in config.optimum.K:
            o = entry[f"optimum_k{K}"]
            parts_txt.append(
                f"K={K} median {o['median']:.3g} max {o['max']:.3g} "
                f"(>1e-6: {100 * o['share_above_1e-6']:.0f} %), min hits {o['min_hits']}"
            )
        if "tip_speed" in entry:
            parts_txt.append(
                "tip speed " + ", ".join(
                    f"{k} mean {v['mean']:.2f} max {v['max']:.2f} m/s"
                    for k, v in entry["tip_speed"].items()
                )
            )  # fmt: skip
        print("  " + "; ".join(parts_txt))
    return 0
