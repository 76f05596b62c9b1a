"""One stable-baselines3 trainer for every RL policy (PPO, SAC) of the benchmark and tracking.

:func:`train` trains an SB3 algorithm class, named by its settings dataclass
(:class:`PPOTrainSettings`: PPO, Schulman et al., arXiv:1707.06347; :class:`SACTrainSettings`:
SAC, Haarnoja et al., arXiv:1801.01290), with ``MlpPolicy`` on ``n_envs`` copies of a registered
Gymnasium env (``make_vec_env``), and writes three files:

- the model (``<stem>.zip``, SB3's ``save``);
- the training curve (``<stem>.training.csv``): one row every ``curve_every`` env steps (PPO:
  one rollout, ``n_steps x n_envs``), with ``timesteps``, ``episodes`` (finished so far),
  ``mean_return`` (SB3's window of the last 100 episodes), ``median_<metric>`` (the median of an
  ``info`` value over a recent window: by default ``best_fitness`` at each episode's end, last
  100 episodes) and ``wall_time`` (seconds since training began);
- the training record (``<stem>.training.json``, a
  :class:`~contirob_gym.learned.records.TrainingRecord`: steps, evaluations = env steps, wall
  time, versions, the model's SHA-256, the curve's file name, the settings).

Seeds: the settings' ``seed`` goes to SB3 (``seed=``: SB3 seeds Python's, numpy's and torch's
global generators once, as it always does, and the action space) and to ``make_vec_env`` (env
``i`` reset with ``seed + i``); the trainer sets no other global state. Torch runs with
``torch_threads`` intra-op threads during training only
(:func:`~contirob_gym.learned.torch_state.torch_threads`, restored afterwards). With one thread
on CPU, two trainings with the same settings give the same policy parameters.
"""

from __future__ import annotations

import contextlib
import csv
import time
from collections.abc import Callable
from contextlib import AbstractContextManager
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from contirob_gym.learned.records import TrainingRecord, curve_path, file_sha256, record_path
from contirob_gym.learned.torch_state import torch_threads

#: The SB3 algorithm classes the trainer knows (name -> ``stable_baselines3`` attribute).
ALGORITHMS = ("PPO", "SAC")


def _check_positive(obj: object, names: tuple[str, ...]) -> None:
    for name in names:
        value = getattr(obj, name)
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"{name} must be an integer >= 1, got {value!r}")


@dataclass(frozen=True)
class PPOTrainSettings:
    """PPO's training settings (SB3 ``PPO`` keywords plus the run's size and seed).

    Attributes
    ----------
    total_timesteps : int
        Env steps of training (SB3 rounds up to whole rollouts of ``n_steps x n_envs``).
    n_envs : int
        Parallel envs of the rollouts.
    seed : int
        Seed of the policy's initialisation and of the envs' resets (module docstring).
    learning_rate, n_steps, batch_size, n_epochs, gamma, gae_lambda, clip_range, ent_coef
        SB3 ``PPO`` keywords.
    net_arch : list of int
        Hidden widths of the policy and value MLPs.
    torch_threads : int
        Torch intra-op threads while training.
    """

    algorithm: ClassVar[str] = "PPO"

    total_timesteps: int = 1_000_000
    n_envs: int = 8
    seed: int = 0
    learning_rate: float = 3e-4
    n_steps: int = 256
    batch_size: int = 256
    n_epochs: int = 10
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.0
    net_arch: list[int] = field(default_factory=lambda: [64, 64])
    torch_threads: int = 1

    def __post_init__(self) -> None:
        for name in ("total_timesteps", "n_envs", "n_steps", "batch_size", "n_epochs"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")

    def algorithm_kwargs(self) -> dict[str, Any]:
        """The SB3 ``PPO`` keywords (besides policy, env, seed, device, policy_kwargs)."""
        return {"learning_rate": self.learning_rate, "n_steps": self.n_steps,
                "batch_size": self.batch_size, "n_epochs": self.n_epochs, "gamma": self.gamma,
                "gae_lambda": self.gae_lambda, "clip_range": self.clip_range,
                "ent_coef": self.ent_coef}  # fmt: skip

    def curve_every(self) -> int:
        """Env steps between two curve rows: one rollout."""
        return self.n_steps * self.n_envs


@dataclass(frozen=True)
class SACTrainSettings:
    """SAC's training settings (SB3 ``SAC`` keywords plus the run's size and seed).

    The defaults are SB3's own for ``SAC`` (learning rate 3e-4, batch 256, ``tau`` 0.005,
    ``gamma`` 0.99, one gradient step per env step, entropy coefficient learned from 1.0,
    ``net_arch`` [256, 256]), which rl-baselines3-zoo keeps for its continuous-control envs
    (Pendulum, MuJoCo), except ``learning_starts``: the zoo's MuJoCo entries start learning
    after 10,000 random steps out of 1 M (1 %); here SB3's default of 100 steps. The replay
    buffer is SB3's 1 M transitions, capped at ``total_timesteps`` (nothing is ever evicted).

    Attributes
    ----------
    total_timesteps : int
        Env steps of training.
    n_envs : int
        Parallel envs (SB3 collects ``n_envs`` transitions per step).
    seed : int
        Seed of the policy's initialisation, exploration and the envs' resets.
    learning_rate, buffer_size, learning_starts, batch_size, tau, gamma, train_freq,
    gradient_steps, ent_coef
        SB3 ``SAC`` keywords (``ent_coef``: a float, or ``"auto"`` / ``"auto_<init>"``).
    net_arch : list of int
        Hidden widths of the actor and critic MLPs.
    torch_threads : int
        Torch intra-op threads while training.
    curve_every : int
        Env steps between two curve rows.
    """

    algorithm: ClassVar[str] = "SAC"

    total_timesteps: int = 50_000
    n_envs: int = 1
    seed: int = 0
    learning_rate: float = 3e-4
    buffer_size: int = 1_000_000
    learning_starts: int = 100
    batch_size: int = 256
    tau: float = 0.005
    gamma: float = 0.99
    train_freq: int = 1
    gradient_steps: int = 1
    ent_coef: str | float = "auto"
    net_arch: list[int] = field(default_factory=lambda: [256, 256])
    torch_threads: int = 1
    curve_every: int = 1000

    def __post_init__(self) -> None:
        _check_positive(self, ("total_timesteps", "n_envs", "buffer_size", "batch_size",
                               "train_freq", "gradient_steps", "torch_threads",
                               "curve_every"))  # fmt: skip
        if self.learning_starts < 0:
            raise ValueError(f"learning_starts must be >= 0, got {self.learning_starts}")
        if not 0 < self.tau <= 1 or not 0 < self.gamma <= 1 or not self.learning_rate > 0:
            raise ValueError(f"need 0 < tau <= 1, 0 < gamma <= 1 and learning_rate > 0, got "
                             f"{self.tau}, {self.gamma}, {self.learning_rate}")  # fmt: skip
        if isinstance(self.ent_coef, str) and not self.ent_coef.startswith("auto"):
            raise ValueError(f"ent_coef must be a float or 'auto[_<init>]', got {self.ent_coef!r}")

    def algorithm_kwargs(self) -> dict[str, Any]:
        """The SB3 ``SAC`` keywords (besides policy, env, seed, device, policy_kwargs)."""
        return {"learning_rate": self.learning_rate,
                "buffer_size": min(self.buffer_size, self.total_timesteps),
                "learning_starts": self.learning_starts, "batch_size": self.batch_size,
                "tau": self.tau, "gamma": self.gamma, "train_freq": self.train_freq,
                "gradient_steps": self.gradient_steps, "ent_coef": self.ent_coef}  # fmt: skip


TrainSettings = PPOTrainSettings | SACTrainSettings


@dataclass(frozen=True)
class CurveMetric:
    """The ``info`` value the training curve reports the median of.

    Attributes
    ----------
    key : str
        ``info`` key (column ``median_<key>``).
    at : str
        ``"episode"``: read at each episode's end; ``"step"``: at every env step.
    window : int
        Median over the last ``window`` values read.
    """

    key: str = "best_fitness"
    at: str = "episode"
    window: int = 100

    def __post_init__(self) -> None:
        if self.at not in ("episode", "step"):
            raise ValueError(f"at must be 'episode' or 'step', got {self.at!r}")
        if self.window < 1:
            raise ValueError(f"window must be >= 1, got {self.window}")


def algorithm_class(name: str) -> type:
    """The ``stable_baselines3`` class ``name`` (one of :data:`ALGORITHMS`)."""
    if name not in ALGORITHMS:
        raise ValueError(f"unknown SB3 algorithm {name!r}; known: {list(ALGORITHMS)}")
    import stable_baselines3

    return getattr(stable_baselines3, name)


def _curve_callback(every: int, metric: CurveMetric, rows: list[dict], start: float) -> Any:
    """The SB3 callback appending a curve row every ``every`` env steps (module docstring)."""
    from stable_baselines3.common.callbacks import BaseCallback

    class Curve(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.values: list[float] = []
            self.episodes = 0
            self.next_row = every

        def _row(self) -> None:
            assert self.model.ep_info_buffer is not None  # set up by learn()
            eps = list(self.model.ep_info_buffer)
            recent = self.values[-metric.window :]
            rows.append({
                "timesteps": self.num_timesteps, "episodes": self.episodes,
                "mean_return": float(np.mean([e["r"] for e in eps])) if eps else float("nan"),
                f"median_{metric.key}": float(np.median(recent)) if recent else float("nan"),
                "wall_time": time.perf_counter() - start,
            })  # fmt: skip

        def _on_step(self) -> bool:
            for done, info in zip(self.locals["dones"], self.locals["infos"], strict=True):
                self.episodes += int(done)
                if metric.at == "step" or done:
                    self.values.append(float(info[metric.key]))
            if self.num_timesteps >= self.next_row:
                self._row()
                while self.next_row <= self.num_timesteps:
                    self.next_row += every
            return True

        def _on_training_end(self) -> None:
            if not rows or rows[-1]["timesteps"] != self.num_timesteps:
                self._row()

    return Curve()


def build_model(
    settings: TrainSettings,
    env_id: str,
    env_kwargs: dict,
    env_context: Callable[[], AbstractContextManager] | None = None,
) -> Any:
    """The untrained SB3 model of ``settings`` on ``n_envs`` seeded copies of ``env_id``.

    ``env_context`` (e.g. :func:`contirob_gym.envs.published_ids`) is entered while the envs are
    made. The caller owns the model's env (``model.get_env().close()``).
    """
    from stable_baselines3.common.env_util import make_vec_env

    context = env_context() if env_context is not None else contextlib.nullcontext()
    with context:
        venv = make_vec_env(env_id, n_envs=settings.n_envs, seed=settings.seed,
                            env_kwargs=env_kwargs)  # fmt: skip
    cls = algorithm_class(settings.algorithm)
    return cls(
        "MlpPolicy", venv, **settings.algorithm_kwargs(), seed=settings.seed, device="cpu",
        policy_kwargs={"net_arch": list(settings.net_arch)}, verbose=0,
    )  # fmt: skip


def train(
    settings: TrainSettings,
    env_id: str,
    env_kwargs: dict,
    model_path: str | Path,
    *,
    what: str,
    task: str | None,
    split: str = "train",
    timesteps: int | None = None,
    metric: CurveMetric | None = None,
    env_context: Callable[[], AbstractContextManager] | None = None,
    extra: dict | None = None,
    progress: bool = True,
) -> dict[str, Path]:
    """Train ``settings.algorithm`` in ``env_id`` and write model, curve and record.

    Parameters
    ----------
    settings : PPOTrainSettings or SACTrainSettings
        The algorithm's keywords, the run's size, seed and torch threads.
    env_id : str
        Registered Gymnasium id of the training env.
    env_kwargs : dict
        Its keywords (e.g. ``task``, ``split="train"``, ``max_step``).
    model_path : str or Path
        The model file to write (``.zip``); curve and record are written beside it
        (:func:`~contirob_gym.learned.records.curve_path`, ``record_path``).
    what : str
        The record's method name (``"ppo"``, ``"sac"``, ``"ppo-track"``).
    task : str or None
        The record's task.
    split : str
        The record's split (what ``env_kwargs`` trains on).
    timesteps : int, optional
        Override ``settings.total_timesteps`` (smoke tests, tuning proxies).
    metric : CurveMetric, optional
        The curve's median column (default: ``best_fitness`` at episode ends, last 100).
    env_context : callable, optional
        Context entered while the envs are made (:func:`build_model`).
    extra : dict, optional
        More fields of the record (config, settings, ...).
    progress : bool
        Show SB3's progress bar.

    Returns
    -------
    dict
        ``{"model": path, "training curve": path, "training cost": path}``.
    """
    from contirob_gym._machine import package_versions

    total = int(timesteps or settings.total_timesteps)
    if total < 1:
        raise ValueError(f"timesteps must be >= 1, got {total}")
    metric = CurveMetric() if metric is None else metric
    model_path = Path(model_path)
    if model_path.suffix != ".zip":
        raise ValueError(f"an SB3 model file ends in .zip, got {model_path}")
    curve, record = curve_path(model_path), record_path(model_path)
    every = settings.curve_every() if callable(settings.curve_every) else settings.curve_every
    rows: list[dict] = []
    with torch_threads(settings.torch_threads):
        model = build_model(settings, env_id, env_kwargs, env_context)
        start = time.perf_counter()
        try:
            callback = _curve_callback(int(every), metric, rows, start)
            model.learn(total_timesteps=total, callback=callback, progress_bar=progress)
            wall = time.perf_counter() - start
        finally:
            model.get_env().close()
    model_path.parent.mkdir(parents=True, exist_ok=True)
    model.save(model_path)
    with curve.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]) if rows else ["timesteps"])
        writer.writeheader()
        writer.writerows(rows)
    steps = int(model.num_timesteps)
    TrainingRecord(
        what=what, task=task, split=split, seed=int(settings.seed), timesteps=steps,
        evaluations=steps, wall_time_s=wall, versions=package_versions(),
        model_sha256=file_sha256(model_path), curve=curve.name,
        extra={"algorithm": settings.algorithm, "env": env_id,
               "train": {**asdict(settings), "total_timesteps": total}, "device": "cpu",
               "torch_threads": settings.torch_threads, **(extra or {})},
    ).write(record)  # fmt: skip
    return {"model": model_path, "training curve": curve, "training cost": record}
