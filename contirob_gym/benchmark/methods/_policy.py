"""What the stable-baselines3 policy methods (``ppo``, ``sac``) share: loading a trained model,
acting in the protocol's env, the training cost, training one model per seed, ``contirob train``.

A policy method (``kind = "policy"``) is driven by the runner in the env of its protocol
(:data:`ENV_IDS`): the runner makes the env for the trial's target, the agent acts
deterministically, and after every env step the runner evaluates the env's coefficients through
the trial's counted problem, so one env step is one counted evaluation and the budget ends the
episode. Training uses the task's ``train`` split only (:func:`train`, through the one SB3 trainer
:func:`contirob_gym.learned.sb3.train`), one model per training seed, written beside the config.

Loading a model changes no process-wide state; torch's intra-op thread count is set only while
the policy acts (:data:`EVAL_TORCH_THREADS`) or trains (``train.torch_threads``), by
:func:`~contirob_gym.learned.torch_state.torch_threads`, which restores it afterwards.
"""

from __future__ import annotations

import dataclasses
import functools
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar, NoReturn

import numpy as np

from contirob_gym.benchmark.protocol import Feedback, Optimizer
from contirob_gym.learned.records import TrainingRecord, checked_sha256, file_sha256, record_path
from contirob_gym.learned.torch_state import torch_threads

if TYPE_CHECKING:
    from contirob_gym.benchmark.config import MethodEntry

#: The env of each protocol: protocol 1's wide box (``ContinuumFit-v0``); protocol 2's physical
#: box under the id its models were trained in (``ContinuumFit-v1``, an alias of
#: ``ContinuumFitPhysical-v0``, kept so that the published agents run in their frozen env);
#: protocol 3's physical box with the task's sensing (``ContinuumFitPhysical-v1``: its sensed
#: points only, its fixed reading per target, as the protocol-3 trials see it).
ENV_IDS = {1: "ContinuumFit-v0", 2: "ContinuumFit-v1", 3: "ContinuumFitPhysical-v1"}
#: Torch threads while a trial evaluates the policy (one observation per forward pass: more
#: threads only contend between the runner's workers).
EVAL_TORCH_THREADS = 1


@functools.lru_cache(maxsize=8)
def load_policy(algorithm: str, path: str, sha256: str) -> Any:
    """The SB3 ``algorithm`` model at ``path`` (cached per path and hash; refuses a file that
    changed); sets no process-wide state."""
    from contirob_gym.learned.sb3 import algorithm_class

    if file_sha256(Path(path)) != sha256:
        raise ValueError(f"model file {path} changed since the config was loaded")
    cls: Any = algorithm_class(algorithm)
    return cls.load(path, device="cpu")


def env_kwargs_of(settings: Any, task: str, split: str) -> dict:
    """Keywords of ``gymnasium.make(ENV_IDS[protocol], ...)`` for ``task``/``split`` (the task
    as the :class:`~contirob_gym.tasks.Task` of the settings' protocol)."""
    from contirob_gym.tasks import get_task

    t = get_task(task, settings.protocol)
    kw = {"task": t, "split": split, "max_step": settings.max_step, "start": settings.start}
    if t.sensor_noise and settings.protocol < 3:  # protocol 3's env reads the task's reading
        kw["sensor_noise"] = t.sensor_noise
    return kw


class PolicyAgent(Optimizer):
    """A trained SB3 policy; the runner drives it in the env (``kind = "policy"``).

    Subclasses set ``Settings`` (with ``task``, ``protocol``, ``max_step``, ``start``,
    ``deterministic``, ``models`` and ``models_sha256``), ``TrainSettings`` and
    :attr:`algorithm`, and register themselves.
    """

    information = "residual"
    amortised = True
    kind = "policy"
    #: SB3 class name of the trained models (``"PPO"``, ``"SAC"``).
    algorithm: ClassVar[str]
    #: Registry name, as in ``contirob train <name> CONFIG``.
    train_word: ClassVar[str]
    env_id: str

    @classmethod
    def _hint(cls) -> str:
        return f"contirob train {cls.train_word} <this method config>"

    @classmethod
    def resolve_settings(cls, settings: dict, config_dir: Path) -> dict:
        """Make ``models`` absolute and record their hashes (``None`` while untrained), each
        checked against its training record
        (:func:`~contirob_gym.learned.records.checked_sha256`)."""
        out = dict(settings)
        paths = [(config_dir / m).resolve() for m in out["models"]]
        out["models"] = [str(m) for m in paths]
        out["models_sha256"] = [checked_sha256(m, out.get("task"), cls._hint()) for m in paths]
        return out

    @classmethod
    def identity_settings(cls, settings: dict) -> dict:
        """Settings as they enter the trial hash: models by content (SHA-256), not by their
        absolute paths, which differ between checkouts."""
        out = dict(settings)
        if None not in out.get("models_sha256", [None]):
            out.pop("models", None)
        return out

    @classmethod
    def repeats(cls, settings: dict, config_repeats: int) -> int:
        """One trial per trained model (training seed)."""
        return len(settings["models"])

    @classmethod
    def training_cost(cls, settings: dict) -> dict | None:
        """Mean over the trained models of env steps (one evaluation each) and wall seconds,
        from their training records (``None`` while a model is untrained)."""
        paths = settings.get("models") or [settings.get("model")]
        records = []
        for path in paths:
            rpath = record_path(path)
            if not rpath.is_file():
                return None
            records.append(TrainingRecord.read(rpath, what=cls.train_word))
        return {
            "evaluations": round(float(np.mean([r.evaluations for r in records]))),
            "seconds": float(np.mean([r.wall_time_s for r in records])),
            "models": len(records),
        }

    def _model_file(self) -> tuple[str, str | None]:
        s = self.settings
        if not 0 <= self.repeat < len(s.models):
            raise ValueError(f"repeat {self.repeat} has no model (models: {len(s.models)})")
        return s.models[self.repeat], (s.models_sha256 or [None] * len(s.models))[self.repeat]

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        path, sha = self._model_file()
        if sha is None:
            raise FileNotFoundError(
                f"{self.algorithm} model {path} not found: train it with "
                f"`contirob train {self.train_word} <its method config>`"
            )
        self.env_id = ENV_IDS[self.settings.protocol]
        self._model = load_policy(self.algorithm, path, sha)

    def env_kwargs(self, task: str, split: str) -> dict:
        """Keywords of ``gymnasium.make(self.env_id, ...)`` for a trial on ``task``/``split``
        (the task as the :class:`~contirob_gym.tasks.Task` of the model's protocol)."""
        if task != self.settings.task:
            raise ValueError(
                f"{self.algorithm} model {self._model_file()[0]} is trained on task "
                f"{self.settings.task!r}, not {task!r}"
            )
        return env_kwargs_of(self.settings, task, split)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """The policy's action for one observation (computed on :data:`EVAL_TORCH_THREADS`
        torch threads; the caller's thread count is restored before returning)."""
        with torch_threads(EVAL_TORCH_THREADS):
            action, _ = self._model.predict(obs, deterministic=self.settings.deterministic)
        return action

    def ask(self) -> NoReturn:  # a policy is driven in the env, never by ask/tell
        raise TypeError(f"{type(self).__name__} is a policy method: the runner drives it in "
                        f"{self.env_id}")  # fmt: skip

    def tell(self, X: np.ndarray, evaluation: Feedback) -> None:
        raise TypeError(f"{type(self).__name__} is a policy method: the runner drives it in "
                        f"{self.env_id}")  # fmt: skip


def train_one(
    entry: MethodEntry,
    config_path: Path,
    model: str | Path,
    seed: int,
    timesteps: int | None = None,
    progress: bool = True,
) -> dict[str, Path]:
    """Train one model of a policy method entry on its task's ``train`` split with ``seed``
    (the one SB3 trainer, :func:`contirob_gym.learned.sb3.train`); returns the written paths."""
    import gymnasium as gym

    import contirob_gym  # noqa: F401  (registers the envs)
    from contirob_gym.benchmark.protocol import get_method
    from contirob_gym.envs import published_ids
    from contirob_gym.learned import sb3

    info = get_method(entry.method)
    s = info.settings_cls(**entry.settings)
    assert entry.train is not None and info.cls.TrainSettings is not None  # a trained method
    t = info.cls.TrainSettings(**{**entry.train, "seed": int(seed)})
    env_id = ENV_IDS[s.protocol]
    gym.spec(env_id)  # fail early if the env is not registered
    settings = {k: v for k, v in entry.settings.items()
                if k not in ("model_sha256", "models", "models_sha256")}  # fmt: skip
    return sb3.train(
        t, env_id, env_kwargs_of(s, s.task, "train"), model, what=entry.method, task=s.task,
        split="train", timesteps=timesteps, env_context=published_ids, progress=progress,
        extra={"config": str(config_path), "settings": {**settings, "model": str(model)}},
    )  # fmt: skip


def train(
    entry: MethodEntry, config_path: Path, timesteps: int | None = None, progress: bool = True
) -> dict:
    """Train every model of a policy method entry; returns the written paths.

    With ``models`` model ``i`` is trained with seed ``train.seed + i``; a protocol-1 PPO entry
    (one ``model``) trains that one with ``train.seed``.
    """
    assert entry.train is not None  # a trained method's entry always has train settings
    models = entry.settings.get("models")
    seed = int(entry.train.get("seed", 0))
    if not models:
        return train_one(entry, config_path, entry.settings["model"], seed, timesteps, progress)
    out: dict = {}
    for i, model in enumerate(models):
        for kind, path in train_one(entry, config_path, model, seed + i, timesteps,
                                    progress).items():  # fmt: skip
            out[f"{kind} (seed {seed + i})"] = path
    return out


def train_main(argv: list[str], prog: str = "contirob train ppo") -> int:
    """``contirob train ppo|sac CONFIG``: train a policy config's models (one per seed) on its
    task's train split; files are written beside the config."""
    from contirob_gym.benchmark.config import method_config_for_command
    from contirob_gym.commands.benchmark import train_policy_parser

    word = prog.split()[-1]
    args = train_policy_parser(prog).parse_args(argv)
    found = method_config_for_command(args.config, prog, out=args.out)
    if found is None:
        return 2
    path, entry = found
    if entry.method != word:
        print(f"{prog}: {path}: method must be {word!r}, got {entry.method!r}", file=sys.stderr)
        return 2
    for kind, written in train(entry, path, args.timesteps, not args.no_progress).items():
        print(f"{kind}: {written}")
    return 0


def with_models(entry: MethodEntry, models: list[str], train: dict | None = None) -> MethodEntry:
    """``entry`` naming ``models`` instead of its own (and ``train`` if given), unresolved."""
    settings = {**entry.settings, "models": list(models)}
    for key in ("models_sha256", "model_sha256"):
        settings.pop(key, None)
    if "model" in settings:
        settings["model"] = models[0]
    return dataclasses.replace(entry, settings=settings, train=train or entry.train)
