"""PPO (Schulman et al., arXiv:1707.06347) from stable-baselines3, acting in a ContinuumFit env.

The env is the protocol's (:data:`~contirob_gym.benchmark.methods._policy.ENV_IDS`):
``ContinuumFit-v0`` for protocol 1; for protocol 2 ``ContinuumFit-v1``, the id its models were
trained in (now an alias of ``ContinuumFitPhysical-v0``, kept so that the published agents run
in their frozen env); for protocol 3 ``ContinuumFitPhysical-v1`` (the task's sensing).

Training (``contirob train ppo configs/methods/ppo-paper.yaml``) uses the task's ``train`` split
only, through the one SB3 trainer (:func:`contirob_gym.learned.sb3.train`), and writes beside the
config: each model, its training curve (``<model stem>.training.csv``) and its training record
(``<model stem>.training.json``), reported separately from the benchmark (docs/design.md §5).
Evaluation, loading and torch threads: :mod:`contirob_gym.benchmark.methods._policy`.

Tuning: ``contirob tune CONFIG --task T --timesteps N`` (:mod:`contirob_gym.benchmark.tuning`,
the same seeded Optuna TPE and margin rule as every method, over
:attr:`PPOAgent.training_search_space`); ``contirob tune-ppo CONFIG`` is its alias with
``tune-ppo``'s published options (:func:`tune_main`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

from contirob_gym.benchmark.methods._policy import (
    ENV_IDS,
    PolicyAgent,
    load_policy,
    train,
)
from contirob_gym.benchmark.protocol import Param, register
from contirob_gym.learned.records import checked_sha256, file_sha256
from contirob_gym.learned.sb3 import PPOTrainSettings
from contirob_gym.learned.torch_state import torch_threads

# ``file_sha256``, ``torch_threads`` and ``PPOTrainSettings`` are imported from here by
# contirob_gym.tracking.ppo (until it imports them from contirob_gym.learned).
__all__ = [
    "ENV_ID",
    "ENV_IDS",
    "PPOAgent",
    "PPOSettings",
    "PPOTrainSettings",
    "file_sha256",
    "load_policy",
    "torch_threads",
    "train",
    "tune_main",
]  # fmt: skip

ENV_ID = ENV_IDS[1]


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
        Benchmark protocol of ``task`` (1: the ``-v0`` env's wide box; 2 and 3: the physical
        box).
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
        if self.protocol not in ENV_IDS:
            raise ValueError(f"protocol must be one of {sorted(ENV_IDS)}, got {self.protocol!r}")
        if self.models is not None and not self.models:
            raise ValueError("models must be a non-empty list or null")
        if self.protocol >= 2 and self.models is None:
            raise ValueError(
                f"protocol {self.protocol} needs models: one per independent training seed "
                "(at least 3)"
            )


@register("ppo", "stable-baselines3 PPO trained on the train split, deterministic")
class PPOAgent(PolicyAgent):
    """A trained PPO policy; the runner drives it in the env (``kind = "policy"``)."""

    Settings = PPOSettings
    TrainSettings = PPOTrainSettings
    algorithm = "PPO"
    train_word = "ppo"
    env_id = ENV_ID
    #: Tuned by ``contirob tune`` with trainings (names ``train.*`` are training settings):
    #: learning rate, rollout length, entropy bonus and the env's action scale ``max_step``.
    training_search_space: ClassVar[dict[str, Param]] = {
        "train.learning_rate": Param("float", 1e-4, 3e-3, log=True),
        "train.n_steps": Param("categorical", choices=(128, 256, 512)),
        "train.ent_coef": Param("float", 1e-6, 1e-2, log=True),
        "max_step": Param("float", 0.02, 0.5, log=True),
    }

    @classmethod
    def resolve_settings(cls, settings: dict, config_dir: Path) -> dict:
        """Make ``model`` (and ``models``) absolute and record their hashes (``None`` while
        untrained), each checked against its training record
        (:func:`~contirob_gym.learned.records.checked_sha256`)."""
        out = dict(settings)
        task, hint = out.get("task"), cls._hint()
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

    def _model_file(self) -> tuple[str, str | None]:
        s = self.settings
        if s.models is None:
            return s.model, s.model_sha256
        return super()._model_file()


def tune_main(argv: list[str], prog: str = "contirob tune-ppo") -> int:
    """``contirob tune-ppo CONFIG``: ``contirob tune CONFIG --task <its task>`` with
    ``tune-ppo``'s options (trainings of ``--timesteps``, default a tenth of the full length)."""
    from contirob_gym.benchmark.tuning import rl_tune_main

    return rl_tune_main(argv, prog, "ppo")
