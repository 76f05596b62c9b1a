"""PPO (Schulman et al., arXiv:1707.06347) from stable-baselines3, acting in ``ContinuumFit-v0``.

Training (``contirob train ppo configs/methods/ppo.yaml``) uses the task's ``train`` split only and
writes beside the config: the model (``settings.model``), the training curve
(``<model stem>.training.csv``) and the training cost (``<model stem>.training.json``), reported
separately from the benchmark (DESIGN.md section 5).

Evaluation is a trial of the shared runner (:func:`contirob_gym.benchmark.runner.run_trial`): the
runner makes the env for the trial's target, the agent acts deterministically, and after every env
step the runner evaluates the env's coefficients through the trial's counted problem, so one env
step is one counted evaluation and the budget ends the episode.

Loading a model changes no process-wide state. Torch's intra-op thread count is set only while
the policy is measured or trained, by :func:`torch_threads`, which restores it afterwards: one
thread for each action of an evaluation trial (one observation at a time: more threads only
contend between the runner's workers), ``train.torch_threads`` while training.
"""

from __future__ import annotations

import contextlib
import csv
import functools
import hashlib
import json
import time
from collections.abc import Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from contirob_gym.benchmark.protocol import Optimizer, register

ENV_ID = "ContinuumFit-v0"
#: Torch threads while a trial evaluates the policy (one observation per forward pass).
EVAL_TORCH_THREADS = 1


@contextlib.contextmanager
def torch_threads(n: int) -> Iterator[None]:
    """Run the block with ``torch.set_num_threads(n)``, restoring the previous count after it
    (also when it raises)."""
    import torch

    if isinstance(n, bool) or int(n) < 1:
        raise ValueError(f"torch threads must be a positive integer, got {n!r}")
    previous = torch.get_num_threads()
    torch.set_num_threads(int(n))
    try:
        yield
    finally:
        torch.set_num_threads(previous)


def file_sha256(path: Path) -> str:
    """SHA-256 of a file's bytes."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


@dataclass(frozen=True)
class PPOSettings:
    """Evaluation settings of the PPO agent.

    Attributes
    ----------
    model : str
        Model file, relative to the method config's folder (absolute once loaded).
    task : str
        Task the agent is trained on and may be evaluated on (``ContinuumFit-v0``'s ``task``).
    max_step : float
        Env keyword: coefficient change of a full action.
    start : str
        Env keyword: start coefficients (``"zeros"`` or ``"random"``).
    deterministic : bool
        Act with the policy's mean action.
    model_sha256 : str or None
        Filled on load from the model file (part of the trials' config hash).
    """

    model: str = "ppo.model.zip"
    task: str = "paper"
    max_step: float = 0.2
    start: str = "zeros"
    deterministic: bool = True
    model_sha256: str | None = None


@dataclass(frozen=True)
class PPOTrainSettings:
    """Training settings (SB3 ``PPO`` keywords plus the run's size and seed)."""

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


@functools.lru_cache(maxsize=4)
def _load_model(path: str, sha256: str):
    """The model at ``path`` (cached per path and hash); sets no process-wide state."""
    from stable_baselines3 import PPO

    if file_sha256(Path(path)) != sha256:
        raise ValueError(f"model file {path} changed since the config was loaded")
    return PPO.load(path, device="cpu")


@register("ppo", "stable-baselines3 PPO trained on the train split, deterministic")
class PPOAgent(Optimizer):
    """A trained PPO policy; the runner drives it in the env (``kind = "policy"``)."""

    Settings = PPOSettings
    information = "residual"
    TrainSettings = PPOTrainSettings
    kind = "policy"
    env_id = ENV_ID

    @staticmethod
    def resolve_settings(settings: dict, config_dir: Path) -> dict:
        """Make ``model`` absolute and record its hash (``None`` while untrained)."""
        out = dict(settings)
        path = (config_dir / out.get("model", PPOSettings.model)).resolve()
        out["model"] = str(path)
        out["model_sha256"] = file_sha256(path) if path.exists() else None
        return out

    @staticmethod
    def identity_settings(settings: dict) -> dict:
        """Settings as they enter the trial hash: the model by content, not by its path.

        The resolved ``model`` path is absolute and differs between checkouts; its SHA-256 names
        the same model everywhere.
        """
        out = dict(settings)
        if out.get("model_sha256") is not None:
            out.pop("model", None)
        return out

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        s = self.settings
        if s.model_sha256 is None:
            raise FileNotFoundError(
                f"PPO model {s.model} not found: train it with "
                f"`contirob train ppo <its method config>`"
            )
        self._model = _load_model(s.model, s.model_sha256)

    def env_kwargs(self, task: str, split: str) -> dict:
        """Keywords of ``gymnasium.make(ENV_ID, ...)`` for a trial on ``task``/``split``."""
        if task != self.settings.task:
            raise ValueError(
                f"PPO model {self.settings.model} is trained on task {self.settings.task!r}, "
                f"not {task!r}"
            )
        return {"task": task, "split": split, "max_step": self.settings.max_step,
                "start": self.settings.start}  # fmt: skip

    def act(self, obs: np.ndarray) -> np.ndarray:
        """The policy's action for one observation (computed on :data:`EVAL_TORCH_THREADS`
        torch threads; the caller's thread count is restored before returning)."""
        with torch_threads(EVAL_TORCH_THREADS):
            action, _ = self._model.predict(obs, deterministic=self.settings.deterministic)
        return action

    def ask(self):  # a policy is driven in the env, never by ask/tell
        raise TypeError("PPOAgent is a policy method: the runner drives it in ContinuumFit-v0")

    def tell(self, X, evaluation) -> None:
        raise TypeError("PPOAgent is a policy method: the runner drives it in ContinuumFit-v0")


def train(entry, config_path: Path, timesteps: int | None = None, progress: bool = True) -> dict:
    """Train PPO on the train split of ``entry.settings["task"]``; returns the written paths.

    Torch runs with ``train.torch_threads`` threads meanwhile (the caller's count is restored).
    """
    with torch_threads(PPOTrainSettings(**entry.train).torch_threads):
        return _train(entry, config_path, timesteps, progress)


def _train(entry, config_path: Path, timesteps: int | None, progress: bool) -> dict:
    import gymnasium as gym
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env

    import contirob_gym  # noqa: F401  (registers the envs)
    from contirob_gym.benchmark.run import package_versions

    s = PPOSettings(**entry.settings)
    t = PPOTrainSettings(**entry.train)
    total = int(timesteps or t.total_timesteps)
    model_path = Path(s.model)
    curve_path = model_path.with_name(model_path.name.removesuffix(".zip") + ".training.csv")
    cost_path = curve_path.with_suffix("").with_suffix(".training.json")
    env_kwargs = {"task": s.task, "split": "train", "max_step": s.max_step, "start": s.start}
    gym.spec(ENV_ID)  # fail early if the env is not registered
    venv = make_vec_env(ENV_ID, n_envs=t.n_envs, seed=t.seed, env_kwargs=env_kwargs)
    model = PPO(
        "MlpPolicy", venv, learning_rate=t.learning_rate, n_steps=t.n_steps,
        batch_size=t.batch_size, n_epochs=t.n_epochs, gamma=t.gamma, gae_lambda=t.gae_lambda,
        clip_range=t.clip_range, ent_coef=t.ent_coef, seed=t.seed, device="cpu",
        policy_kwargs={"net_arch": list(t.net_arch)}, verbose=0,
    )  # fmt: skip
    rows: list[dict] = []
    start = time.perf_counter()

    class Curve(BaseCallback):
        """Per rollout: timesteps, episodes, mean return and median best fitness of recent ones."""

        def __init__(self) -> None:
            super().__init__()
            self.best: list[float] = []

        def _on_step(self) -> bool:
            for done, info in zip(self.locals["dones"], self.locals["infos"], strict=True):
                if done:
                    self.best.append(float(info["best_fitness"]))
            return True

        def _on_rollout_end(self) -> None:
            eps = list(self.model.ep_info_buffer)
            rows.append({
                "timesteps": self.num_timesteps, "episodes": len(self.best),
                "mean_return": float(np.mean([e["r"] for e in eps])) if eps else float("nan"),
                "median_best_fitness": float(np.median(self.best[-100:])) if self.best
                else float("nan"),
                "wall_time": time.perf_counter() - start,
            })  # fmt: skip

    model.learn(total_timesteps=total, callback=Curve(), progress_bar=progress)
    wall = time.perf_counter() - start
    model_path.parent.mkdir(parents=True, exist_ok=True)
    model.save(model_path)
    with curve_path.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]) if rows else ["timesteps"])
        writer.writeheader()
        writer.writerows(rows)
    cost = {
        "wall_time_s": wall, "timesteps": int(model.num_timesteps), "task": s.task,
        "split": "train", "config": str(config_path), "settings": {**entry.settings},
        "train": {**asdict(t), "total_timesteps": total}, "device": "cpu",
        "torch_threads": t.torch_threads, "versions": package_versions(),
        "model_sha256": file_sha256(model_path),
    }  # fmt: skip
    cost["settings"].pop("model_sha256", None)
    cost_path.write_text(json.dumps(cost, indent=2, sort_keys=True) + "\n")
    venv.close()
    return {"model": model_path, "training curve": curve_path, "training cost": cost_path}
