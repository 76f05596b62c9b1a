"""Gymnasium environments of contirob-gym, registered on ``import contirob_gym``.

Every variant is :class:`ContinuumFitEnv` with constructor keywords, registered here and only here
(with :class:`ContinuumFitVectorEnv` as its vector entry point). Every registered keyword is a
plain JSON value, so each spec survives ``EnvSpec.to_json`` / ``EnvSpec.from_json`` and pickling.
Two families of tasks, each with ids of its own (docs/design.md §4):

======================================  ========================================================
id                                      keywords (wide box: ``|c| <= 2 pi``)
======================================  ========================================================
``ContinuumFit-v0``                     protocol-1 ``paper``: one-segment robot, K = 3, wide box
``ContinuumFitSynthetic-v0``            protocol-1 ``synthetic``: model shapes, known coefficients
``ContinuumFitNoisy-v0``                protocol-1 ``paper``, ``sensor_noise=0.01``: noisy sensing
``ContinuumFitSShape-v0``               protocol-1 ``s-shape``: the two-segment robot, K = 5
``ContinuumFitPhysical-v0``             ``task="paper"``: protocol 2's task, its physical box
``ContinuumFitSyntheticPhysical-v0``    ``task="synthetic"``, physical box
``ContinuumFitNoisyPhysical-v0``        ``task="noisy"`` (``sensor_noise=0.01``), physical box
``ContinuumFitSShapePhysical-v0``       ``task="s-shape"``, physical box
``ContinuumFitPhysical-v1``             ``task="paper", sensing="task"``: the task's sensing
``ContinuumFitSyntheticPhysical-v1``    ``task="synthetic", sensing="task"``
``ContinuumFitNoisyPhysical-v1``        ``task="noisy", sensing="task"``: its fixed noisy reading
``ContinuumFitSShapePhysical-v1``       ``task="s-shape", sensing="task"``
======================================  ========================================================

The ``-v0`` ids of the ``ContinuumFit``, ``ContinuumFitSynthetic``, ``ContinuumFitNoisy`` and
``ContinuumFitSShape`` names are benchmark protocol 1's (:data:`PROTOCOL_1_IDS`): their entry
points, :func:`protocol1_env` and :func:`protocol1_vector_env`, read a task name as one of
:data:`~contirob_gym.tasks.TASKS_V1` (the wide box), so they never change in place. The
``...Physical`` ids are protocol 2's tasks (:data:`~contirob_gym.tasks.TASKS`), searched in
the physical box derived from the train split's optima: a different task, not a newer version of
the protocol-1 env, hence names of their own (Gymnasium reads ``Name-v1`` as the successor of
``Name-v0`` and tells every ``gymnasium.make("Name-v0")`` to upgrade).

The ``...Physical-v1`` ids are the next version of the ``...Physical-v0`` envs: the same env
with ``sensing="task"``, so the task's sensing is honoured (only its sensed points observed,
unsensed ones as 0; its fixed reading per target, noise included without ``sensor_noise``; its
protocol's success rule, the leaderboards' ``2 optimum + 1e-9``), while the ``...Physical-v0``
ids keep the legacy sensing (every point observed, ``sensor_noise`` drawn per step, success at
``1.1 optimum + 1e-6``). A genuine upgrade, so by Gymnasium's rule ``gymnasium.make`` of a
``...Physical-v0`` id warns that it is out of date and names ``v1`` (:data:`SUPERSEDED`).

The protocol-2 envs were first published as ``ContinuumFit-v1``, ``ContinuumFitSynthetic-v1``,
``ContinuumFitNoisy-v1`` and ``ContinuumFitSShape-v1``. Those ids keep working as aliases
(:data:`ALIASES`) of the ``...Physical-v0`` ids: each is registered with the spec of its
``...Physical-v0`` id (its id, keywords and step limit, so the env it makes is the same, with
that ``spec.id``, and Gymnasium does not take it for a newer version of the protocol-1 name),
except for its entry points (each an :class:`AliasCreator`), which first warn
``DeprecationWarning`` (:func:`alias_message`: the alias, the id it makes, and the ``-v1`` id to
upgrade to), as ``gymnasium.make`` of the ``...Physical-v0`` id does.

Any of these ids also takes ``target=TargetReading(points, tcp, length)`` (:class:`TargetReading`):
the env then fits that one target, given as data, and loads no dataset for it, knows no optimum
and never terminates by itself (it truncates at the step limit). Benchmark protocol 3 makes its
policy methods' envs so, in isolated workers that hold a target's reading only
(:mod:`contirob_gym.protocols.protocol3.isolation`); without ``target`` every id behaves as
registered.

The tracking envs are :class:`ContinuumTrackEnv` with constructor keywords, registered here too
(with :class:`ContinuumTrackVectorEnv` as their vector entry point, and without a step limit:
an episode ends with its trajectory). They are listed in :data:`TRACK_VARIANTS`, not in
:data:`VARIANTS` (the ContinuumFit family):

==============================  ==========================================================
id                              keywords
==============================  ==========================================================
``ContinuumTrack-v0``           ``evals_per_frame=1``: one evaluation per frame
``ContinuumTrack5-v0``          ``evals_per_frame=5``: five evaluations per frame
==============================  ==========================================================
"""

from __future__ import annotations

import contextlib
import dataclasses
import importlib
import re
import warnings
from collections.abc import Iterator
from typing import TYPE_CHECKING, Any

import gymnasium as gym
from gymnasium.envs.registration import load_env_creator

if TYPE_CHECKING:
    from contirob_gym.envs.continuum_fit import ContinuumFitEnv
    from contirob_gym.envs.continuum_track import ContinuumTrackEnv
    from contirob_gym.envs.reading import TargetReading
    from contirob_gym.envs.track_vector import ContinuumTrackVectorEnv
    from contirob_gym.envs.vector import ContinuumFitVectorEnv
    from contirob_gym.tasks import Task

#: The env classes, imported on first use: registering the ids needs only their entry-point
#: strings, so ``import contirob_gym`` (and every ``contirob ... --help``) stays cheap.
_CLASSES = {
    "ContinuumFitEnv": "contirob_gym.envs.continuum_fit",
    "ContinuumFitVectorEnv": "contirob_gym.envs.vector",
    "ContinuumTrackEnv": "contirob_gym.envs.continuum_track",
    "ContinuumTrackVectorEnv": "contirob_gym.envs.track_vector",
    "TargetReading": "contirob_gym.envs.reading",
}


def __getattr__(name: str) -> Any:
    if name in _CLASSES:
        return getattr(importlib.import_module(_CLASSES[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "ALIASES",
    "ENV_IDS",
    "MAX_EPISODE_STEPS",
    "PROTOCOL_1_IDS",
    "SUPERSEDED",
    "TRACK_ENV_IDS",
    "TRACK_VARIANTS",
    "VARIANTS",
    "AliasCreator",
    "ContinuumFitEnv",
    "ContinuumFitVectorEnv",
    "ContinuumTrackEnv",
    "ContinuumTrackVectorEnv",
    "TargetReading",
    "alias_entry_point",
    "alias_message",
    "protocol1_env",
    "protocol1_vector_env",
    "published_ids",
]

#: The paper's evaluation budget: 20 individuals x 10 generations.
MAX_EPISODE_STEPS = 200
ENTRY_POINT = "contirob_gym.envs.continuum_fit:ContinuumFitEnv"
VECTOR_ENTRY_POINT = "contirob_gym.envs.vector:ContinuumFitVectorEnv"
#: Entry points of the protocol-1 ids: the same classes, task names read in protocol 1.
PROTOCOL_1_ENTRY_POINT = "contirob_gym.envs:protocol1_env"
PROTOCOL_1_VECTOR_ENTRY_POINT = "contirob_gym.envs:protocol1_vector_env"

#: Registered variants: id -> constructor keywords (task names: protocol 1's for
#: :data:`PROTOCOL_1_IDS`, protocol 2's for the others).
VARIANTS: dict[str, dict[str, Any]] = {
    "ContinuumFit-v0": {"task": "paper"},
    "ContinuumFitSynthetic-v0": {"task": "synthetic"},
    "ContinuumFitNoisy-v0": {"task": "paper", "sensor_noise": 0.01},
    "ContinuumFitSShape-v0": {"task": "s-shape"},
    "ContinuumFitPhysical-v0": {"task": "paper"},
    "ContinuumFitSyntheticPhysical-v0": {"task": "synthetic"},
    "ContinuumFitNoisyPhysical-v0": {"task": "noisy", "sensor_noise": 0.01},
    "ContinuumFitSShapePhysical-v0": {"task": "s-shape"},
    "ContinuumFitPhysical-v1": {"task": "paper", "sensing": "task"},
    "ContinuumFitSyntheticPhysical-v1": {"task": "synthetic", "sensing": "task"},
    "ContinuumFitNoisyPhysical-v1": {"task": "noisy", "sensing": "task"},
    "ContinuumFitSShapePhysical-v1": {"task": "s-shape", "sensing": "task"},
}
ENV_IDS = tuple(VARIANTS)
#: The ids of benchmark protocol 1 (the wide box of :data:`~contirob_gym.tasks.TASKS_V1`).
PROTOCOL_1_IDS = (
    "ContinuumFit-v0",
    "ContinuumFitSynthetic-v0",
    "ContinuumFitNoisy-v0",
    "ContinuumFitSShape-v0",
)
#: Superseded ids: id -> the id of its current version. ``gymnasium.make`` of one warns that it
#: is out of date (Gymnasium's own ``DeprecationWarning``, naming the version) and still makes
#: the env it always made.
SUPERSEDED: dict[str, str] = {
    "ContinuumFitPhysical-v0": "ContinuumFitPhysical-v1",
    "ContinuumFitSyntheticPhysical-v0": "ContinuumFitSyntheticPhysical-v1",
    "ContinuumFitNoisyPhysical-v0": "ContinuumFitNoisyPhysical-v1",
    "ContinuumFitSShapePhysical-v0": "ContinuumFitSShapePhysical-v1",
}
#: Published ids kept as aliases: alias -> the id whose env it makes.
ALIASES: dict[str, str] = {
    "ContinuumFit-v1": "ContinuumFitPhysical-v0",
    "ContinuumFitSynthetic-v1": "ContinuumFitSyntheticPhysical-v0",
    "ContinuumFitNoisy-v1": "ContinuumFitNoisyPhysical-v0",
    "ContinuumFitSShape-v1": "ContinuumFitSShapePhysical-v0",
}


def protocol1_task(task: str | Task) -> Task:
    """Protocol 1's task named ``task`` (a :class:`~contirob_gym.tasks.Task` passes through).

    Raises
    ------
    ValueError
        A name that protocol 1 does not have (the message lists the valid ones).
    """
    from contirob_gym.tasks import get_task

    if not isinstance(task, str):
        return task  # a Task, or something ContinuumFitEnv rejects naming its type
    try:
        return get_task(task, protocol=1)
    except ValueError as exc:
        raise ValueError(
            f"{exc}. The protocol-1 ids (ContinuumFit-v0 and its -v0 variants) take protocol 1's "
            "task names; pass task=contirob_gym.tasks.TASKS[name] for a protocol-2 task, or use "
            "the ...Physical-v1 ids"
        ) from None


class _Protocol1Creator:
    """A protocol-1 entry point: the env class (``class_name``, imported on first use) with the
    task name read in protocol 1 (:func:`protocol1_task`)."""

    def __init__(self, class_name: str) -> None:
        self.class_name = class_name

    @property
    def metadata(self) -> dict[str, Any]:
        """The class's ``metadata`` (``gymnasium.make`` reads the render modes from it)."""
        return dict(__getattr__(self.class_name).metadata)

    def __call__(self, task: str | Task = "paper", **kwargs: Any) -> Any:
        return __getattr__(self.class_name)(task=protocol1_task(task), **kwargs)


#: Entry point of the protocol-1 ids: ``ContinuumFitEnv(task=protocol1_task(task), ...)``.
protocol1_env = _Protocol1Creator("ContinuumFitEnv")
#: Vector entry point of the protocol-1 ids: :class:`ContinuumFitVectorEnv` with the task read as
#: by :data:`protocol1_env` (``protocol1_vector_env(num_envs=2, task="paper")``).
protocol1_vector_env = _Protocol1Creator("ContinuumFitVectorEnv")

for _env_id, _kwargs in VARIANTS.items():
    if _env_id not in gym.registry:
        _v1 = _env_id in PROTOCOL_1_IDS
        gym.register(
            id=_env_id,
            entry_point=PROTOCOL_1_ENTRY_POINT if _v1 else ENTRY_POINT,
            vector_entry_point=PROTOCOL_1_VECTOR_ENTRY_POINT if _v1 else VECTOR_ENTRY_POINT,
            max_episode_steps=MAX_EPISODE_STEPS,
            kwargs=dict(_kwargs),
        )


def alias_message(alias: str) -> str:
    """The ``DeprecationWarning`` of ``gymnasium.make(alias)``, ``alias`` one of :data:`ALIASES`:
    it names the id whose env the alias makes and that id's current version."""
    env_id = ALIASES[alias]
    return (
        f"{alias} is an alias of {env_id}, which is out of date: consider upgrading to "
        f"{SUPERSEDED[env_id]} (the same env with sensing='task': the task's sensed points, its "
        f"fixed reading per target and its protocol's success rule). {alias} still makes the "
        f"env it always made."
    )


@contextlib.contextmanager
def published_ids() -> Iterator[None]:
    """Make the published ``-v1`` aliases (:data:`ALIASES`) without their deprecation warning.

    For code that reproduces published results in them (the protocol-2 PPO trials and their
    training): those runs use the frozen env on purpose, so advice to upgrade would mislead.
    Every other warning still shows.
    """
    with warnings.catch_warnings():
        for alias in ALIASES:
            warnings.filterwarnings(
                "ignore", message=re.escape(f"{alias} is an alias"), category=DeprecationWarning
            )
        yield


class AliasCreator:
    """Entry point of an alias (:data:`ALIASES`): warns :func:`alias_message`, then makes the env
    with ``entry_point``, the (vector) entry point of the id the alias names.

    Gymnasium compares versions by the requested id's name (``ContinuumFit`` for
    ``ContinuumFit-v1``), so its own "out of date" warning never reaches an alias; this one
    does. The warning is attributed to ``gymnasium.make``, so Gymnasium's filter shows it once.
    """

    def __init__(self, alias: str, entry_point: str) -> None:
        self.alias = alias
        self.entry_point = entry_point

    @property
    def metadata(self) -> dict[str, Any]:
        """The target creator's ``metadata`` (``gymnasium.make`` reads the render modes from
        it), loaded on first use."""
        return dict(load_env_creator(self.entry_point).metadata)  # type: ignore[union-attr]

    def __call__(self, **kwargs: Any) -> Any:
        warnings.warn(alias_message(self.alias), DeprecationWarning, stacklevel=2)
        return load_env_creator(self.entry_point)(**kwargs)


def alias_entry_point(alias: str, vector: bool = False) -> str:
    """The registered (``vector``: vector) entry point of ``alias``, an :class:`AliasCreator`."""
    name = "alias_" + alias.replace("-", "_") + ("_vector" if vector else "")
    return f"{__name__}:{name}"


for _alias, _env_id in ALIASES.items():
    # the alias's own spec: the spec of _env_id (its id, name, version and keywords, so the env
    # reports spec.id == _env_id and Gymnasium does not take the alias for a version of the
    # protocol-1 name) with entry points that warn first
    _spec = gym.registry[_env_id]
    for _vector, _entry in ((False, _spec.entry_point), (True, _spec.vector_entry_point)):
        assert isinstance(_entry, str)
        globals()[alias_entry_point(_alias, _vector).partition(":")[2]] = AliasCreator(
            _alias, _entry
        )
    gym.registry.setdefault(
        _alias,
        dataclasses.replace(
            _spec,
            entry_point=alias_entry_point(_alias),
            vector_entry_point=alias_entry_point(_alias, vector=True),
            kwargs=dict(_spec.kwargs),
        ),
    )

TRACK_ENTRY_POINT = "contirob_gym.envs.continuum_track:ContinuumTrackEnv"
TRACK_VECTOR_ENTRY_POINT = "contirob_gym.envs.track_vector:ContinuumTrackVectorEnv"

#: Registered tracking variants: id -> constructor keywords.
TRACK_VARIANTS: dict[str, dict[str, Any]] = {
    "ContinuumTrack-v0": {"evals_per_frame": 1},
    "ContinuumTrack5-v0": {"evals_per_frame": 5},
}
TRACK_ENV_IDS = tuple(TRACK_VARIANTS)

for _env_id, _kwargs in TRACK_VARIANTS.items():
    if _env_id not in gym.registry:
        gym.register(
            id=_env_id,
            entry_point=TRACK_ENTRY_POINT,
            vector_entry_point=TRACK_VECTOR_ENTRY_POINT,
            max_episode_steps=None,
            kwargs=dict(_kwargs),
        )
