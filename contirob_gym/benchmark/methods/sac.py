"""SAC (Haarnoja et al., arXiv:1801.01290) from stable-baselines3, acting in a ContinuumFit env.

A second RL row beside PPO, for protocol 3 only: trained on the task's ``train`` split in the
physical-box env with the task's sensing (``ContinuumFitPhysical-v1``, the task given as
``get_task(name, 3)``), one model per independent training seed, by the one SB3 trainer
(``contirob train sac CONFIG``, :func:`contirob_gym.learned.sb3.train`, settings
:class:`~contirob_gym.learned.sb3.SACTrainSettings`: SB3's SAC defaults). It is evaluated by the
runner exactly as PPO is (:mod:`contirob_gym.benchmark.methods._policy`): the deterministic
policy (the mean action) acts in the env, and one env step is one counted evaluation.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from contirob_gym.benchmark.methods._policy import PolicyAgent
from contirob_gym.benchmark.protocol import Param, register
from contirob_gym.learned.sb3 import SACTrainSettings

#: The protocols SAC runs in.
PROTOCOLS = (3,)


@dataclass(frozen=True)
class SACSettings:
    """Evaluation settings of the SAC agent.

    Attributes
    ----------
    task : str
        Protocol-3 task the agent is trained on and may be evaluated on.
    models : list of str
        Models of independent training seeds (relative to the config's folder; absolute once
        loaded): repeat ``r`` of a trial acts with ``models[r]``.
    max_step : float
        Env keyword: coefficient change of a full action.
    start : str
        Env keyword: start coefficients (``"zeros"`` or ``"random"``).
    deterministic : bool
        Act with the policy's mean action.
    protocol : int
        Benchmark protocol (3 only).
    models_sha256 : list of str or None
        Filled on load, one hash per model (``None`` for a model not trained yet).
    """

    task: str = "paper"
    models: list[str] | None = None
    max_step: float = 0.2
    start: str = "zeros"
    deterministic: bool = True
    protocol: int = 3
    models_sha256: list | None = None

    def __post_init__(self) -> None:
        if self.protocol not in PROTOCOLS:
            raise ValueError(f"sac runs in protocol 3 only, got protocol {self.protocol!r}")
        if not self.models:
            raise ValueError("sac needs models: one per independent training seed (at least 3)")
        if self.models_sha256 is not None and len(self.models_sha256) != len(self.models):
            raise ValueError("models_sha256 must have one entry per model")
        if not self.max_step > 0 or self.start not in ("zeros", "random"):
            raise ValueError(f"need max_step > 0 and start 'zeros' or 'random', got "
                             f"{self.max_step}, {self.start!r}")  # fmt: skip


@register("sac", "stable-baselines3 SAC trained on the train split, deterministic (protocol 3)")
class SACAgent(PolicyAgent):
    """A trained SAC policy; the runner drives it in the env (``kind = "policy"``)."""

    Settings = SACSettings
    TrainSettings = SACTrainSettings
    algorithm = "SAC"
    train_word = "sac"
    env_id = "ContinuumFitPhysical-v1"
    #: Tuned by ``contirob tune`` with trainings (``train.*``: training settings).
    training_search_space: ClassVar[dict[str, Param]] = {
        "train.learning_rate": Param("float", 1e-4, 3e-3, log=True),
        "train.tau": Param("float", 1e-3, 5e-2, log=True),
        "train.gamma": Param("categorical", choices=(0.9, 0.95, 0.98, 0.99)),
        "max_step": Param("float", 0.02, 0.5, log=True),
    }
