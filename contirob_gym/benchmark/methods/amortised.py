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

The learned models themselves live in :mod:`contirob_gym.learned`: the 27-feature of a shape
(:func:`~contirob_gym.learned.features.shape_features`, scaled like the benchmark's residual), the
look-up table (:mod:`~contirob_gym.learned.lookup`), the regressor's numpy inference
(:mod:`~contirob_gym.learned.regressor`) and torch training
(:mod:`~contirob_gym.learned.regressor_training`), and their training records
(:class:`~contirob_gym.learned.records.TrainingRecord`). This module is the adapters over them.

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

import dataclasses
import json
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from contirob_gym.benchmark.methods.gradient import GaussNewton, GaussNewtonSettings, _Starts
from contirob_gym.benchmark.protocol import Query, register
from contirob_gym.learned.features import shape_features, task_of, training_pairs
from contirob_gym.learned.lookup import LookupTable, lookup_table
from contirob_gym.learned.records import TrainingRecord, checked_sha256, file_sha256, record_path
from contirob_gym.learned.regressor import RegressorModel, load_model, model_sensing
from contirob_gym.learned.regressor_training import RegressorTrainSettings, fit

if TYPE_CHECKING:
    from contirob_gym.benchmark.config import MethodEntry
    from contirob_gym.benchmark.problem import SearchSpace
    from contirob_gym.tasks import Sensing

# Imported from here by contirob_gym.tracking.trackers (shape_features, load_model, file_sha256)
# and tests/test_sensing_contract.py (shape_features), besides this module's own use.
__all__ = ["LENGTH_RTOL", "LookupTable", "NearestNeighbour", "NearestNeighbourSettings",
           "Regressor", "RegressorModel", "RegressorSettings", "RegressorTrainSettings",
           "file_sha256", "fit", "load_model", "lookup_table", "main", "record_table_cost",
           "shape_features", "train", "training_pairs"]  # fmt: skip

#: Relative tolerance on ``L`` when a trial's target is checked against the method's dataset.
LENGTH_RTOL = 1e-9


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


def _checktask_of(name: str) -> None:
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
        _checktask_of(self.task)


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
        _checktask_of(self.task)
        if not self.models:
            raise ValueError("models must name at least one model file")
        if self.models_sha256 is not None and len(self.models_sha256) != len(self.models):
            raise ValueError("models_sha256 must have one entry per model")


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
        task = task_of(settings.task)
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
            path = record_path(model)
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

    from contirob_gym._machine import package_versions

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
        extra = {"early_stopping": "val", "config": str(config_path), "model": path.name,
                 **info, "train": {**asdict(t), "seeds": [int(seed)]}, "device": "cpu",
                 "torch_threads": t.torch_threads}  # fmt: skip
        record = TrainingRecord(what="regressor", task=s.task, split="train", seed=int(seed),
                                timesteps=0, evaluations=0, wall_time_s=wall,
                                versions=package_versions(), model_sha256=file_sha256(path),
                                extra=extra)  # fmt: skip
        cpath = record.write(record_path(path))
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
    from contirob_gym._machine import package_versions
    from contirob_gym.datasets import clear_cache

    s = NearestNeighbourSettings(**entry.settings)
    if s.cost_file is None:
        raise ValueError(f"{config_path}: settings.cost_file is not set; nothing to record")
    clear_cache()  # time the build from the archive, as a fresh process does
    table = lookup_table(s.task)
    record = TrainingRecord(
        what="nearest-neighbour", task=s.task, split="train", seed=None, timesteps=0,
        evaluations=0, wall_time_s=table.seconds, versions=package_versions(),
        extra={"config": str(config_path), "shapes": len(table.ids)},
    )  # fmt: skip
    path = record.write(s.cost_file)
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
