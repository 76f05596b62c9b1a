"""Trained model files and their training records (``<model stem>.training.json``).

Every learned model (the regressor's ``.pt`` files, PPO/SAC policies' ``.zip`` files, the
nearest-neighbour look-up table's build record) is described by one :class:`TrainingRecord`
written beside the model: what was trained, on which task and split, with which seed, for how
many steps and counted evaluations, in how many wall seconds, with which package versions, the
model's SHA-256 and the training curve's file.

A method config that names a model is checked against that record before the model is used
(:func:`checked_sha256`), so a model that was retrained, replaced or copied from another config
is refused with a message that says so instead of silently producing other numbers.

The JSON layout is flat: the record's fields under their own names (``wall_time_s``,
``timesteps``, ``model_sha256``, ...) and every other key of :attr:`TrainingRecord.extra` beside
them. Records written before this schema (PPO's without ``method``, ``seed`` or
``evaluations``) load with those fields filled from what they hold
(:meth:`TrainingRecord.from_dict`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


def file_sha256(path: str | Path) -> str:
    """SHA-256 of a file's bytes (hex)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def record_path(model: str | Path) -> Path:
    """The training record of a model file: ``<stem>.training.json`` beside it (the ``.zip`` or
    ``.pt`` suffix removed)."""
    path = Path(model)
    stem = path.name.removesuffix(".zip").removesuffix(".pt")
    return path.with_name(stem + ".training.json")


def curve_path(model: str | Path) -> Path:
    """The training curve of a model file: ``<stem>.training.csv`` beside it."""
    return record_path(model).with_suffix(".csv")


#: The record's own keys in its JSON file (everything else is :attr:`TrainingRecord.extra`).
RECORD_KEYS = ("method", "task", "split", "seed", "timesteps", "evaluations", "wall_time_s",
               "versions", "model_sha256", "curve")  # fmt: skip


@dataclass(frozen=True)
class TrainingRecord:
    """What one training produced, and what it cost (one schema for every learned model).

    Attributes
    ----------
    what : str
        Registry name of the model's method (``"ppo"``, ``"sac"``, ``"regressor"``,
        ``"nearest-neighbour"``, ``"ppo-track"``); JSON key ``method``.
    task : str or None
        Task trained on (``None`` for models trained on something else, e.g. trajectories).
    split : str
        Split trained on (always ``"train"`` in the benchmark; ``val`` only for early stopping).
    seed : int or None
        Training seed.
    timesteps : int
        Env steps of training (0 for supervised models: see ``extra["epochs"]``).
    evaluations : int
        Model evaluations counted as training cost: one per env step for an RL policy, 0 for
        models learned from the dataset's stored optima (their labels are charged apart).
    wall_time_s : float
        Wall seconds of the training.
    versions : dict
        Package versions of the training process.
    model_sha256 : str or None
        SHA-256 of the model file written (``None``: no file, e.g. a look-up table).
    curve : str or None
        File name of the training curve beside the record (``None``: none written).
    extra : dict
        Everything else the trainer records (config, settings, train settings, device, torch
        threads, losses, ...), JSON-serialisable.
    """

    what: str
    task: str | None
    split: str
    seed: int | None
    timesteps: int
    evaluations: int
    wall_time_s: float
    versions: dict = field(default_factory=dict)
    model_sha256: str | None = None
    curve: str | None = None
    extra: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.timesteps < 0 or self.evaluations < 0 or not self.wall_time_s >= 0:
            raise ValueError(
                f"a training record needs timesteps, evaluations >= 0 and wall_time_s >= 0, got "
                f"{self.timesteps}, {self.evaluations}, {self.wall_time_s}"
            )
        clash = sorted(set(self.extra) & set(RECORD_KEYS))
        if clash:
            raise ValueError(f"extra must not repeat the record's own keys {clash}")

    def to_dict(self) -> dict[str, Any]:
        """The flat JSON mapping (module docstring); ``None`` fields are left out."""
        own = {"method": self.what, "task": self.task, "split": self.split, "seed": self.seed,
               "timesteps": int(self.timesteps), "evaluations": int(self.evaluations),
               "wall_time_s": float(self.wall_time_s), "versions": dict(self.versions),
               "model_sha256": self.model_sha256, "curve": self.curve}  # fmt: skip
        return {**self.extra, **{k: v for k, v in own.items() if v is not None}}

    @classmethod
    def from_dict(cls, data: dict[str, Any], what: str | None = None) -> TrainingRecord:
        """A record from its JSON mapping, also one written before this schema.

        Parameters
        ----------
        data : dict
            The parsed ``.training.json``.
        what : str, optional
            The method, for old records that do not name it (PPO's); a record that names
            another method is refused.

        Raises
        ------
        ValueError
            ``wall_time_s`` or ``timesteps`` is missing, or the record is of another method.
        """
        missing = [k for k in ("wall_time_s", "timesteps") if k not in data]
        if missing:
            raise ValueError(f"not a training record: keys {missing} are missing")
        named = data.get("method")
        if named is not None and what is not None and named != what:
            raise ValueError(f"training record of method {named!r}, not {what!r}")
        name = named if named is not None else what
        if name is None:
            raise ValueError("the training record does not name its method: pass what=")
        seed = data.get("seed", (data.get("train") or {}).get("seed"))
        timesteps = int(data["timesteps"])
        return cls(
            what=str(name), task=data.get("task"), split=str(data.get("split", "train")),
            seed=None if seed is None else int(seed), timesteps=timesteps,
            # an old policy record: one evaluation per env step (its cost as PPO reported it)
            evaluations=int(data.get("evaluations", timesteps)),
            wall_time_s=float(data["wall_time_s"]), versions=dict(data.get("versions") or {}),
            model_sha256=data.get("model_sha256"), curve=data.get("curve"),
            extra={k: v for k, v in data.items() if k not in RECORD_KEYS},
        )  # fmt: skip

    def write(self, path: str | Path) -> Path:
        """Write the record as sorted, indented JSON to ``path``; returns it."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(self.to_dict(), indent=2, sort_keys=True) + "\n")
        return path

    @classmethod
    def read(cls, path: str | Path, what: str | None = None) -> TrainingRecord:
        """The record in the JSON file ``path`` (see :meth:`from_dict`)."""
        try:
            data = json.loads(Path(path).read_text(encoding="utf-8"))
        except json.JSONDecodeError as exc:
            raise ValueError(f"training record {path} is not valid JSON: {exc}") from None
        try:
            return cls.from_dict(data, what)
        except ValueError as exc:
            raise ValueError(f"{path}: {exc}") from None

    def replace(self, **changes: Any) -> TrainingRecord:
        """A copy with ``changes`` (``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)


def checked_sha256(model: str | Path, task: str | None, train_hint: str) -> str | None:
    """The SHA-256 of ``model`` after checking it against its training record.

    Parameters
    ----------
    model : str or Path
        The model file a method config names.
    task : str or None
        The config's task; the record's task must match it when both are known.
    train_hint : str
        The command that (re)trains the model, quoted in the error messages.

    Returns
    -------
    str or None
        The file's SHA-256, or ``None`` when the file does not exist (not trained yet).

    Raises
    ------
    ValueError
        The file's content is not the model its record describes, or the record is for another
        task.
    """
    path = Path(model)
    if not path.is_file():
        return None
    sha = file_sha256(path)
    record = record_path(path)
    if not record.is_file():
        return sha
    try:
        data = json.loads(record.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"training record {record} is not valid JSON: {exc}") from None
    expected = data.get("model_sha256")
    if expected is not None and expected != sha:
        raise ValueError(
            f"model {path} (sha256 {sha[:16]}...) is not the model its training record {record} "
            f"describes (sha256 {str(expected)[:16]}...): restore the file or retrain it with "
            f"`{train_hint}`"
        )
    trained_on = data.get("task")
    if task is not None and trained_on is not None and trained_on != task:
        raise ValueError(
            f"model {path} was trained on task {trained_on!r} (record {record}), but its config "
            f"says task {task!r}"
        )
    return sha
