"""Ideal-shape datasets: the versioned, shipped ground truth and synthetic model shapes.

A :class:`ShapeSet` holds, for ``n`` ideal shapes of one robot, the drawable backbone, the eight
division points and the TCP vector of DESIGN.md section 2, the inputs that produced each shape
(set-points, payload, gravity), and each shape's *reference optimum*: the best ``MSE1 + MSE2`` the
model reaches at ``K`` modes, with the coefficients reaching it (DESIGN.md section 3).

``load("v0", split="test", robot="one_segment")`` reads the shipped archive and verifies its
checksum; :func:`synthetic` makes model shapes with known coefficients (optimum 0).

Integrity
---------
- Every array of a :class:`ShapeSet` and :class:`Optimum` is read-only (``flags.writeable`` is
  False), so a user cannot corrupt what the next :func:`load` returns; copy before editing.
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
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import TypeVar

import numpy as np

from contirob_gym.datasets._store import (
    ChecksumError,
    archive_arrays,
    read_archive,
    read_manifest,
    sha256,
)
from contirob_gym.kinematics import N_DIVISIONS, as_coefficients, division_poses, forward_kinematics

__all__ = [
    "DATA_DIR_ENV",
    "PUBLISHED",
    "ROBOTS",
    "SPLITS",
    "ChecksumError",
    "Optimum",
    "ShapeSet",
    "available",
    "cached",
    "clear_cache",
    "data_dir",
    "load",
    "manifest",
    "package_data_dir",
    "synthetic",
    "use_data_dir",
]

#: Robots of the shipped datasets.
ROBOTS = ("one_segment", "two_segment")
#: Fixed splits of every shipped dataset.
SPLITS = ("train", "val", "test")


#: SHA-256 of the archive of every published dataset version (the value in its shipped manifest).
#: A published version whose archive or manifest disagrees is refused on load, in any data folder.
PUBLISHED: dict[str, str] = {
    "v0": "e0ca5346ca8af7dbcaa7a9a2240764accc00362236ca4fa1c81485caeb109e57",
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


def _read_only(value):
    """``value`` if it is a read-only array, else a read-only view of it (non-arrays pass)."""
    if isinstance(value, np.ndarray) and value.flags.writeable:
        value = value.view()
        value.flags.writeable = False
    return value


def _freeze_fields(obj, names) -> None:
    for name in names:
        object.__setattr__(obj, name, _read_only(getattr(obj, name)))


@dataclass(frozen=True)
class Optimum:
    """Reference optimum of every shape at one ``K`` (DESIGN.md section 3).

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


def _read(version: str) -> tuple[dict[str, np.ndarray], dict]:
    """The (read-only) arrays and manifest of ``version`` in :func:`data_dir` (cached)."""
    return cached(("archive", version), lambda: _load_archive(version))


def from_arrays(
    arrays: dict[str, np.ndarray], meta: dict, version: str, split: str, robot: str
) -> ShapeSet:
    """Assemble a :class:`ShapeSet` from archive arrays named ``{robot}/{split}/{field}``."""
    prefix = f"{robot}/{split}/"
    sub = {k[len(prefix) :]: v for k, v in arrays.items() if k.startswith(prefix)}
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
    robot : {"one_segment", "two_segment"}
        Which robot's shapes.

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
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}; valid splits: {list(SPLITS)}")
    if robot not in ROBOTS:
        raise ValueError(f"unknown robot {robot!r}; valid robots: {list(ROBOTS)}")
    arrays, meta = _read(version)
    return from_arrays(arrays, meta, version, split, robot)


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
