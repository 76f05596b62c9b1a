"""Amortised gradient methods: a start learned from the ``train`` split, then Levenberg-Marquardt.

Both methods are of information class ``gradient`` and ``amortised`` (docs/design.md §5): they
learn from the ``train`` split of their task (setting ``task``) and are ranked with the others at
the same per-trial budget, with their training cost beside them.

- ``nearest-neighbour``: at :meth:`~contirob_gym.benchmark.protocol.Optimizer.observe_target` the
  sensed shape is matched against the ``train`` shapes of the task (brute-force Euclidean
  distance on :func:`shape_features`), and LM starts from the stored reference optimum of the
  closest one. The look-up table is built once per process (:func:`lookup_table`, memoised in the
  dataset cache by dataset, robot, ``K`` and the task's sensing key). No randomness:
  deterministic, one trial per target.
- ``regressor``: a torch MLP maps :func:`shape_features` (standardised) to the optimum coefficients
  (standardised), trained on the ``train`` split with early stopping on ``val`` (never ``test``)
  by ``contirob train regressor CONFIG`` (:func:`main`), one model per training seed. Repeat ``r``
  of a trial uses model ``r``, so the runner runs ``len(models)`` trials per target.

The feature of a shape (:func:`shape_features`) is the 27-vector
``(p(s_i) / (L sqrt 8), i = 1..8; t(L))`` of the sensed division points and the TCP vector,
flattened (points first, ``x, y, z`` per point). It is scaled like the benchmark's residual, so
the squared distance between two shapes' features is the fitness ``MSE1 + MSE2`` of one shape's
sensed data measured against the other's.

The learned start (clipped into the trial's box) is the first point evaluated: the first ask is
``Query(x0, jacobian=True)`` (:data:`~contirob_gym.kinematics.JACOBIAN_COST` evaluations; on a
budget below that the runner evaluates ``x0`` without its Jacobian). LM then runs exactly as
``gauss-newton`` (:class:`~contirob_gym.benchmark.methods.gradient.GaussNewton`) with what is
left, and after convergence restarts from the straight rod and then the unscrambled Sobol points
of the box, as ``gauss-newton`` does.

Which task a trial is on: the runner does not tell a method its task, only its search space and,
through ``observe_target``, the sensed shape and ``L``. A method therefore checks that the
space has ``2K`` coordinates (``K`` of its task) when it is made, and in ``observe_target`` that
``L`` is its dataset's and that the target's sensed points (the rows not read as 0) are those of
its task's sensing (:attr:`contirob_gym.tasks.Task.sensing`), and refuses other trials with a
``ValueError`` naming both. The box may differ: the ``-wide`` variant of a task (same shapes,
``K``, ``L`` and sensing, box ``|c| <= 2 pi``) can use the base task's models. A regressor model is
accepted for a setting task only when its training task senses the same way (the same points,
noise std and noise model, :attr:`~contirob_gym.tasks.Sensing.inputs_key`): a ``paper`` model is
refused on ``noisy`` and a ``helical`` model on ``sparse``.

Sensor noise: on a noisy task the regressor trains on the task's own noise model applied to the
``train`` and ``val`` shapes (:meth:`contirob_gym.tasks.Task.reading`, one seeded draw per shape),
so its inputs match those of the trials. The look-up table holds the noise-free ``train`` shapes
(noise on the table would only add to the distance's error). On a partial-sensing task (the
task's ``sensed`` points) unsensed points read as 0 in the trials' targets, the table and the
regressor's training inputs alike, so both compare what is sensed.

Training cost: 0 model evaluations for both (the optima are the dataset's). Seconds: the wall
time of one training (mean over the models) read from the ``<model stem>.training.json`` files,
and for ``nearest-neighbour`` the time to build its table, measured once by
``contirob train regressor configs/methods/nearest-neighbour.yaml`` and read from its
``cost_file``, so the reported cost is the same in every run.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import hashlib
import itertools
import json
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from contirob_gym.benchmark.methods._models import checked_sha256, file_sha256, record_path
from contirob_gym.benchmark.methods.gradient import GaussNewton, GaussNewtonSettings, _Starts
from contirob_gym.benchmark.protocol import Query, register

if TYPE_CHECKING:
    import torch

    from contirob_gym.benchmark.config import MethodEntry
    from contirob_gym.benchmark.problem import SearchSpace
    from contirob_gym.tasks import Sensing, Task

#: Length of a shape's feature vector: 8 division points x 3 and the TCP vector.
FEATURE_DIM = 27
#: Format tag stored in every regressor model file.
MODEL_FORMAT = "contirob-regressor/1"
#: Relative tolerance on ``L`` when a trial's target is checked against the method's dataset.
LENGTH_RTOL = 1e-9


# -- features and data ------------------------------------------------------------------------


def shape_features(points: np.ndarray, tcp: np.ndarray, length: float) -> np.ndarray:
    """The feature vector of sensed shapes (see the module docstring).

    Parameters
    ----------
    points : ndarray, shape (..., 8, 3)
        Sensed division points.
    tcp : ndarray, shape (..., 3)
        TCP (unit tip tangent) vectors.
    length : float
        Backbone length ``L``.

    Returns
    -------
    ndarray, shape (..., 27)
        ``(points / (L sqrt 8)).reshape(..., 24)`` followed by ``tcp``.
    """
    p = np.asarray(points, dtype=np.float64)
    t = np.asarray(tcp, dtype=np.float64)
    if p.shape[-2:] != (8, 3) or t.shape[-1:] != (3,) or p.shape[:-2] != t.shape[:-1]:
        raise ValueError(f"points must be (..., 8, 3) and tcp (..., 3), got {p.shape}, {t.shape}")
    scaled = p.reshape(*p.shape[:-2], 24) / (float(length) * np.sqrt(8.0))
    return np.concatenate([scaled, t], axis=-1)


def _task(name: str) -> Task:
    from contirob_gym.tasks import get_task

    return get_task(name)


def training_pairs(task_name: str, split: str) -> tuple[np.ndarray, np.ndarray]:
    """Inputs and targets of the regressor on ``split`` (``"train"`` or ``"val"`` only).

    Parameters
    ----------
    task_name : str
        Protocol-2 task name.
    split : str
        ``"train"`` or ``"val"``; ``"test"`` is refused (nothing is ever fitted on it).

    Returns
    -------
    X : ndarray, shape (n, 27)
        :func:`shape_features` of the sensed shapes (:meth:`~contirob_gym.tasks.Task.reading`:
        the task's noise model, one seeded draw per shape, and unsensed points as 0).
    Y : ndarray, shape (n, 2K)
        Reference-optimum coefficients, flat layout ``(c_x0..c_x{K-1}, c_y0..)``.
    """
    if split not in ("train", "val"):
        raise ValueError(f"the regressor learns from 'train' and 'val' only, not {split!r}")
    task = _task(task_name)
    shapes = task.targets(split)
    if not task.exact_sensing:
        points = np.stack([task.reading(split, i) for i in range(len(shapes))])
    else:
        points = np.asarray(shapes.division_points)
    X = shape_features(points, shapes.tcp, shapes.length)
    coeffs = np.asarray(shapes.optimum(task.K).coeffs)
    return X, coeffs.reshape(coeffs.shape[0], -1).astype(np.float64)


@dataclass(frozen=True)
class LookupTable:
    """The ``train`` shapes of a task and their reference optima (read-only arrays).

    Attributes
    ----------
    dataset, robot : str
        Dataset and robot of the shapes.
    K : int
        Modes per axis of the optima.
    length : float
        Backbone length ``L`` of the shapes.
    ids : ndarray, shape (n,)
        Shape ids.
    features : ndarray, shape (n, 27)
        :func:`shape_features` of the noise-free shapes, as sensed (unsensed points read as 0).
    coeffs : ndarray, shape (n, 2K)
        Their reference-optimum coefficients (flat layout).
    seconds : float
        Wall time this process took to build the table.
    sensing : Sensing
        The sensing contract of the task the table was built for: its features hold the sensed
        points only (unsensed ones 0). Part of the table's cache key.
    """

    dataset: str
    robot: str
    K: int
    length: float
    ids: np.ndarray
    features: np.ndarray
    coeffs: np.ndarray
    seconds: float
    sensing: Sensing

    def nearest(self, feature: np.ndarray) -> int:
        """Row of the table closest to ``feature`` ``(27,)`` (Euclidean; first on ties)."""
        d2 = np.sum((self.features - np.asarray(feature, dtype=np.float64)) ** 2, axis=1)
        return int(np.argmin(d2))


def _build_table(task_name: str) -> LookupTable:
    start = time.perf_counter()
    task = _task(task_name)
    shapes = task.targets("train")
    points = np.asarray(shapes.division_points)
    sensing = task.sensing
    if sensing.partial:  # compare what is sensed: unsensed points read as 0
        points = np.where(sensing.mask[:, None], points, 0.0)
    features = shape_features(points, shapes.tcp, shapes.length)
    coeffs = np.asarray(shapes.optimum(task.K).coeffs)
    coeffs = np.array(coeffs.reshape(coeffs.shape[0], -1), dtype=np.float64)
    for a in (features, coeffs):
        a.flags.writeable = False
    seconds = time.perf_counter() - start
    return LookupTable(task.dataset, task.robot, task.K, float(shapes.length),
                       shapes.ids, features, coeffs, seconds, sensing)  # fmt: skip


def lookup_table(task_name: str) -> LookupTable:
    """The look-up table of a task's ``train`` split, built once per process.

    Memoised in the one dataset cache (:func:`contirob_gym.datasets.cached`, so a different
    data folder gets its own) under the task's dataset, robot, ``K`` and sensing key
    (:attr:`~contirob_gym.tasks.Sensing.key`): tasks on the same shapes that sense differently
    (``helical`` senses every point, ``sparse`` and ``fewer`` only some) never share a table.
    """
    from contirob_gym.datasets import cached

    task = _task(task_name)
    key = ("amortised.lookup_table", task.dataset, task.robot, task.K, task.sensing.key)
    return cached(key, lambda: _build_table(task_name))


def cost_path(model: str | Path) -> Path:
    """Where the training cost of a model file is written: its training record
    ``<model stem>.training.json`` (:func:`~contirob_gym.benchmark.methods._models.record_path`)."""
    return record_path(model)


# -- the shared LM refinement -----------------------------------------------------------------


class _AmortisedLM(GaussNewton):
    """Levenberg-Marquardt from a start computed from the observed target.

    Subclasses set :attr:`_K`, :attr:`_length` and :attr:`_sensing` (of their task) before
    calling ``super().__init__`` and implement :meth:`_start`.
    """

    information = "gradient"
    amortised = True
    _K: int
    _length: float
    _sensing: Sensing
    _what: str

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        if self.space.dim != 2 * self._K:
            raise ValueError(
                f"{self._what} (task {self.settings.task!r}) is set up for K={self._K} "
                f"({2 * self._K} coefficients), but the trial's search space has {self.space.dim}: "
                "use a table/model of the trial's task (setting 'task')"
            )
        self._starts = _Starts(self.space)  # restarts: the straight rod, then Sobol (as LM's)
        self._observed = False

    def _start(self, feature: np.ndarray) -> np.ndarray:
        """The learned start ``(2K,)`` for the target's feature ``(27,)``."""
        raise NotImplementedError

    def observe_target(self, points: np.ndarray, tcp: np.ndarray, length: float) -> None:
        """Compute the learned start from the sensed target, clip it into the box, start LM there.

        Parameters
        ----------
        points : ndarray, shape (8, 3)
            Sensed division points (unsensed ones read as 0); the sensed ones must be those of
            the method's task (else ``ValueError``: another sensing).
        tcp : ndarray, shape (3,)
            TCP vector.
        length : float
            ``L``; must be the dataset's (else ``ValueError``: another dataset).
        """
        if not np.isclose(float(length), self._length, rtol=LENGTH_RTOL, atol=0.0):
            raise ValueError(
                f"{self._what} (task {self.settings.task!r}) is set up for shapes of L = "
                f"{self._length}, but the trial's target has L = {float(length)}: the trial is "
                "on another dataset; use a table/model of the trial's task (setting 'task')"
            )
        p = np.asarray(points, dtype=np.float64)
        seen = tuple(int(i) for i in np.flatnonzero(np.any(p != 0.0, axis=-1)))
        if p.shape == (8, 3) and seen != self._sensing.sensed:
            raise ValueError(
                f"{self._what} (task {self.settings.task!r}) is set up for sensed points "
                f"{list(self._sensing.sensed)}, but the trial's target senses points {list(seen)} "
                "(the others read as 0): the trial senses differently; use a table/model of the "
                "trial's task (setting 'task')"
            )
        x0 = self._start(shape_features(points, tcp, length))
        self._begin(np.clip(np.asarray(x0, dtype=np.float64), self.space.lower, self.space.upper))
        self._observed = True

    def ask(self) -> np.ndarray | Query | None:
        if not self._observed:
            raise RuntimeError(
                f"{type(self).__name__} needs observe_target() before its first ask (the runner "
                "calls it with the sensed target)"
            )
        return super().ask()


# -- nearest neighbour ------------------------------------------------------------------------


def _check_task(name: str) -> None:
    from contirob_gym.tasks import TASKS

    if name not in TASKS:
        raise ValueError(f"unknown task {name!r}; valid tasks: {sorted(TASKS)}")


@dataclass(frozen=True)
class NearestNeighbourSettings(GaussNewtonSettings):
    """Settings of the nearest-neighbour start (and LM's, :class:`GaussNewtonSettings`).

    Attributes
    ----------
    task : str
        Protocol-2 task whose ``train`` split is looked up.
    cost_file : str or None
        JSON recording the time to build the table (``contirob train regressor CONFIG`` writes
        it), relative to the method config's folder (absolute once loaded); ``None``: measured
        in this process.
    """

    task: str = "paper"
    cost_file: str | None = None

    def __post_init__(self) -> None:
        super().__post_init__()
        _check_task(self.task)


@register("nearest-neighbour", "LM from the optimum of the closest train shape (look-up table)")
class NearestNeighbour(_AmortisedLM):
    """Levenberg-Marquardt from the stored optimum of the nearest ``train`` shape."""

    Settings = NearestNeighbourSettings
    deterministic = True
    _what = "nearest-neighbour"

    def __init__(
        self,
        space: SearchSpace,
        budget: int | None,
        seed: np.random.SeedSequence,
        settings: NearestNeighbourSettings,
        repeat: int = 0,
    ) -> None:
        self._table = lookup_table(settings.task)
        self._K, self._length = self._table.K, self._table.length
        self._sensing = self._table.sensing
        super().__init__(space, budget, seed, settings, repeat)
        self.neighbour: int | None = None  # row of the table used (after observe_target)

    def _start(self, feature: np.ndarray) -> np.ndarray:
        self.neighbour = self._table.nearest(feature)
        return self._table.coeffs[self.neighbour]

    @staticmethod
    def resolve_settings(settings: dict, config_dir: Path) -> dict:
        """Make ``cost_file`` absolute."""
        out = dict(settings)
        if out.get("cost_file") is not None:
            out["cost_file"] = str((Path(config_dir) / out["cost_file"]).resolve())
        return out

    @staticmethod
    def identity_settings(settings: dict) -> dict:
        """The trial hash leaves out ``cost_file`` (it does not change a trial's numbers)."""
        out = dict(settings)
        out.pop("cost_file", None)
        return out

    @classmethod
    def training_cost(cls, settings: dict) -> dict:
        """``{"evaluations": 0, "seconds": table build time}`` (the recorded time if
        ``cost_file`` exists, else this process's)."""
        path = settings.get("cost_file")
        if path is not None and Path(path).is_file():
            data = json.loads(Path(path).read_text(encoding="utf-8"))
            if data.get("task") != settings.get("task", "paper"):
                raise ValueError(f"{path}: cost of task {data.get('task')!r}, not of this config")
            return {"evaluations": 0, "seconds": float(data["wall_time_s"])}
        table = lookup_table(settings.get("task", "paper"))
        return {"evaluations": 0, "seconds": float(table.seconds)}


# -- the regressor ----------------------------------------------------------------------------


def _default_models() -> list[str]:
    return [f"regressor-paper.seed{i}.pt" for i in range(3)]


@dataclass(frozen=True)
class RegressorSettings(GaussNewtonSettings):
    """Settings of the regressor's start (and LM's, :class:`GaussNewtonSettings`).

    Attributes
    ----------
    task : str
        Protocol-2 task the models are trained on (its ``train`` split, early stopping on ``val``).
    models : list of str
        Model files, one per training seed, relative to the method config's folder (absolute
        once loaded). Repeat ``r`` of a trial uses ``models[r]``.
    models_sha256 : list of str or None, or None
        Filled on load from the files (``None`` for a missing one); the trials' config hash
        names the models by these.
    """

    task: str = "paper"
    models: list[str] = field(default_factory=_default_models)
    models_sha256: list[str | None] | None = None

    def __post_init__(self) -> None:
        super().__post_init__()
        _check_task(self.task)
        if not self.models:
            raise ValueError("models must name at least one model file")
        if self.models_sha256 is not None and len(self.models_sha256) != len(self.models):
            raise ValueError("models_sha256 must have one entry per model")


@dataclass(frozen=True)
class RegressorTrainSettings:
    """Training settings of the regressor (``train`` of its method config).

    Attributes
    ----------
    seeds : list of int
        Training seed of each model (``seeds[i]`` trains ``models[i]``).
    hidden : list of int
        Widths of the hidden layers (ReLU).
    epochs : int
        Maximum full-batch Adam epochs.
    lr : float
        Adam learning rate.
    weight_decay : float
        Adam's L2 weight decay.
    patience : int
        Stop when the ``val`` loss has not improved for this many epochs (the best epoch's
        weights are kept).
    torch_threads : int
        Torch intra-op threads while training (fixed, for reproducible sums).
    """

    seeds: list[int] = field(default_factory=lambda: [0, 1, 2])
    hidden: list[int] = field(default_factory=lambda: [128, 128])
    epochs: int = 300
    lr: float = 1e-2
    weight_decay: float = 0.0
    patience: int = 50
    torch_threads: int = 1

    def __post_init__(self) -> None:
        if not self.seeds or len(set(self.seeds)) != len(self.seeds):
            raise ValueError(f"seeds must be distinct and non-empty, got {self.seeds}")
        if not self.hidden or min(self.hidden) < 1:
            raise ValueError(f"hidden widths must be >= 1, got {self.hidden}")
        for name in ("epochs", "patience", "torch_threads"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if not self.lr > 0 or self.weight_decay < 0:
            raise ValueError(f"lr must be > 0 and weight_decay >= 0, got {self.lr}, "
                             f"{self.weight_decay}")  # fmt: skip


@dataclass(frozen=True)
class RegressorModel:
    """A trained regressor, evaluated in numpy (float64; no torch state is touched per trial).

    Attributes
    ----------
    task, dataset, robot : str
        What it was trained on.
    K : int
        Modes per axis of its outputs.
    length : float
        ``L`` of its dataset.
    layers : tuple of (ndarray (out, in), ndarray (out,))
        Weights and biases; ReLU between layers.
    x_mean, x_std : ndarray, shape (27,)
        Input standardisation.
    y_mean, y_std : ndarray, shape (2K,)
        Output standardisation.
    """

    task: str
    dataset: str
    robot: str
    K: int
    length: float
    layers: tuple
    x_mean: np.ndarray
    x_std: np.ndarray
    y_mean: np.ndarray
    y_std: np.ndarray

    def predict(self, features: np.ndarray) -> np.ndarray:
        """Coefficients ``(n, 2K)`` for features ``(n, 27)`` (or ``(2K,)`` for ``(27,)``)."""
        h = (np.asarray(features, dtype=np.float64) - self.x_mean) / self.x_std
        for i, (W, b) in enumerate(self.layers):
            h = h @ W.T + b
            if i < len(self.layers) - 1:
                h = np.maximum(h, 0.0)
        return h * self.y_std + self.y_mean


def _to_model(payload: dict) -> RegressorModel:
    if payload.get("format") != MODEL_FORMAT:
        raise ValueError(f"not a regressor model (format {payload.get('format')!r})")
    state = payload["state_dict"]
    n_layers = len(payload["hidden"]) + 1
    layers = []
    for i in range(n_layers):
        W = state[f"net.{2 * i}.weight"].double().numpy()
        b = state[f"net.{2 * i}.bias"].double().numpy()
        layers.append((W, b))
    stats = {k: payload[k].double().numpy() for k in ("x_mean", "x_std", "y_mean", "y_std")}
    return RegressorModel(payload["task"], payload["dataset"], payload["robot"], int(payload["K"]),
                          float(payload["length"]), tuple(layers), **stats)  # fmt: skip


def _read_only_copy(a: np.ndarray) -> np.ndarray:
    out = np.array(a, dtype=np.float64, copy=True)
    out.flags.writeable = False
    return out


def _model_copy(m: RegressorModel) -> RegressorModel:
    """``m`` with fresh read-only copies of every array (nothing shared with ``m``)."""
    layers = tuple((_read_only_copy(W), _read_only_copy(b)) for W, b in m.layers)
    return dataclasses.replace(
        m,
        layers=layers,
        x_mean=_read_only_copy(m.x_mean),
        x_std=_read_only_copy(m.x_std),
        y_mean=_read_only_copy(m.y_mean),
        y_std=_read_only_copy(m.y_std),
    )


@functools.lru_cache(maxsize=16)
def _load_model_cached(path: str, sha256: str) -> RegressorModel:
    import torch

    data = Path(path).read_bytes()
    if hashlib.sha256(data).hexdigest() != sha256:
        raise ValueError(f"model file {path} changed since the config was loaded")
    with open(path, "rb") as fh:
        payload = torch.load(fh, map_location="cpu", weights_only=True)
    return _model_copy(_to_model(payload))


def load_model(path: str, sha256: str) -> RegressorModel:
    """The model at ``path`` (read and checked once per path and hash; refuses a file that
    changed).

    Every call returns its own read-only copies of the weights and standardisation arrays, so
    no caller can change the model another caller (or a later call) gets, even by setting an
    array writeable again. :func:`load_model.cache_clear` empties the cache.
    """
    return _model_copy(_load_model_cached(path, sha256))


load_model.cache_clear = _load_model_cached.cache_clear  # type: ignore[attr-defined]


def model_sensing(model: RegressorModel, path: str) -> Sensing:
    """The sensing contract a regressor model was trained on: that of its recorded task
    (``ValueError`` when the task is not a protocol-2 task)."""
    from contirob_gym.tasks import TASKS

    if model.task not in TASKS:
        raise ValueError(
            f"model {path} records task {model.task!r}, which is not a protocol-2 task: its "
            f"sensing is unknown; valid tasks: {sorted(TASKS)}"
        )
    return TASKS[model.task].sensing


@register("regressor", "LM from an MLP's prediction of the optimum (one model per train seed)")
class Regressor(_AmortisedLM):
    """Levenberg-Marquardt from a torch MLP's one-shot prediction; repeat ``r`` uses model ``r``."""

    Settings = RegressorSettings
    TrainSettings = RegressorTrainSettings
    deterministic = False  # a stochastic training: one trial per trained model
    _what = "regressor"

    def __init__(
        self,
        space: SearchSpace,
        budget: int | None,
        seed: np.random.SeedSequence,
        settings: RegressorSettings,
        repeat: int = 0,
    ) -> None:
        if not 0 <= repeat < len(settings.models):
            raise ValueError(f"repeat {repeat} has no model: settings.models has "
                             f"{len(settings.models)}")  # fmt: skip
        path = settings.models[repeat]
        sha = (settings.models_sha256 or [None] * len(settings.models))[repeat]
        if sha is None:
            if not Path(path).is_file():
                raise FileNotFoundError(
                    f"regressor model {path} not found: train it with "
                    "`contirob train regressor <its method config>`"
                )
            sha = file_sha256(path)
        self._model = load_model(str(path), sha)
        task = _task(settings.task)
        m = self._model
        if (m.dataset, m.robot, m.K) != (task.dataset, task.robot, task.K):
            raise ValueError(
                f"model {path} is trained on {m.dataset}/{m.robot} K={m.K} (task {m.task!r}), "
                f"not on setting task {settings.task!r} ({task.dataset}/{task.robot} K={task.K})"
            )
        model_sensing(m, str(path)).require(
            task.sensing, f"model {path} (trained on task {m.task!r})", seed=False
        )
        self._K, self._length, self._sensing = m.K, m.length, task.sensing
        super().__init__(space, budget, seed, settings, repeat)

    def _start(self, feature: np.ndarray) -> np.ndarray:
        return self._model.predict(feature[None, :])[0]

    @staticmethod
    def resolve_settings(settings: dict, config_dir: Path) -> dict:
        """Make every model path absolute and record its SHA-256 (``None`` while untrained),
        checked against its training record
        (:func:`~contirob_gym.benchmark.methods._models.checked_sha256`)."""
        out = dict(settings)
        paths = [(Path(config_dir) / m).resolve() for m in out.get("models", _default_models())]
        out["models"] = [str(p) for p in paths]
        hint = "contirob train regressor <this method config>"
        out["models_sha256"] = [checked_sha256(p, out.get("task"), hint) for p in paths]
        return out

    @staticmethod
    def identity_settings(settings: dict) -> dict:
        """The models enter the trial hash by content (their SHA-256), not by their paths."""
        out = dict(settings)
        shas = out.get("models_sha256")
        if shas and all(s is not None for s in shas):
            out.pop("models", None)
        return out

    @classmethod
    def repeats(cls, settings: dict, config_repeats: int) -> int:
        """One trial per trained model (``len(models)``), whatever the config's ``repeats``."""
        return len(settings.get("models", _default_models()))

    @classmethod
    def training_cost(cls, settings: dict) -> dict:
        """``{"evaluations": 0, "seconds": mean wall time of one training, "seconds_per_model":
        [...]}`` from the models' ``<model stem>.training.json``.

        Raises
        ------
        FileNotFoundError
            A model has no training JSON.
        ValueError
            A JSON is of another model file than the one loaded (its SHA-256 differs).
        """
        models = settings.get("models", _default_models())
        shas = settings.get("models_sha256") or [None] * len(models)
        seconds = []
        for model, sha in zip(models, shas, strict=True):
            path = cost_path(model)
            if not path.is_file():
                raise FileNotFoundError(
                    f"{path}: no training cost; train with `contirob train regressor CONFIG`"
                )
            data = json.loads(path.read_text(encoding="utf-8"))
            if sha is not None and data.get("model_sha256") != sha:
                raise ValueError(f"{path}: cost of model {data.get('model_sha256')!r}, but "
                                 f"{model} is {sha!r}")  # fmt: skip
            seconds.append(float(data["wall_time_s"]))
        return {"evaluations": 0, "seconds": float(np.mean(seconds)),
                "seconds_per_model": seconds}  # fmt: skip


# -- training ---------------------------------------------------------------------------------


@contextlib.contextmanager
def deterministic_torch(threads: int) -> Iterator[None]:
    """Run the block with deterministic torch algorithms on ``threads`` intra-op threads,
    restoring both process-wide settings afterwards (also when it raises)."""
    import torch

    from contirob_gym.benchmark.methods.ppo import torch_threads

    previous = torch.are_deterministic_algorithms_enabled()
    torch.use_deterministic_algorithms(True)
    try:
        with torch_threads(threads):
            yield
    finally:
        torch.use_deterministic_algorithms(previous)


def _mlp(n_in: int, hidden: list[int], n_out: int, generator: torch.Generator) -> torch.nn.Module:
    """``Sequential(Linear, ReLU, ..., Linear)`` in float32, initialised like ``nn.Linear`` but
    from ``generator`` (the global torch RNG is never used)."""
    import math

    import torch
    from torch import nn

    widths = [n_in, *hidden, n_out]
    mods: list[nn.Module] = []
    for i, (a, b) in enumerate(itertools.pairwise(widths)):
        lin = nn.Linear(a, b)
        with torch.no_grad():
            nn.init.kaiming_uniform_(lin.weight, a=math.sqrt(5), generator=generator)
            nn.init.uniform_(lin.bias, -1 / math.sqrt(a), 1 / math.sqrt(a), generator=generator)
        mods.append(lin)
        if i < len(widths) - 2:
            mods.append(nn.ReLU())

    class MLP(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.net = nn.Sequential(*mods)

        def forward(self, x: torch.Tensor) -> torch.Tensor:
            return self.net(x)

    return MLP()


def fit(task_name: str, seed: int, t: RegressorTrainSettings) -> tuple[dict, dict]:
    """Train one regressor on ``task_name``'s ``train`` split, early stopping on ``val``.

    Full-batch Adam on the MSE of the standardised outputs; the weights of the epoch with the
    lowest ``val`` loss are kept. Deterministic for a seed on CPU (seeded torch generator,
    deterministic algorithms, ``t.torch_threads`` threads).

    Parameters
    ----------
    task_name : str
        Protocol-2 task.
    seed : int
        Training seed (initial weights).
    t : RegressorTrainSettings
        Size and optimiser settings (``t.seeds`` is not used here).

    Returns
    -------
    payload : dict
        What :func:`torch.save` writes (weights, standardisation, task facts).
    info : dict
        ``epochs``, ``best_epoch``, ``train_loss``, ``val_loss`` (standardised MSE at the best
        epoch), ``n_train``, ``n_val``.
    """
    import torch

    task = _task(task_name)
    Xtr, Ytr = training_pairs(task_name, "train")
    Xva, Yva = training_pairs(task_name, "val")
    x_mean, x_std = Xtr.mean(axis=0), np.maximum(Xtr.std(axis=0), 1e-8)
    y_mean, y_std = Ytr.mean(axis=0), np.maximum(Ytr.std(axis=0), 1e-8)

    def tensor(a: np.ndarray) -> torch.Tensor:
        return torch.as_tensor(np.asarray(a, dtype=np.float32))

    xtr, ytr = tensor((Xtr - x_mean) / x_std), tensor((Ytr - y_mean) / y_std)
    xva, yva = tensor((Xva - x_mean) / x_std), tensor((Yva - y_mean) / y_std)
    with deterministic_torch(t.torch_threads):
        gen = torch.Generator().manual_seed(int(seed))
        net = _mlp(FEATURE_DIM, list(t.hidden), Ytr.shape[1], gen)
        opt = torch.optim.Adam(net.parameters(), lr=t.lr, weight_decay=t.weight_decay)
        best = (np.inf, 0, np.inf, {k: v.clone() for k, v in net.state_dict().items()})
        epoch = 0
        for epoch in range(1, t.epochs + 1):
            opt.zero_grad()
            loss = torch.mean((net(xtr) - ytr) ** 2)
            loss.backward()
            opt.step()
            with torch.no_grad():
                val = float(torch.mean((net(xva) - yva) ** 2))
            if val < best[0]:
                with torch.no_grad():
                    train_loss = float(torch.mean((net(xtr) - ytr) ** 2))
                best = (val, epoch, train_loss, {k: v.clone() for k, v in net.state_dict().items()})
            elif epoch - best[1] >= t.patience:
                break
    val_loss, best_epoch, train_loss, state = best
    payload = {
        "format": MODEL_FORMAT, "task": task.name, "dataset": task.dataset, "robot": task.robot,
        "K": int(task.K), "length": float(task.targets("train").length),
        "hidden": [int(h) for h in t.hidden], "seed": int(seed), "state_dict": state,
        "x_mean": tensor(x_mean), "x_std": tensor(x_std),
        "y_mean": tensor(y_mean), "y_std": tensor(y_std),
    }  # fmt: skip
    info = {"epochs": epoch, "best_epoch": best_epoch, "train_loss": train_loss,
            "val_loss": val_loss, "n_train": len(Xtr), "n_val": len(Xva)}  # fmt: skip
    return payload, info


def train(
    entry: MethodEntry,
    config_path: Path,
    epochs: int | None = None,
    log: Callable[[str], object] = print,
) -> list[Path]:
    """Train every model of a ``regressor`` method entry; returns the written paths.

    ``models[i]`` is trained with seed ``train.seeds[i]``; each gets ``<model stem>.training.json``
    (wall seconds, epochs, losses, versions, the model's SHA-256) beside it.
    """
    import torch

    from contirob_gym.benchmark.run import package_versions

    s = RegressorSettings(**entry.settings)
    assert entry.train is not None  # a trained method's entry always has train settings
    t = RegressorTrainSettings(**entry.train)
    if epochs is not None:
        t = dataclasses.replace(t, epochs=int(epochs))
    if len(t.seeds) != len(s.models):
        raise ValueError(f"{config_path}: train.seeds has {len(t.seeds)} seeds for "
                         f"{len(s.models)} models; give one seed per model")  # fmt: skip
    written = []
    for model, seed in zip(s.models, t.seeds, strict=True):
        start = time.perf_counter()
        payload, info = fit(s.task, seed, t)
        wall = time.perf_counter() - start
        path = Path(model)
        path.parent.mkdir(parents=True, exist_ok=True)
        torch.save(payload, path)
        cost = {
            "method": "regressor", "task": s.task, "split": "train", "early_stopping": "val",
            "config": str(config_path), "model": path.name, "model_sha256": file_sha256(path),
            "seed": int(seed), "wall_time_s": wall, "timesteps": 0, "evaluations": 0,
            **info, "train": {**asdict(t), "seeds": [int(seed)]}, "device": "cpu",
            "torch_threads": t.torch_threads, "versions": package_versions(),
        }  # fmt: skip
        cpath = cost_path(path)
        cpath.write_text(json.dumps(cost, indent=2, sort_keys=True) + "\n")
        log(f"model: {path} (seed {seed}, {info['epochs']} epochs, best {info['best_epoch']}, "
            f"val loss {info['val_loss']:.4g}, {wall:.2f} s)")  # fmt: skip
        log(f"training cost: {cpath}")
        written += [path, cpath]
    return written


def record_table_cost(
    entry: MethodEntry, config_path: Path, log: Callable[[str], object] = print
) -> Path:
    """Measure the time to build a ``nearest-neighbour`` entry's table (in this process, from
    the dataset's archive) and write it to its ``cost_file``."""
    from contirob_gym.benchmark.run import package_versions
    from contirob_gym.datasets import clear_cache

    s = NearestNeighbourSettings(**entry.settings)
    if s.cost_file is None:
        raise ValueError(f"{config_path}: settings.cost_file is not set; nothing to record")
    clear_cache()  # time the build from the archive, as a fresh process does
    table = lookup_table(s.task)
    cost = {
        "method": "nearest-neighbour", "task": s.task, "split": "train",
        "config": str(config_path), "wall_time_s": table.seconds, "timesteps": 0,
        "evaluations": 0, "shapes": len(table.ids), "versions": package_versions(),
    }  # fmt: skip
    path = Path(s.cost_file)
    path.write_text(json.dumps(cost, indent=2, sort_keys=True) + "\n")
    log(f"table: {len(table.ids)} train shapes of {s.task!r} in {table.seconds:.3f} s")
    log(f"training cost: {path}")
    return path


def main(argv: list[str] | None = None, prog: str = "contirob train regressor") -> int:
    """``contirob train regressor CONFIG``: train a regressor config's models (one per seed), or
    record a nearest-neighbour config's table build time; files are written beside the config."""
    from contirob_gym.benchmark.config import method_config_for_command
    from contirob_gym.commands.benchmark import train_regressor_parser

    parser = train_regressor_parser(prog)
    args = parser.parse_args(argv)
    found = method_config_for_command(args.config, prog, out=args.out)
    if found is None:
        return 2
    path, entry = found
    try:
        if entry.method == "regressor":
            train(entry, path, epochs=args.epochs)
        elif entry.method == "nearest-neighbour":
            record_table_cost(entry, path)
        else:
            print(f"{prog}: {path}: method must be 'regressor' or 'nearest-neighbour', "
                  f"got {entry.method!r}", file=sys.stderr)  # fmt: skip
            return 2
    except ValueError as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return 2
    return 0
