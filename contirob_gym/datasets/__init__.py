"""Ideal-shape datasets: the versioned, shipped ground truth and synthetic model shapes.

A :class:`ShapeSet` holds, for ``n`` ideal shapes of one robot, the drawable backbone, the eight
division points and the TCP vector of docs/design.md §2, the inputs that produced each shape
(set-points, payload, gravity), and each shape's *reference optimum*: the best ``MSE1 + MSE2`` the
model reaches at ``K`` modes, with the coefficients reaching it (docs/design.md §3).

``load("v0", split="test", robot="one_segment")`` reads the shipped archive and verifies its
checksum; :func:`synthetic` makes model shapes with known coefficients (optimum 0).

Integrity
---------
- Every array of a :class:`ShapeSet`, :class:`TrajectorySet` and :class:`Optimum` is a
  read-only view of frozen memory: ``flags.writeable`` is False and cannot be set True again,
  so a user cannot corrupt what the next :func:`load` returns; copy (``np.array(x)``) to edit.
- This module holds the one process-wide cache of dataset-derived values (:func:`cached`, used by
  :func:`load` and by the leaderboard's references). Its keys include the data folder and the
  size and modification time of every archive in it, so pointing the loader elsewhere or
  rewriting an archive never serves stale data; :func:`clear_cache` empties it.
- The checksums of the published versions are pinned in :data:`PUBLISHED`: a published version is
  only loaded if its archive (and manifest) match, wherever it is read from.
- :func:`use_data_dir` (or the ``CONTIROB_DATA_DIR`` environment variable) points the loader at
  another folder, e.g. one written by ``contirob generate-dataset CONFIG --out DIR``.
"""

from __future__ import annotations

import os
import threading
from collections import OrderedDict
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import TypeVar, cast

import numpy as np

from contirob_gym.datasets._store import (
    ChecksumError,
    archive_arrays,
    read_archive,
    read_manifest,
    sha256,
)
from contirob_gym.datasets.measured import MEASURED, MeasuredSet, load_measured
from contirob_gym.kinematics import N_DIVISIONS, as_coefficients, division_poses, forward_kinematics

__all__ = [
    "DATA_DIR_ENV",
    "FRAME_DT",
    "MEASURED",
    "PUBLISHED",
    "ROBOTS",
    "SPLITS",
    "ChecksumError",
    "MeasuredSet",
    "Optimum",
    "ShapeSet",
    "TrajectorySet",
    "available",
    "cached",
    "clear_cache",
    "data_dir",
    "load",
    "load_measured",
    "load_trajectories",
    "manifest",
    "package_data_dir",
    "synthetic",
    "synthetic_trajectories",
    "trajectories_from_arrays",
    "use_data_dir",
]

#: Robots of every dataset version, in the order the v0 builder seeds them; v1 adds the helical
#: ones (a version's own robots: ``manifest(version)["robots"]``).
ROBOTS = ("one_segment", "two_segment")
#: Fixed splits of every shipped dataset.
SPLITS = ("train", "val", "test")


#: SHA-256 of the archive of every published dataset version (the value in its shipped manifest).
#: A published version whose archive or manifest disagrees is refused on load, in any data folder.
PUBLISHED: dict[str, str] = {
    "v0": "e0ca5346ca8af7dbcaa7a9a2240764accc00362236ca4fa1c81485caeb109e57",
    "v1": "078b1185ed4ba5ab792284e540836f06831f3f280f47a589168cf4c27ca8565a",
}

#: Environment variable naming the data folder to load from instead of the package's.
DATA_DIR_ENV = "CONTIROB_DATA_DIR"

_PACKAGE_DATA = Path(__file__).resolve().parent.parent / "data"


def package_data_dir() -> Path:
    """The package's own data folder, holding the published archives (never written to)."""
    return _PACKAGE_DATA


def data_dir() -> Path:
    """Folder the loader reads archives from.

    ``$CONTIROB_DATA_DIR`` when set and non-empty (:func:`use_data_dir` sets it for a block),
    else the package's data folder (:func:`package_data_dir`).
    """
    override = os.environ.get(DATA_DIR_ENV)
    return Path(override).expanduser() if override else _PACKAGE_DATA


@contextmanager
def use_data_dir(path: str | os.PathLike) -> Iterator[Path]:
    """Load datasets from ``path`` inside the ``with`` block (e.g. a ``--out`` build folder).

    Sets ``$CONTIROB_DATA_DIR`` (so worker processes started in the block read the same folder)
    and restores its previous value on exit. The cache needs no clearing: it is keyed by folder.

    Yields
    ------
    Path
        The folder.
    """
    folder = Path(path).expanduser()
    previous = os.environ.get(DATA_DIR_ENV)
    os.environ[DATA_DIR_ENV] = str(folder)
    try:
        yield folder
    finally:
        if previous is None:
            os.environ.pop(DATA_DIR_ENV, None)
        else:
            os.environ[DATA_DIR_ENV] = previous


T = TypeVar("T")
#: Entries kept by :func:`cached` (least recently used ones are dropped first).
CACHE_SIZE = 32
_cache: OrderedDict[tuple, object] = OrderedDict()
_cache_lock = threading.Lock()


def _folder_state(folder: Path) -> tuple:
    """The folder and (name, size, mtime) of its archives and manifests: part of every cache key."""
    try:
        entries = sorted(os.scandir(folder), key=lambda e: e.name)
    except (FileNotFoundError, NotADirectoryError):
        return (str(folder),)
    files = []
    for entry in entries:
        if entry.name.startswith("v") and entry.name.endswith((".zip", ".json")):
            try:
                st = entry.stat()
            except FileNotFoundError:
                continue
            files.append((entry.name, st.st_size, st.st_mtime_ns))
    return (str(folder.resolve()), *files)


def cached(key: tuple, build: Callable[[], T]) -> T:
    """``build()``, memoised in the one process-wide dataset cache under ``key``.

    The key is extended by the current :func:`data_dir` and the state of its archives, so a value
    derived from the datasets is rebuilt whenever the loader would read other data. Values must
    be immutable (frozen dataclasses of read-only arrays): every caller shares them.
    """
    full = (key, _folder_state(data_dir()))
    with _cache_lock:
        if full in _cache:
            _cache.move_to_end(full)
            return _cache[full]  # type: ignore[return-value]
    value = build()
    with _cache_lock:
        _cache[full] = value
        _cache.move_to_end(full)
        while len(_cache) > CACHE_SIZE:
            _cache.popitem(last=False)
    return value


def clear_cache() -> None:
    """Empty the dataset cache (:func:`cached`); the next :func:`load` reads the archive again."""
    with _cache_lock:
        _cache.clear()


def _read_only(value: T) -> T:
    """A read-only view of array ``value`` that cannot be made writeable (non-arrays pass).

    numpy lets an array that owns its memory be flagged writeable again, but not a view of a
    read-only array. So the memory's owner is frozen (first copied when it is still writeable,
    so that a caller's own array is never frozen under it) and only views of it are handed out:
    ``view.flags.writeable = True`` then raises instead of corrupting every later load.
    """
    if not isinstance(value, np.ndarray):
        return value
    array: np.ndarray = value
    owner = array
    while isinstance(owner.base, np.ndarray):
        owner = owner.base
    if owner.flags.writeable:
        array = array.copy()
        array.flags.writeable = False
    view = array.view()
    view.flags.writeable = False
    return cast(T, view)


def _freeze_fields(obj: object, names: Iterable[str]) -> None:
    for name in names:
        object.__setattr__(obj, name, _read_only(getattr(obj, name)))


@dataclass(frozen=True)
class Optimum:
    """Reference optimum of every shape at one ``K`` (docs/design.md §3).

    Attributes
    ----------
    fitness, mse1, mse2 : ndarray, shape (n,)
        Best ``MSE1 + MSE2`` found and its two terms.
    coeffs : ndarray, shape (n, 2, K)
        Coefficients reaching it.
    hits : ndarray, shape (n,)
        How many of the multi-start runs reached the best value (within tolerance).
    starts : ndarray, shape (n,)
        How many starts were run for each shape.
    """

    fitness: np.ndarray
    mse1: np.ndarray
    mse2: np.ndarray
    coeffs: np.ndarray
    hits: np.ndarray
    starts: np.ndarray

    def __post_init__(self) -> None:
        _freeze_fields(self, ("fitness", "mse1", "mse2", "coeffs", "hits", "starts"))

    @property
    def K(self) -> int:
        """Modes per axis."""
        return int(self.coeffs.shape[-1])


@dataclass(frozen=True)
class ShapeSet:
    """A set of ideal shapes of one robot and split.

    Every array (also those of ``inputs`` and ``optima``) is read-only; ``np.array(x)`` copies.

    Attributes
    ----------
    version : str
        Dataset version (``"v0"``, ... or ``"synthetic"``).
    robot : str
        Robot name.
    split : str
        ``"train"``, ``"val"`` or ``"test"`` (or ``"synthetic"``).
    length : float
        Backbone length ``L`` (m for physics datasets, 1 for synthetic ones).
    ids : ndarray, shape (n,)
        Shape identifiers, unique within the split.
    backbone : ndarray, shape (n, M+1, 3)
        Backbone points at ``s_k = k L / M`` (for drawing).
    division_points : ndarray, shape (n, 8, 3)
        Points at ``s_i = i L / 8``, ``i = 1..8``.
    tcp : ndarray, shape (n, 3)
        Unit tip tangent ``R(L) e3``.
    inputs : dict of str to ndarray
        Per-shape inputs of the simulation (``setpoints`` ``(n, n_segments, 2)``,
        ``payload_mass`` ``(n,)``, ``gravity`` ``(n, 3)``, ...; for synthetic sets the true
        ``coeffs`` ``(n, 2, K)``).
    optima : dict of int to Optimum
        Reference optimum per ``K``.
    checksum : str
        SHA-256 of the archive the set came from (``""`` for synthetic sets).
    """

    version: str
    robot: str
    split: str
    length: float
    ids: np.ndarray
    backbone: np.ndarray
    division_points: np.ndarray
    tcp: np.ndarray
    inputs: dict[str, np.ndarray] = field(default_factory=dict)
    optima: dict[int, Optimum] = field(default_factory=dict)
    checksum: str = ""

    def __post_init__(self) -> None:
        _freeze_fields(self, ("ids", "backbone", "division_points", "tcp"))
        object.__setattr__(self, "inputs", {k: _read_only(v) for k, v in self.inputs.items()})
        object.__setattr__(self, "optima", dict(self.optima))

    def __len__(self) -> int:
        return int(self.ids.shape[0])

    def optimum(self, K: int) -> Optimum:
        """The reference optimum at ``K`` modes per axis.

        Raises
        ------
        ValueError
            If the set has no optimum for ``K``; the message lists the available ones.
        """
        if K not in self.optima:
            raise ValueError(
                f"no reference optimum for K={K} in {self.version}/{self.robot}/{self.split}; "
                f"available K: {sorted(self.optima)}"
            )
        return self.optima[K]


def available() -> list[str]:
    """Versions of the shipped datasets (archives found in :func:`data_dir`)."""
    return sorted(p.stem for p in data_dir().glob("v*.zip"))


def manifest(version: str = "v0") -> dict:
    """The manifest (config, seed, checksum, counts) of a dataset version in :func:`data_dir`."""
    return read_manifest(_archive_path(version))


def _archive_path(version: str) -> Path:
    path = data_dir() / f"{version}.zip"
    if not path.exists():
        have = available()
        raise ValueError(
            f"unknown dataset version {version!r}; available: {have or 'none'}. "
            f"Build one with `contirob generate-dataset configs/dataset_{version}.yaml`."
        )
    return path


def _pinned(version: str, path: Path, meta: dict) -> str | None:
    """The checksum ``path`` must have: the pinned one of a published version, else ``None``.

    Test stand-ins (manifest ``"fake": true``, :mod:`contirob_gym.envs._testing`) are exempt
    outside the package's data folder.
    """
    if version not in PUBLISHED:
        return None
    if meta.get("fake") is True and path.parent.resolve() != _PACKAGE_DATA:
        return None
    return PUBLISHED[version]


def _load_archive(version: str) -> tuple[dict[str, np.ndarray], dict]:
    path = _archive_path(version)
    meta = read_manifest(path)
    pinned = _pinned(version, path, meta)
    if pinned is None:
        arrays = read_archive(path, meta["sha256"])
    else:
        data = path.read_bytes()
        got = sha256(data)
        if got != pinned or meta.get("sha256") != pinned:
            what = (
                f"the archive has {got}" if got != pinned else f"its manifest says {meta['sha256']}"
            )
            raise ChecksumError(
                f"dataset {version!r} ({path}): checksum mismatch, expected the published sha256 "
                f"{pinned}, but {what}. A published version cannot be replaced: reinstall the "
                f"package (or restore {path.name} and {path.with_suffix('.json').name}); to use a "
                "rebuild, give it another version name in its config, write it with `contirob "
                "generate-dataset CONFIG --out DIR` and load it with `datasets.use_data_dir(DIR)` "
                f"or ${DATA_DIR_ENV}=DIR."
            )
        arrays = archive_arrays(data)
    for arr in arrays.values():
        arr.flags.writeable = False
    return arrays, meta


#: Set in an isolated benchmark worker (protocol 3,
#: :mod:`contirob_gym.protocols.protocol3.isolation`): ``(version, split, robot) -> (arrays,
#: manifest)`` returns what the parent sent the worker or raises ``PermissionError``; the loaders
#: then never read an archive. ``None`` everywhere else.
ISOLATED_READ: Callable[[str, str, str], tuple[dict[str, np.ndarray], dict]] | None = None


def _read(version: str) -> tuple[dict[str, np.ndarray], dict]:
    """The (read-only) arrays and manifest of ``version`` in :func:`data_dir` (cached)."""
    return cached(("archive", version), lambda: _load_archive(version))


def _optima_and_inputs(sub: dict[str, np.ndarray]) -> tuple[dict[int, Optimum], dict]:
    """The ``optimum_k{K}/*`` and ``inputs/*`` arrays of one split, grouped."""
    optima: dict[int, Optimum] = {}
    for key in sorted(sub):
        if key.startswith("optimum_k") and key.endswith("/fitness"):
            K = int(key[len("optimum_k") : -len("/fitness")])
            base = f"optimum_k{K}/"
            optima[K] = Optimum(
                fitness=sub[base + "fitness"],
                mse1=sub[base + "mse1"],
                mse2=sub[base + "mse2"],
                coeffs=sub[base + "coeffs"],
                hits=sub[base + "hits"],
                starts=sub[base + "starts"],
            )
    inputs = {k[len("inputs/") :]: v for k, v in sub.items() if k.startswith("inputs/")}
    return optima, inputs


def from_arrays(
    arrays: dict[str, np.ndarray], meta: dict, version: str, split: str, robot: str
) -> ShapeSet:
    """Assemble a :class:`ShapeSet` from archive arrays named ``{robot}/{split}/{field}``."""
    prefix = f"{robot}/{split}/"
    sub = {k[len(prefix) :]: v for k, v in arrays.items() if k.startswith(prefix)}
    optima, inputs = _optima_and_inputs(sub)
    return ShapeSet(
        version=version,
        robot=robot,
        split=split,
        length=float(meta["robots"][robot]["length"]),
        ids=sub["ids"],
        backbone=sub["backbone"],
        division_points=sub["division_points"],
        tcp=sub["tcp"],
        inputs=inputs,
        optima=optima,
        checksum=meta["sha256"],
    )


def load(version: str = "v0", split: str = "test", robot: str = "one_segment") -> ShapeSet:
    """Load a shipped dataset split, verifying the archive's checksum.

    Parameters
    ----------
    version : str
        Dataset version, e.g. ``"v0"`` (see :func:`available`).
    split : {"train", "val", "test"}
        Leaderboards use ``"test"`` only.
    robot : str
        Which robot's shapes: ``"one_segment"`` or ``"two_segment"`` in every version; v1 adds
        ``"one_segment_helical"`` and ``"two_segment_helical"`` (the manifest lists them).

    Returns
    -------
    ShapeSet

    Raises
    ------
    ValueError
        Unknown version, split or robot (the message lists what exists).
    ChecksumError
        The archive does not match its recorded checksum or, for a published version
        (:data:`PUBLISHED`), its pinned one; the message names version and both checksums.
    """
    arrays, meta = _checked_read(version, split, robot)
    return from_arrays(arrays, meta, version, split, robot)


def _checked_read(version: str, split: str, robot: str) -> tuple[dict[str, np.ndarray], dict]:
    """The archive of ``version`` after checking that it has ``robot`` and ``split``."""
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}; valid splits: {list(SPLITS)}")
    if not isinstance(robot, str):
        raise ValueError(f"robot must be a str, got {type(robot).__name__}")
    if ISOLATED_READ is not None:  # an isolated benchmark worker reads only what it was sent
        arrays, meta = ISOLATED_READ(version, split, robot)
    else:
        arrays, meta = _read(version)
    robots = list(meta["robots"])
    if robot not in robots:
        raise ValueError(f"unknown robot {robot!r} in dataset {version!r}; valid robots: {robots}")
    return arrays, meta


def synthetic(
    n: int,
    K: int = 3,
    *,
    rng: np.random.Generator,
    scale: float = np.pi,
    length: float = 1.0,
    n_backbone: int = 64,
) -> ShapeSet:
    """Model shapes with known coefficients: targets whose optimum is exactly 0.

    Coefficients are drawn uniformly from ``[-scale / (i + 1), scale / (i + 1)]`` for mode ``i``
    (lower modes bend more, as real shapes do).

    Parameters
    ----------
    n : int
        Number of shapes.
    K : int
        Modes per axis of the generating model.
    rng : numpy.random.Generator
        Source of randomness (no global state).
    scale : float
        Range of the zeroth mode, radians.
    length : float
        Backbone length.
    n_backbone : int
        Drawn backbone resolution (segments; a multiple of 8).

    Returns
    -------
    ShapeSet
        ``version="synthetic"``, ``inputs["coeffs"]`` the true coefficients ``(n, 2, K)``, and
        ``optima[K]`` exact (fitness 0 at the true coefficients).
    """
    if not isinstance(rng, np.random.Generator):
        raise ValueError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    if int(n) < 1:
        raise ValueError(f"n must be >= 1, got {n}")
    if n_backbone % N_DIVISIONS:
        raise ValueError(f"n_backbone must be a multiple of {N_DIVISIONS}, got {n_backbone}")
    limits = scale / (np.arange(K) + 1.0)
    coeffs = as_coefficients(rng.uniform(-1.0, 1.0, (int(n), 2, K)) * limits, K)
    res = forward_kinematics(coeffs, length, n_backbone)
    points, tcp = division_poses(coeffs, length)
    zeros = np.zeros(int(n))
    opt = Optimum(
        fitness=zeros,
        mse1=zeros,
        mse2=zeros,
        coeffs=coeffs,
        hits=np.ones(int(n), int),
        starts=np.ones(int(n), int),
    )
    return ShapeSet(
        version="synthetic",
        robot="model",
        split="synthetic",
        length=float(length),
        ids=np.arange(int(n)),
        backbone=res.positions,
        division_points=points,
        tcp=tcp,
        inputs={"coeffs": coeffs},
        optima={K: opt},
    )


#: Frame rate of the shipped trajectories: the closed loop's 50 Hz sampling [s].
FRAME_DT = 0.02


@dataclass(frozen=True)
class TrajectorySet:
    """Closed-loop trajectories of one robot and split: ``n`` trajectories of ``T`` frames.

    Every frame is an ideal shape (division points and TCP vector, as in :class:`ShapeSet`) with
    its reference optimum per ``K``. Trajectories are independent draws (splits are made by
    trajectory, so no train frame is a near-copy of a test frame). Every array is read-only.

    Attributes
    ----------
    version, robot, split : str
        As in :class:`ShapeSet` (``version="synthetic"`` for :func:`synthetic_trajectories`).
    length : float
        Backbone length ``L``.
    dt : float
        Time between frames [s] (:data:`FRAME_DT` for the shipped sets).
    ids : ndarray, shape (n,)
        Trajectory identifiers, unique within the split.
    division_points : ndarray, shape (n, T, 8, 3)
        Points at ``s_i = i L / 8``, ``i = 1..8``, of every frame.
    tcp : ndarray, shape (n, T, 3)
        Unit tip tangent of every frame.
    inputs : dict of str to ndarray
        Per-trajectory (leading ``(n,)``) or per-frame (leading ``(n, T)``) inputs of the
        simulation: ``kind`` (index into ``kinds``), ``setpoint_tilt`` ``(n, T, m, 2)``,
        ``tensions`` ``(n, T, n_t)``, ``gravity`` ``(n, 3)``, ``payload_mass`` ``(n,)``,
        ``tip_force`` ``(n, 3)``; for synthetic sets the true ``coeffs`` ``(n, T, 2, K)``.
    optima : dict of int to Optimum
        Reference optimum of every frame per ``K`` (arrays with leading ``(n, T)``).
    kinds : tuple of str
        Names of the trajectory kinds (``inputs["kind"]`` indexes it).
    checksum : str
        SHA-256 of the archive (``""`` for synthetic sets).
    """

    version: str
    robot: str
    split: str
    length: float
    dt: float
    ids: np.ndarray
    division_points: np.ndarray
    tcp: np.ndarray
    inputs: dict[str, np.ndarray] = field(default_factory=dict)
    optima: dict[int, Optimum] = field(default_factory=dict)
    kinds: tuple[str, ...] = ()
    checksum: str = ""

    def __post_init__(self) -> None:
        _freeze_fields(self, ("ids", "division_points", "tcp"))
        object.__setattr__(self, "inputs", {k: _read_only(v) for k, v in self.inputs.items()})
        object.__setattr__(self, "optima", dict(self.optima))
        object.__setattr__(self, "kinds", tuple(self.kinds))
        n, t = self.division_points.shape[:2]
        if self.division_points.shape != (n, t, N_DIVISIONS, 3) or self.tcp.shape != (n, t, 3):
            raise ValueError(
                f"division_points must be (n, T, {N_DIVISIONS}, 3) and tcp (n, T, 3), got "
                f"{self.division_points.shape} and {self.tcp.shape}"
            )

    def __len__(self) -> int:
        return int(self.ids.shape[0])

    @property
    def n_frames(self) -> int:
        """Frames per trajectory ``T``."""
        return int(self.division_points.shape[1])

    @property
    def time(self) -> np.ndarray:
        """Frame times ``k dt``, shape (T,) [s]."""
        return np.arange(self.n_frames) * self.dt

    @property
    def tip_positions(self) -> np.ndarray:
        """Tip position ``p(L)`` of every frame, shape (n, T, 3)."""
        return self.division_points[:, :, -1, :]

    @property
    def tip_speed(self) -> np.ndarray:
        """Tip speed between consecutive frames, ``|p_k - p_{k-1}| / dt``, shape (n, T - 1)."""
        return np.linalg.norm(np.diff(self.tip_positions, axis=1), axis=-1) / self.dt

    def optimum(self, K: int) -> Optimum:
        """The frames' reference optimum at ``K`` modes per axis (arrays ``(n, T, ...)``).

        Raises
        ------
        ValueError
            If there is none for ``K``; the message lists the available ones.
        """
        if K not in self.optima:
            raise ValueError(
                f"no reference optimum for K={K} in trajectories {self.version}/{self.robot}/"
                f"{self.split}; available K: {sorted(self.optima)}"
            )
        return self.optima[K]

    def frames(self) -> ShapeSet:
        """All frames as one :class:`ShapeSet` of ``n T`` shapes (trajectory-major order).

        Ids are ``trajectory id * T + frame``; the drawn backbone is the base and the eight
        division points (9 points, ``s_k = k L / 8``); per-frame inputs are flattened and
        per-trajectory inputs repeated.
        """
        n, t = len(self), self.n_frames
        points = self.division_points.reshape(n * t, N_DIVISIONS, 3)
        backbone = np.concatenate([np.zeros((n * t, 1, 3)), points], axis=1)
        inputs = {}
        for key, value in self.inputs.items():
            if value.shape[:2] == (n, t):
                inputs[key] = value.reshape(n * t, *value.shape[2:])
            else:
                inputs[key] = np.repeat(value, t, axis=0)
        optima = {
            K: Optimum(
                **{
                    name: getattr(o, name).reshape(n * t, *getattr(o, name).shape[2:])
                    for name in ("fitness", "mse1", "mse2", "coeffs", "hits", "starts")
                }
            )
            for K, o in self.optima.items()
        }
        return ShapeSet(
            version=self.version,
            robot=self.robot,
            split=self.split,
            length=self.length,
            ids=(self.ids[:, None] * t + np.arange(t)[None, :]).reshape(-1),
            backbone=backbone,
            division_points=points,
            tcp=self.tcp.reshape(n * t, 3),
            inputs=inputs,
            optima=optima,
            checksum=self.checksum,
        )


def trajectories_from_arrays(
    arrays: dict[str, np.ndarray], meta: dict, version: str, split: str, robot: str
) -> TrajectorySet:
    """Assemble a :class:`TrajectorySet` from arrays named ``{robot}/{split}/trajectories/*``."""
    prefix = f"{robot}/{split}/trajectories/"
    if prefix + "ids" not in arrays:
        raise ValueError(f"dataset {version!r} has no trajectories of {robot}/{split}")
    sub = {k[len(prefix) :]: v for k, v in arrays.items() if k.startswith(prefix)}
    optima, inputs = _optima_and_inputs(sub)
    return TrajectorySet(
        version=version,
        robot=robot,
        split=split,
        length=float(meta["robots"][robot]["length"]),
        dt=float(meta["trajectories"]["dt"]),
        ids=sub["ids"],
        division_points=sub["division_points"],
        tcp=sub["tcp"],
        inputs=inputs,
        optima=optima,
        kinds=tuple(meta["trajectories"]["kinds"]),
        checksum=meta["sha256"],
    )


def load_trajectories(
    version: str = "v1", split: str = "test", robot: str = "one_segment"
) -> TrajectorySet:
    """Load the closed-loop trajectories of a shipped dataset split (checksum verified).

    Parameters
    ----------
    version : str
        Dataset version with trajectories (``"v1"`` and later).
    split : {"train", "val", "test"}
    robot : str
        Robot name (see :func:`load`).

    Returns
    -------
    TrajectorySet

    Raises
    ------
    ValueError
        Unknown version, split or robot, or a version without trajectories.
    ChecksumError
        As for :func:`load`.
    """
    arrays, meta = _checked_read(version, split, robot)
    if "trajectories" not in meta:
        raise ValueError(
            f"dataset {version!r} has no trajectories (static shapes only); use v1 or later"
        )
    return trajectories_from_arrays(arrays, meta, version, split, robot)


def synthetic_trajectories(
    n: int,
    n_frames: int = 100,
    K: int = 3,
    *,
    rng: np.random.Generator,
    scale: float = np.pi / 2,
    max_rate: float = 2.0,
    length: float = 1.0,
    dt: float = FRAME_DT,
) -> TrajectorySet:
    """Model-shape trajectories with known coefficients (every frame's optimum is exactly 0).

    Each coefficient follows ``c_i(t) = a_i sin(w_i t + phi_i)`` with amplitude uniform in
    ``[0, scale / (i + 1)]`` for mode ``i``, angular rate uniform in ``[0, max_rate]`` rad/s and
    a uniform phase: smooth motions whose direction changes.

    Parameters
    ----------
    n : int
        Number of trajectories.
    n_frames : int
        Frames per trajectory ``T``.
    K : int
        Modes per axis of the generating model.
    rng : numpy.random.Generator
        The only source of randomness.
    scale : float
        Largest amplitude of the zeroth mode [rad].
    max_rate : float
        Largest angular rate of a coefficient [rad/s].
    length : float
        Backbone length.
    dt : float
        Time between frames [s].

    Returns
    -------
    TrajectorySet
        ``version="synthetic"``, ``inputs["coeffs"]`` the true coefficients ``(n, T, 2, K)``
        and ``optima[K]`` exact.
    """
    if not isinstance(rng, np.random.Generator):
        raise ValueError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    if int(n) < 1 or int(n_frames) < 1:
        raise ValueError(f"n and n_frames must be >= 1, got {n} and {n_frames}")
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a finite number > 0, got {dt!r}")
    n, n_frames = int(n), int(n_frames)
    amp = rng.uniform(0.0, 1.0, (n, 2, K)) * (scale / (np.arange(K) + 1.0))
    rate = rng.uniform(0.0, max_rate, (n, 2, K))
    phase = rng.uniform(-np.pi, np.pi, (n, 2, K))
    t = np.arange(n_frames) * dt
    coeffs = amp[:, None] * np.sin(rate[:, None] * t[None, :, None, None] + phase[:, None])
    coeffs = as_coefficients(coeffs, K)
    points, tcp = division_poses(coeffs, length)
    zeros = np.zeros((n, n_frames))
    ones = np.ones((n, n_frames), int)
    opt = Optimum(fitness=zeros, mse1=zeros, mse2=zeros, coeffs=coeffs, hits=ones, starts=ones)
    return TrajectorySet(
        version="synthetic",
        robot="model",
        split="synthetic",
        length=float(length),
        dt=float(dt),
        ids=np.arange(n),
        division_points=points,
        tcp=tcp,
        inputs={"coeffs": coeffs, "kind": np.zeros(n, int)},
        optima={K: opt},
        kinds=("sine",),
    )
