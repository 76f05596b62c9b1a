"""``contirob generate-dataset CONFIG``: build a versioned dataset of ideal shapes.

For every robot and split of the config, shape ``i`` is made from its own seed,
``SeedSequence([seed, robot index, split index, i, attempt])``, so the result does not depend on
the number of workers or on the order shapes finish in:

1. draw a scenario (set-points, payload, gravity) with
   :func:`contirob_gym.control.scenarios.sample_setpoints`;
2. run the fractional-order closed loop (:func:`contirob_gym.control.simulate_closed_loop`) on
   the quasi-static Cosserat rod to its settled shape; a scenario whose loop does not settle or
   whose statics fail to converge is redrawn (``attempt + 1``, counted in ``inputs/attempts``);
3. take the backbone, the eight division points ``s_i = i L / 8`` (nodes of the physics grid, at
   the same material arc lengths as the model's) and the TCP vector ``R(L) e3``;
4. compute the reference optimum at every ``K`` of the config by multi-start least squares
   (:func:`contirob_gym.optimum.reference_optimum`).

The archive (``{out}/{version}.zip``) and its manifest (config, seed, counts, SHA-256, build
statistics) are written byte-reproducibly. The package's own data folder is never rewritten with a
published version (:data:`contirob_gym.datasets.PUBLISHED`) nor with a partial ``--limit`` build:
write those elsewhere with ``--out DIR`` and load them with ``datasets.use_data_dir(DIR)``.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import os
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from tqdm import tqdm

from contirob_gym._cli_text import DEFAULT_WORKERS, plain
from contirob_gym._config_io import (
    ConfigError,
    check_keys,
    read_yaml,
    resolve_config,
    validate_settings,
)
from contirob_gym._machine import fingerprint
from contirob_gym.datasets import PUBLISHED, ROBOTS, SPLITS, data_dir, package_data_dir
from contirob_gym.datasets._store import write_archive
from contirob_gym.kinematics import N_DIVISIONS

if TYPE_CHECKING:
    from contirob_gym.physics import Robot

#: One shape's fields: arrays, and numpy scalars for the per-shape numbers.
ShapeFields = dict[str, np.ndarray | np.generic]

#: Attempts per shape before the build gives up on a seed (never reached with the defaults).
MAX_ATTEMPTS = 20


@dataclass(frozen=True)
class OptimumSettings:
    """Multi-start least-squares settings of the reference optima."""

    K: list[int] = field(default_factory=lambda: [3, 5])
    min_starts: int = 6
    max_starts: int = 32
    required_hits: int = 3

    def __post_init__(self) -> None:
        if not self.K or any(k < 1 for k in self.K):
            raise ValueError(f"K must be a non-empty list of integers >= 1, got {self.K}")
        if not 1 <= self.min_starts <= self.max_starts:
            raise ValueError("need 1 <= min_starts <= max_starts")
        if self.required_hits < 1:
            raise ValueError("required_hits must be >= 1")


@dataclass(frozen=True)
class RobotSettings:
    """Per-robot split sizes and scenario options."""

    train: int = 2000
    val: int = 200
    test: int = 200
    payload_range: list[float] = field(default_factory=lambda: [0.0, 0.01])
    max_gravity_angle: float = float(np.pi / 2)
    max_time: float = 5.0

    def __post_init__(self) -> None:
        for name in SPLITS:
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0")
        if len(self.payload_range) != 2 or not 0 <= self.payload_range[0] <= self.payload_range[1]:
            raise ValueError("payload_range must be [low, high] with 0 <= low <= high")

    def size(self, split: str) -> int:
        return int(getattr(self, split))


@dataclass(frozen=True)
class DatasetConfig:
    """A dataset build: version, seed, robots and the reference-optimum settings."""

    version: str
    seed: int
    robots: dict[str, RobotSettings]
    optimum: OptimumSettings = field(default_factory=OptimumSettings)
    backbone_stride: int = 2

    def as_dict(self) -> dict:
        return asdict(self)


def read_config_header(path: Path, allowed: set[str], default_stride: int) -> tuple[dict, int]:
    """Read a dataset YAML and check the keys every format shares; (data, backbone stride).

    Raises
    ------
    ConfigError
        An unknown key, a missing ``version``/``seed``/``robots``, or a bad value (the message
        names key and file).
    """
    data = read_yaml(path)
    check_keys(data, allowed, "", path)
    for key in ("version", "seed", "robots"):
        if key not in data:
            raise ConfigError(f"{path}: missing required key {key!r}")
    if not isinstance(data["version"], str) or not data["version"].startswith("v"):
        raise ConfigError(f"{path}: version must be a string like 'v0', got {data['version']!r}")
    if not isinstance(data["seed"], int) or data["seed"] < 0:
        raise ConfigError(f"{path}: seed must be an integer >= 0, got {data['seed']!r}")
    if not isinstance(data["robots"], dict) or not data["robots"]:
        raise ConfigError(f"{path}: robots must be a non-empty mapping")
    stride = data.get("backbone_stride", default_stride)
    if not isinstance(stride, int) or stride < 1:
        raise ConfigError(f"{path}: backbone_stride must be an integer >= 1, got {stride!r}")
    return data, stride


def load_config(path: str | Path) -> DatasetConfig:
    """Read and validate a dataset YAML config (unknown keys are errors naming key and file)."""
    path = Path(path)
    data, stride = read_config_header(
        path, {"version", "seed", "robots", "optimum", "backbone_stride"}, 2
    )
    robots = {}
    for name, settings in data["robots"].items():
        if name not in ROBOTS:
            raise ConfigError(f"{path}: unknown robot {name!r}; valid robots: {list(ROBOTS)}")
        robots[name] = RobotSettings(
            **validate_settings(RobotSettings, settings, f"robots.{name}", path)
        )
    optimum = OptimumSettings(
        **validate_settings(OptimumSettings, data.get("optimum"), "optimum", path)
    )
    return DatasetConfig(data["version"], data["seed"], robots, optimum, stride)


def _robot(name: str) -> Robot:
    from contirob_gym import physics

    return {"one_segment": physics.one_segment_robot, "two_segment": physics.two_segment_robot}[
        name
    ]()


def build_shape(config: DatasetConfig, robot_name: str, split: str, index: int) -> ShapeFields:
    """Make ideal shape ``index`` of ``robot_name``/``split`` (deterministic, independent).

    Returns
    -------
    dict of str to ndarray
        One shape's fields (no leading axis): ``backbone`` ``(M+1, 3)``, ``division_points``
        ``(8, 3)``, ``tcp`` ``(3,)``, ``inputs/*`` and ``optimum_k{K}/*``.
    """
    from contirob_gym.control import simulate_closed_loop
    from contirob_gym.control.scenarios import sample_setpoints
    from contirob_gym.physics import StaticsConvergenceError

    robot = _robot(robot_name)
    settings = config.robots[robot_name]
    key = [config.seed, ROBOTS.index(robot_name), SPLITS.index(split), index]
    for attempt in range(MAX_ATTEMPTS):
        rng = np.random.default_rng(np.random.SeedSequence([*key, attempt]))
        scenario = sample_setpoints(
            robot,
            rng,
            payload_range=(settings.payload_range[0], settings.payload_range[1]),
            max_gravity_angle=settings.max_gravity_angle,
        )
        try:
            loop = simulate_closed_loop(
                robot,
                scenario.setpoints,
                payload_mass=scenario.payload_mass,
                gravity=scenario.gravity,
                max_time=settings.max_time,
                rng=rng,
            )
        except StaticsConvergenceError:
            continue
        if loop.settled:
            break
    else:
        raise RuntimeError(
            f"{robot_name}/{split}/{index}: no settled closed loop in {MAX_ATTEMPTS} attempts"
        )
    st = loop.statics
    length = robot.rod.length
    nodes = np.searchsorted(st.s, np.arange(1, N_DIVISIONS + 1) * length / N_DIVISIONS)
    if not np.allclose(st.s[nodes], np.arange(1, N_DIVISIONS + 1) * length / N_DIVISIONS, 0, 1e-12):
        raise RuntimeError("the physics grid does not contain the division points s_i = i L / 8")
    points = st.positions[nodes]
    tcp = st.rotations[-1][:, 2]
    out: ShapeFields = {
        "backbone": st.positions[:: config.backbone_stride].copy(),
        "division_points": points,
        "tcp": tcp,
        "inputs/inclination": scenario.setpoints.inclination,
        "inputs/orientation": scenario.setpoints.orientation,
        "inputs/payload_mass": np.float64(scenario.payload_mass),
        "inputs/gravity": np.asarray(scenario.gravity, float),
        "inputs/tensions": np.asarray(loop.tensions[-1], float),
        "inputs/settle_time": np.float64(loop.time[-1]),
        "inputs/attempts": np.int64(attempt + 1),
    }
    out.update(shape_optima(config, points, tcp, length, key))
    return out


def shape_optima(
    config: DatasetConfig,
    points: np.ndarray,
    tcp: np.ndarray,
    length: float,
    key: list[int],
    *,
    counts: dict[int, int] | None = None,
) -> ShapeFields:
    """The reference optima of one shape at every ``K`` of the config, in increasing ``K``.

    Each ``K`` is fitted by :func:`contirob_gym.optimum.reference_optimum` from the seed
    ``[*key, 1000 + K]``, with the optimum at the previous ``K`` (padded with zeros) as an extra
    start.

    Parameters
    ----------
    config : DatasetConfig
        The dataset's config (its ``optimum`` settings).
    points : ndarray, shape (8, 3)
        Ideal division points.
    tcp : ndarray, shape (3,)
        Ideal TCP vector.
    length : float
        Backbone length.
    key : list of int
        ``[seed, robot index, split index, shape index]`` (:func:`build_shape`).
    counts : dict of int to int, optional
        Filled with the model evaluations each ``K``'s fit used (its label cost).

    Returns
    -------
    dict of str to ndarray
        ``optimum_k{K}/{fitness,mse1,mse2,coeffs,hits,starts}``.
    """
    from contirob_gym.optimum import reference_optimum

    out: ShapeFields = {}
    previous = None
    for K in sorted(config.optimum.K):
        opt_rng = np.random.default_rng(np.random.SeedSequence([*key, 1000 + K]))
        initial: list[np.ndarray] = []
        if previous is not None:
            initial.append(np.pad(previous, ((0, 0), (0, K - previous.shape[1]))).ravel())
        opt = reference_optimum(
            points,
            tcp,
            length,
            K,
            opt_rng,
            initial=initial,
            min_starts=config.optimum.min_starts,
            max_starts=config.optimum.max_starts,
            required_hits=config.optimum.required_hits,
        )
        previous = opt.coeffs
        if counts is not None:
            counts[K] = opt.evaluations
        base = f"optimum_k{K}/"
        out[base + "fitness"] = np.float64(opt.fitness)
        out[base + "mse1"] = np.float64(opt.mse1)
        out[base + "mse2"] = np.float64(opt.mse2)
        out[base + "coeffs"] = opt.coeffs
        out[base + "hits"] = np.int64(opt.hits)
        out[base + "starts"] = np.int64(opt.starts)
    return out


def _job(args: tuple) -> tuple[str, str, int, ShapeFields]:
    config, robot_name, split, index = args
    return robot_name, split, index, build_shape(config, robot_name, split, index)


def build(
    config: DatasetConfig,
    *,
    workers: int | None = None,
    progress: bool = True,
    limit: int | None = None,
) -> dict[str, np.ndarray]:
    """Build every shape of the config and stack them into archive arrays.

    Parameters
    ----------
    config : DatasetConfig
    workers : int, optional
        Worker processes (default: the machine's cores); 1 runs in this process.
    progress : bool
        Show a tqdm progress bar.
    limit : int, optional
        Build only the first ``limit`` shapes of every split (for tests and slices).

    Returns
    -------
    dict of str to ndarray
        Arrays named ``{robot}/{split}/{field}`` with a leading shape axis.
    """
    jobs: list[tuple[DatasetConfig, str, str, int]] = []
    for robot_name, settings in config.robots.items():
        for split in SPLITS:
            n = settings.size(split) if limit is None else min(limit, settings.size(split))
            jobs.extend((config, robot_name, split, i) for i in range(n))
    workers = os.cpu_count() or 1 if workers is None else workers
    results: dict[tuple[str, str, int], ShapeFields] = {}
    bar = tqdm(
        total=len(jobs), desc=f"dataset {config.version}", unit="shape", disable=not progress
    )
    if workers <= 1:
        for job in jobs:
            r, s, i, shape = _job(job)
            results[(r, s, i)] = shape
            bar.update()
    else:
        with cf.ProcessPoolExecutor(max_workers=workers) as pool:
            for r, s, i, shape in pool.map(_job, jobs, chunksize=4):
                results[(r, s, i)] = shape
                bar.update()
    bar.close()
    arrays: dict[str, np.ndarray] = {}
    for robot_name in config.robots:
        for split in SPLITS:
            keys = sorted(k for k in results if k[0] == robot_name and k[1] == split)
            if not keys:
                continue
            prefix = f"{robot_name}/{split}/"
            arrays[prefix + "ids"] = np.array([k[2] for k in keys], dtype=np.int64)
            for name in results[keys[0]]:
                arrays[prefix + name] = np.stack([results[k][name] for k in keys])
    return arrays


def _statistics(config: DatasetConfig, arrays: dict[str, np.ndarray]) -> dict:
    stats: dict = {}
    for robot_name in config.robots:
        for split in SPLITS:
            prefix = f"{robot_name}/{split}/"
            if prefix + "ids" not in arrays:
                continue
            entry: dict[str, Any] = {"n": int(arrays[prefix + "ids"].shape[0])}
            for K in config.optimum.K:
                f = arrays[f"{prefix}optimum_k{K}/fitness"]
                hits = arrays[f"{prefix}optimum_k{K}/hits"]
                entry[f"optimum_k{K}"] = {
                    "median": float(np.median(f)),
                    "min": float(f.min()),
                    "max": float(f.max()),
                    "min_hits": int(hits.min()),
                    "median_hits": float(np.median(hits)),
                }
            entry["mean_attempts"] = float(arrays[prefix + "inputs/attempts"].mean())
            stats[f"{robot_name}/{split}"] = entry
    return stats


def _same_folder(a: Path, b: Path) -> bool:
    a, b = Path(a).expanduser(), Path(b).expanduser()
    try:
        return a.samefile(b)
    except OSError:
        return a.resolve() == b.resolve()


def refusal(version: str, out_dir: Path, limit: int | None) -> str | None:
    """Why writing ``version`` into ``out_dir`` is refused (``None``: it is allowed).

    The package's data folder keeps the published archives it shipped with: no build writes a
    published version there, and no partial (``--limit``) build writes there at all.
    """
    if not _same_folder(out_dir, package_data_dir()):
        return None
    if version in PUBLISHED:
        return (
            f"refusing to overwrite the published dataset {version!r} in the package data folder "
            f"{package_data_dir()} (its checksum is pinned: sha256 {PUBLISHED[version]}); write "
            "the rebuild elsewhere with `--out DIR` (and load it with "
            "`datasets.use_data_dir(DIR)`), or give a new dataset another version name"
        )
    if limit is not None:
        return (
            f"refusing to write a partial (--limit {limit}) build of {version!r} into the package "
            f"data folder {package_data_dir()}; write it elsewhere with `--out DIR`"
        )
    return None


def build_parser(prog: str, description: str, example: str) -> argparse.ArgumentParser:
    """The ``contirob generate-dataset`` argument parser (shared by every config format)."""
    parser = argparse.ArgumentParser(prog=prog, description=plain(description))
    parser.add_argument(
        "config", help=f"dataset YAML config or shipped name (v0, v1), e.g. {example}"
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=None,
        help="output folder (default: $CONTIROB_DATA_DIR, else the package data folder, which "
        "never receives a published version or a --limit build)",
    )
    parser.add_argument(
        "--workers",
        type=int,
        default=DEFAULT_WORKERS,
        help=f"worker processes; any number gives the same dataset (default: {DEFAULT_WORKERS})",
    )
    parser.add_argument("--limit", type=int, default=None, help="only the first N items per split")
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    return parser


def output_folder(args: argparse.Namespace, version: str, prog: str) -> Path | None:
    """The folder to write ``version`` into, or ``None`` after printing why not (bad --limit,
    or a refused write into the package data folder)."""
    if args.limit is not None and args.limit < 1:
        print(f"{prog}: --limit must be >= 1, got {args.limit}", file=sys.stderr)
        return None
    out_dir = args.out if args.out is not None else data_dir()
    why = refusal(version, out_dir, args.limit)
    if why is not None:
        print(f"{prog}: {why}", file=sys.stderr)
        return None
    return out_dir


def main(argv: list[str] | None = None, prog: str = "contirob generate-dataset") -> int:
    """Command-line entry point."""
    parser = build_parser(prog, __doc__.split("\n\n")[0], "configs/dataset_v0.yaml")
    args = parser.parse_args(argv)
    try:
        path = resolve_config(args.config, "dataset")
        if "trajectories" in read_yaml(path):  # a v1-format config
            from contirob_gym.datasets import build_v1

            return build_v1.main(argv, prog)
        config = load_config(path)
    except ConfigError as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return 2
    out_dir = output_folder(args, config.version, prog)
    if out_dir is None:
        return 2
    from contirob_gym.physics import one_segment_robot, two_segment_robot

    start = time.perf_counter()
    arrays = build(config, workers=args.workers, progress=not args.no_progress, limit=args.limit)
    elapsed = time.perf_counter() - start
    robots = {
        name: {"length": float(fn().rod.length), "name": fn().name}
        for name, fn in (("one_segment", one_segment_robot), ("two_segment", two_segment_robot))
        if name in config.robots
    }
    manifest = {
        "version": config.version,
        "config": config.as_dict(),
        "robots": robots,
        "limit": args.limit,
        "statistics": _statistics(config, arrays),
        "build": {"seconds": round(elapsed, 1), "workers": args.workers},
        # what decides the last bits: a rebuild is compared byte for byte only where it matches
        "platform": fingerprint(),
    }
    path = out_dir / f"{config.version}.zip"
    digest = write_archive(path, arrays, manifest)
    size = path.stat().st_size / 1e6
    print(f"wrote {path} ({size:.1f} MB, sha256 {digest}) in {elapsed:.0f} s")
    for name, entry in manifest["statistics"].items():
        parts = [f"{name}: n={entry['n']}"]
        for K in config.optimum.K:
            o = entry[f"optimum_k{K}"]
            parts.append(
                f"K={K} optimum median {o['median']:.3g} [{o['min']:.3g}, {o['max']:.3g}], "
                f"min hits {o['min_hits']}"
            )
        print("  " + "; ".join(parts))
    return 0
