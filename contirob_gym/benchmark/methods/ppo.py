"""PPO (Schulman et al., arXiv:1707.06347) from stable-baselines3, acting in a ContinuumFit env.

The env is the protocol's (:data:`ENV_IDS`): ``ContinuumFit-v0`` for protocol 1, and for
protocol 2 ``ContinuumFit-v1``, the id its models were trained in (now an alias of
``ContinuumFitPhysical-v0``, kept so that the published agents run in their frozen env).

Training (``contirob train ppo configs/methods/ppo.yaml``) uses the task's ``train`` split only and
writes beside the config: the model (``settings.model``), the training curve
(``<model stem>.training.csv``) and the training cost (``<model stem>.training.json``), reported
separately from the benchmark (docs/design.md §5).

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
import dataclasses
import functools
import json
import time
from collections.abc import Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, NoReturn

import numpy as np

from contirob_gym.benchmark.methods._models import checked_sha256, file_sha256, record_path
from contirob_gym.benchmark.protocol import Feedback, Optimizer, register

if TYPE_CHECKING:
    import optuna
    from stable_baselines3 import PPO

    from contirob_gym.benchmark.config import MethodEntry

ENV_ID = "ContinuumFit-v0"
#: The env of each protocol: protocol 1's wide box (``-v0``), protocol 2's physical box (``-v1``);
#: the trial's task is passed as the :class:`~contirob_gym.tasks.Task` of the protocol.
ENV_IDS = {1: "ContinuumFit-v0", 2: "ContinuumFit-v1"}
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
    protocol : int
        Benchmark protocol of ``task`` (1: the ``-v0`` env's wide box; 2: the physical box).
    models : list of str or None
        Models of independent training seeds (relative to the config's folder): repeat ``r`` of
        a trial acts with ``models[r]``, so a target's trials differ by training seed, never
        copies (docs/design.md §5). ``None``: the one ``model`` (protocol 1).
    models_sha256 : list of str or None
        Filled on load, one hash per model (``None`` for a model not trained yet).
    """

    model: str = "ppo.model.zip"
    task: str = "paper"
    max_step: float = 0.2
    start: str = "zeros"
    deterministic: bool = True
    model_sha256: str | None = None
    protocol: int = 1
    models: list[str] | None = None
    models_sha256: list | None = None

    def __post_init__(self) -> None:
        if self.protocol not in (1, 2):
            raise ValueError(f"protocol must be 1 or 2, got {self.protocol!r}")
        if self.models is not None and not self.models:
            raise ValueError("models must be a non-empty list or null")
        if self.protocol == 2 and self.models is None:
            raise ValueError(
                "protocol 2 needs models: one per independent training seed (at least 3)"
            )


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
def _load_model(path: str, sha256: str) -> PPO:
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
    amortised = True
    TrainSettings = PPOTrainSettings
    kind = "policy"
    env_id = ENV_ID

    @classmethod
    def resolve_settings(cls, settings: dict, config_dir: Path) -> dict:
        """Make ``model`` (and ``models``) absolute and record their hashes (``None`` while
        untrained), each checked against its training record
        (:func:`~contirob_gym.benchmark.methods._models.checked_sha256`)."""
        out = dict(settings)
        task, hint = out.get("task"), "contirob train ppo <this method config>"
        path = (config_dir / out.get("model", PPOSettings.model)).resolve()
        out["model"] = str(path)
        out["model_sha256"] = checked_sha256(path, task, hint)
        if out.get("models") is not None:
            paths = [(config_dir / m).resolve() for m in out["models"]]
            out["models"] = [str(m) for m in paths]
            out["models_sha256"] = [checked_sha256(m, task, hint) for m in paths]
        return out

    @classmethod
    def identity_settings(cls, settings: dict) -> dict:
        """Settings as they enter the trial hash: models by content, not by their paths.

        The resolved paths are absolute and differ between checkouts; the SHA-256 names the same
        model everywhere. Protocol-2 fields at their protocol-1 defaults are left out, so
        protocol 1's hashes are those of its published raw results.
        """
        out = dict(settings)
        if out.get("model_sha256") is not None:
            out.pop("model", None)
        if out.get("models") is None:
            out.pop("models", None)
            out.pop("models_sha256", None)
        else:
            out.pop("model", None)
            out.pop("model_sha256", None)
            if None not in out.get("models_sha256", [None]):
                out.pop("models", None)
        if out.get("protocol", 1) == 1:
            out.pop("protocol", None)
        return out

    @classmethod
    def repeats(cls, settings: dict, config_repeats: int) -> int:
        """One trial per trained model (training seed) when ``models`` is given."""
        models = settings.get("models")
        return len(models) if models else int(config_repeats)

    @classmethod
    def training_cost(cls, settings: dict) -> dict | None:
        """Mean over the trained models of env steps (one evaluation each) and wall seconds."""
        paths = settings.get("models") or [settings.get("model", PPOSettings.model)]
        costs = []
        for path in paths:
            cost_path = record_path(path)
            if not cost_path.is_file():
                return None
            data = json.loads(cost_path.read_text())
            costs.append((int(data["timesteps"]), float(data["wall_time_s"])))
        return {
            "evaluations": round(float(np.mean([c[0] for c in costs]))),
            "seconds": float(np.mean([c[1] for c in costs])),
            "models": len(costs),
        }

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        s = self.settings
        if s.models is not None:
            if not 0 <= self.repeat < len(s.models):
                raise ValueError(f"repeat {self.repeat} has no model (models: {len(s.models)})")
            path, sha = (
                s.models[self.repeat],
                (s.models_sha256 or [None] * len(s.models))[self.repeat],
            )
        else:
            path, sha = s.model, s.model_sha256
        if sha is None:
            raise FileNotFoundError(
                f"PPO model {path} not found: train it with "
                "`contirob train ppo <its method config>`"
            )
        self.env_id = ENV_IDS[s.protocol]
        self._model = _load_model(path, sha)

    def env_kwargs(self, task: str, split: str) -> dict:
        """Keywords of ``gymnasium.make(self.env_id, ...)`` for a trial on ``task``/``split``
        (the task as the :class:`~contirob_gym.tasks.Task` of the model's protocol)."""
        from contirob_gym.tasks import get_task

        if task != self.settings.task:
            raise ValueError(
                f"PPO model {self.settings.model} is trained on task {self.settings.task!r}, "
                f"not {task!r}"
            )
        t = get_task(task, self.settings.protocol)
        kw = {"task": t, "split": split, "max_step": self.settings.max_step,
              "start": self.settings.start}  # fmt: skip
        if t.sensor_noise:
            kw["sensor_noise"] = t.sensor_noise
        return kw

    def act(self, obs: np.ndarray) -> np.ndarray:
        """The policy's action for one observation (computed on :data:`EVAL_TORCH_THREADS`
        torch threads; the caller's thread count is restored before returning)."""
        with torch_threads(EVAL_TORCH_THREADS):
            action, _ = self._model.predict(obs, deterministic=self.settings.deterministic)
        return action

    def ask(self) -> NoReturn:  # a policy is driven in the env, never by ask/tell
        raise TypeError(f"PPOAgent is a policy method: the runner drives it in {self.env_id}")

    def tell(self, X: np.ndarray, evaluation: Feedback) -> None:
        raise TypeError(f"PPOAgent is a policy method: the runner drives it in {self.env_id}")


def train(
    entry: MethodEntry, config_path: Path, timesteps: int | None = None, progress: bool = True
) -> dict:
    """Train PPO on the train split of ``entry.settings["task"]``; returns the written paths.

    With ``models`` (protocol 2) one independent training per model, model ``i`` with seed
    ``train.seed + i``. Torch runs with ``train.torch_threads`` threads meanwhile (the caller's
    count is restored).
    """
    models = entry.settings.get("models")
    out: dict = {}
    assert entry.train is not None  # a trained method's entry always has train settings
    with torch_threads(PPOTrainSettings(**entry.train).torch_threads):
        if not models:
            return _train(entry, config_path, timesteps, progress)
        for i, model in enumerate(models):
            settings = {**entry.settings, "model": model}
            train_settings = {**entry.train, "seed": int(entry.train["seed"]) + i}
            sub = dataclasses.replace(entry, settings=settings, train=train_settings)
            for kind, path in _train(sub, config_path, timesteps, progress).items():
                out[f"{kind} (seed {train_settings['seed']})"] = path
    return out


def _train(entry: MethodEntry, config_path: Path, timesteps: int | None, progress: bool) -> dict:
    import gymnasium as gym
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env

    import contirob_gym  # noqa: F401  (registers the envs)
    from contirob_gym.benchmark.run import package_versions

    s = PPOSettings(**entry.settings)
    assert entry.train is not None  # a trained method's entry always has train settings
    t = PPOTrainSettings(**entry.train)
    total = int(timesteps or t.total_timesteps)
    model_path = Path(s.model)
    curve_path = model_path.with_name(model_path.name.removesuffix(".zip") + ".training.csv")
    cost_path = curve_path.with_suffix("").with_suffix(".training.json")
    from contirob_gym.tasks import get_task

    task = get_task(s.task, s.protocol)
    env_kwargs = {"task": task, "split": "train", "max_step": s.max_step, "start": s.start}
    if task.sensor_noise:
        env_kwargs["sensor_noise"] = task.sensor_noise
    env_id = ENV_IDS[s.protocol]
    gym.spec(env_id)  # fail early if the env is not registered
    from contirob_gym.envs import published_ids

    with published_ids():  # protocol 2's agents train in its frozen env on purpose
        venv = make_vec_env(env_id, n_envs=t.n_envs, seed=t.seed, env_kwargs=env_kwargs)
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
            assert self.model.ep_info_buffer is not None  # set up by learn()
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
    cost: dict[str, Any] = {
        "wall_time_s": wall, "timesteps": int(model.num_timesteps), "task": s.task,
        "split": "train", "config": str(config_path), "settings": {**entry.settings},
        "train": {**asdict(t), "total_timesteps": total}, "device": "cpu",
        "torch_threads": t.torch_threads, "versions": package_versions(),
        "model_sha256": file_sha256(model_path),
    }  # fmt: skip
    for key in ("model_sha256", "models", "models_sha256"):
        cost["settings"].pop(key, None)
    cost_path.write_text(json.dumps(cost, indent=2, sort_keys=True) + "\n")
    venv.close()
    return {"model": model_path, "training curve": curve_path, "training cost": cost_path}


#: PPO's tuned knobs: training (learning rate, rollout length, entropy bonus) and the env's
#: action scale ``max_step``; tuned with trainings of ``--timesteps`` (default a tenth of the
#: full length), then the best settings are retrained at full length with 3 seeds.
PPO_SEARCH_SPACE: dict[str, tuple[str, float, float, bool] | tuple[str, tuple[int, ...]]] = {
    "learning_rate": ("train", 1e-4, 3e-3, True),
    "n_steps": ("train", (128, 256, 512)),
    "ent_coef": ("train", 1e-6, 1e-2, True),
    "max_step": ("settings", 0.02, 0.5, True),
}
#: Seeds of the tuning trainings start here, away from the final trainings' seeds (0, 1, 2).
TUNING_SEED_OFFSET = 1000


def _val_objective(settings: dict, task: str, n_targets: int, budget: int) -> float:
    """Mean over the first ``n_targets`` val targets of ``log10(f / optimum)`` at ``budget``."""
    from contirob_gym.benchmark.runner import TrialSpec, _targets, run_trial

    shapes = _targets(task, "val", settings.get("protocol", 1))
    values = []
    for index in range(min(n_targets, len(shapes))):
        spec = TrialSpec(
            label="ppo-tune", method="ppo", settings=settings, task=task, split="val",
            target_index=index, target_id=str(shapes.ids[index].item()), repeat=0,
            budget=budget, entropy=(0, index), config_hash="tune",
            protocol=int(settings.get("protocol", 1)),
        )  # fmt: skip
        res = run_trial(spec)
        if res.status != "ok":
            raise RuntimeError(f"tuning trial failed:\n{res.error}")
        assert res.fitness is not None and res.optimum is not None  # set when status is ok
        values.append(np.log10(max(res.fitness, 1e-300) / max(res.optimum, 1e-12)))
    return float(np.mean(values))


def tune_main(argv: list[str], prog: str = "contirob tune-ppo") -> int:
    """Tune PPO's main knobs on the val split with short trainings (seeded Optuna TPE)."""
    import sys
    import tempfile

    import optuna
    import yaml

    from contirob_gym.benchmark.config import method_config_for_command
    from contirob_gym.commands.benchmark import tune_ppo_parser

    parser = tune_ppo_parser(prog)
    args = parser.parse_args(argv)
    found = method_config_for_command(args.config, prog, out=args.out)
    if found is None:
        return 2
    config_path, entry = found
    if entry.method != "ppo":
        print(f"{prog}: {config_path}: method must be 'ppo'", file=sys.stderr)
        return 2
    task = entry.settings["task"]
    assert entry.train is not None  # a trained method's entry always has train settings
    full = int(entry.train["total_timesteps"])
    timesteps = int(args.timesteps or max(full // 10, 1))
    stem = config_path.stem
    out_dir = config_path.parent / "tuned" / task
    out_dir.mkdir(parents=True, exist_ok=True)
    storage = f"sqlite:///{(out_dir / f'{stem}.study.sqlite').resolve()}"
    study = optuna.create_study(
        study_name=f"{stem}@{task}", storage=storage, load_if_exists=True, direction="minimize",
        sampler=optuna.samplers.TPESampler(seed=args.seed),
    )  # fmt: skip
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    complete = optuna.trial.TrialState.COMPLETE
    if not any(t.state == complete for t in study.trials):
        study.enqueue_trial(
            {"learning_rate": entry.train["learning_rate"], "n_steps": entry.train["n_steps"],
             "ent_coef": max(entry.train["ent_coef"], 1e-6), "max_step": entry.settings["max_step"]}
        )  # fmt: skip

    def objective(trial: optuna.Trial) -> float:
        assert entry.train is not None  # (narrowing does not reach into the closure)
        train_kw = dict(entry.train)
        settings = dict(entry.settings)
        for name, spec in PPO_SEARCH_SPACE.items():
            where = train_kw if spec[0] == "train" else settings
            if len(spec) == 2:
                where[name] = trial.suggest_categorical(name, list(spec[1]))
            else:
                where[name] = trial.suggest_float(name, spec[1], spec[2], log=spec[3])
        train_kw["seed"] = TUNING_SEED_OFFSET + trial.number
        train_kw["batch_size"] = min(
            train_kw["batch_size"], train_kw["n_steps"] * train_kw["n_envs"]
        )
        with tempfile.TemporaryDirectory() as tmp:
            model = Path(tmp) / "trial.zip"
            sub = dataclasses.replace(
                entry,
                settings={**settings, "models": [str(model)], "model": str(model)},
                train=train_kw,
            )
            with torch_threads(PPOTrainSettings(**train_kw).torch_threads):
                _train(sub, config_path, timesteps, not args.no_progress)
            evaluated = PPOAgent.resolve_settings({**settings, "models": [str(model)]}, Path(tmp))
            value = _val_objective(evaluated, task, args.targets, args.budget)
        print(f"trial {trial.number}: {trial.params} -> {value:.4f}", flush=True)
        return value

    remaining = args.trials - sum(t.state == complete for t in study.trials)
    if remaining > 0:
        study.optimize(objective, n_trials=remaining)
    best = study.best_trial
    default = next(t.value for t in study.trials if t.state == complete)  # the enqueued defaults
    raw = yaml.safe_load(config_path.read_text())
    tuned_settings = dict(raw["settings"])
    tuned_train = dict(raw.get("train") or {})
    for name, spec in PPO_SEARCH_SPACE.items():
        (tuned_train if spec[0] == "train" else tuned_settings)[name] = best.params[name]
    tuned_train["batch_size"] = min(
        int(tuned_train.get("batch_size", 256)),
        int(tuned_train["n_steps"]) * int(tuned_train.get("n_envs", 8)),
    )
    tuned_settings["models"] = [
        f"{stem}-tuned.seed{i}.zip" for i in range(len(raw["settings"]["models"]))
    ]
    tuned_settings["model"] = tuned_settings["models"][0]
    header = (
        f"# PPO tuned on the val split of task {task} (never test) by `contirob tune-ppo "
        f"{args.config}`:\n# {len(study.trials)} Optuna TPE trials (seed {args.seed}), each a "
        f"training of {timesteps} timesteps (1/{full // timesteps} of the full {full}),\n"
        f"# scored by the mean log10(fitness / optimum) over {args.targets} val targets at "
        f"budget {args.budget}:\n# default {default:.4f}, tuned {best.value:.4f} (trial "
        f"{best.number}). Retrain at full length: contirob train ppo <this file>\n"
    )
    body = {"method": "ppo", "description": f"SB3 PPO tuned on {task}/val", "settings":
            tuned_settings, "train": tuned_train}  # fmt: skip
    target = out_dir / f"{stem}.yaml"
    target.write_text(header + yaml.safe_dump(body, sort_keys=False))
    print(f"best {best.params} -> {best.value:.4f} (default {default:.4f}); wrote {target}")
    return 0
