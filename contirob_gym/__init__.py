"""contirob-gym: a benchmark for continuum-robot shape identification.

Importing the package registers its Gymnasium environments (``ContinuumFit-v0`` and variants), so
``gymnasium.make("ContinuumFit-v0")`` works after ``import contirob_gym``.
"""

from __future__ import annotations

import importlib as _importlib
import importlib.util as _importlib_util
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

#: Public name -> the module that defines it. The names are imported on first use (PEP 562), so
#: ``import contirob_gym`` registers the environments without compiling or importing the model,
#: and every ``contirob ... --help`` answers at once.
_NAMES = {
    "Identification": "contirob_gym.identification",
    "identify": "contirob_gym.identification",
    "KinematicsResult": "contirob_gym.kinematics",
    "chebyshev_basis": "contirob_gym.kinematics",
    "curvature": "contirob_gym.kinematics",
    "division_points": "contirob_gym.kinematics",
    "evaluate": "contirob_gym.kinematics",
    "forward_kinematics": "contirob_gym.kinematics",
    "legacy_grasshopper_points": "contirob_gym.kinematics",
    "tcp_vector": "contirob_gym.kinematics",
    "MeasurementFit": "contirob_gym.measurements",
    "Measurements": "contirob_gym.measurements",
    "fitness": "contirob_gym.metrics",
    "mse1": "contirob_gym.metrics",
    "mse2": "contirob_gym.metrics",
    "Prior": "contirob_gym.priors",
    "learn_prior": "contirob_gym.priors",
    "Covariance": "contirob_gym.uncertainty",
    "NoiseModel": "contirob_gym.uncertainty",
    "backbone_std": "contirob_gym.uncertainty",
    "covariance": "contirob_gym.uncertainty",
}

if TYPE_CHECKING:
    from contirob_gym.identification import Identification, identify
    from contirob_gym.kinematics import (
        KinematicsResult,
        chebyshev_basis,
        curvature,
        division_points,
        evaluate,
        forward_kinematics,
        legacy_grasshopper_points,
        tcp_vector,
    )
    from contirob_gym.measurements import MeasurementFit, Measurements
    from contirob_gym.metrics import fitness, mse1, mse2
    from contirob_gym.priors import Prior, learn_prior
    from contirob_gym.uncertainty import Covariance, NoiseModel, backbone_std, covariance

__all__ = [
    "Covariance",
    "Identification",
    "KinematicsResult",
    "MeasurementFit",
    "Measurements",
    "NoiseModel",
    "Prior",
    "__version__",
    "backbone_std",
    "chebyshev_basis",
    "covariance",
    "curvature",
    "division_points",
    "evaluate",
    "fitness",
    "forward_kinematics",
    "identify",
    "learn_prior",
    "legacy_grasshopper_points",
    "mse1",
    "mse2",
    "tcp_vector",
]


def __getattr__(name: str) -> Any:
    if name in _NAMES:
        value = getattr(_importlib.import_module(_NAMES[name]), name)
        globals()[name] = value  # looked up once
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_NAMES))


if _importlib_util.find_spec("contirob_gym.envs") is not None:  # registers the environments
    from contirob_gym import envs as _envs  # noqa: F401
