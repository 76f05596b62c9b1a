"""Parameters of the closed loop: controller gains and limits, and the per-segment set-points.

See :mod:`contirob_gym.control.closed_loop` for the loop they configure.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from contirob_gym.control.pid import ANTI_WINDUP_MODES
from contirob_gym.control.segments import tilt_from_angles, wrap_angle

__all__ = ["DEFAULT_GRAVITY", "STANDARD_GRAVITY", "ControllerParams", "Setpoints"]

#: Standard gravity [m/s^2].
STANDARD_GRAVITY = 9.80665
#: Default gravity: along -z, i.e. the robot stands upright on its base.
DEFAULT_GRAVITY = (0.0, 0.0, -STANDARD_GRAVITY)


@dataclass(frozen=True)
class ControllerParams:
    """Gains, limits and timing of the closed loop.

    The default gains ``kp = 0.713, ki = 14.7, lam = 1.20`` are the robust FOPI design of
    :func:`contirob_gym.control.tuning.tune_fopi` for the default actuator lag and sampling
    (``T = 0.08 s``, ``dt = 0.02 s``) with crossover ``8 rad/s``, phase margin ``60 deg`` and a
    flat phase at the crossover (the phase margin stays within a few degrees of 60 for static
    gain errors from 0.5x to 2x). ``contirob bench control`` measures how many samples the
    trajectories take to settle with them. The tension limits suit the Rao et al. (2021) robots
    of :mod:`contirob_gym.physics` (5 N on one tendon bends a 0.2 m segment by about 1 rad).

    Attributes
    ----------
    kp : float
        Proportional gain (rad of tilt command per rad of error), ``>= 0``.
    ki : float
        Integral gain [1/s^lambda], ``>= 0``.
    lam : float
        Integral order ``lambda > 0``.
    kd : float
        Derivative gain [s^mu], ``>= 0`` (``0``: PI^lambda controller, as in Relano et al.).
    mu : float
        Derivative order ``mu >= 0``.
    memory : int or None
        Grunwald-Letnikov memory length in samples (``None`` = full memory; a finite memory
        leaves a steady-state error).
    anti_windup : str
        ``"back_calculation"``, ``"conditional"`` or ``"none"``.
    feedforward : float
        Weight of the set-point feedforward in the tilt command, in ``[0, 1]``.
    max_command : float
        Bound on every controller channel's output [rad].
    pretension : float
        Smallest tension of every segment [N], ``>= 0``.
    max_tension : float
        Upper tension limit [N], ``> pretension``.
    actuator_time_constant : float
        Time constant of the first-order tension lag [s], ``> 0``.
    dt : float
        Sampling period [s], ``> 0`` (50 Hz).
    tolerance : float
        Settling tolerance on the tilt-error norm of every segment [rad], ``> 0``.
    settle_samples : int
        Consecutive samples within tolerance that count as settled, ``>= 1``.
    measurement_noise : float
        Standard deviation of Gaussian noise added to the measured tilt vectors [rad], ``>= 0``
        (needs ``rng``).
    """

    kp: float = 0.713
    ki: float = 14.7
    lam: float = 1.20
    kd: float = 0.0
    mu: float = 0.5
    memory: int | None = None
    anti_windup: str = "back_calculation"
    feedforward: float = 1.0
    max_command: float = math.pi
    pretension: float = 0.2
    max_tension: float = 20.0
    actuator_time_constant: float = 0.08
    dt: float = 0.02
    tolerance: float = 5.0e-3
    settle_samples: int = 5
    measurement_noise: float = 0.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in ("memory", "anti_windup", "settle_samples"):
                continue
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ValueError(f"{f.name} must be a real number, got {value!r}")
            if not math.isfinite(value):
                raise ValueError(f"{f.name} must be finite, got {value!r}")
        for name in ("kp", "ki", "kd", "mu", "pretension", "measurement_noise"):
            if getattr(self, name) < 0.0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)!r}")
        for name in ("lam", "max_command", "actuator_time_constant", "dt", "tolerance"):
            if getattr(self, name) <= 0.0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)!r}")
        if not 0.0 <= self.feedforward <= 1.0:
            raise ValueError(f"feedforward must be in [0, 1], got {self.feedforward!r}")
        if self.max_tension <= self.pretension:
            raise ValueError(
                f"max_tension must be > pretension={self.pretension!r}, got {self.max_tension!r}"
            )
        if self.anti_windup not in ANTI_WINDUP_MODES:
            raise ValueError(
                f"anti_windup must be one of {ANTI_WINDUP_MODES}, got {self.anti_windup!r}"
            )
        if self.memory is not None and (
            isinstance(self.memory, bool) or not isinstance(self.memory, int) or self.memory < 1
        ):
            raise ValueError(f"memory must be None or an integer >= 1, got {self.memory!r}")
        if (
            isinstance(self.settle_samples, bool)
            or not isinstance(self.settle_samples, int)
            or self.settle_samples < 1
        ):
            raise ValueError(f"settle_samples must be an integer >= 1, got {self.settle_samples!r}")


@dataclass(frozen=True)
class Setpoints:
    """Per-segment set-points of the relative tip direction.

    Attributes
    ----------
    inclination : numpy.ndarray, shape (m,)
        ``theta_j*`` [rad], in ``[0, pi)``.
    orientation : numpy.ndarray, shape (m,)
        ``phi_j*`` [rad] (wrapped to ``(-pi, pi]``).
    """

    inclination: np.ndarray
    orientation: np.ndarray

    def __post_init__(self) -> None:
        incl = np.array(self.inclination, dtype=float).reshape(-1)
        orient = np.array(self.orientation, dtype=float).reshape(-1)
        if incl.shape != orient.shape or incl.size == 0:
            raise ValueError(
                "inclination and orientation must be non-empty with equal lengths, got "
                f"{incl.shape} and {orient.shape}"
            )
        if not (np.all(np.isfinite(incl)) and np.all(np.isfinite(orient))):
            raise ValueError("inclination and orientation must be finite")
        if np.any(incl < 0.0) or np.any(incl >= math.pi):
            raise ValueError(f"inclination must be in [0, pi), got {incl!r}")
        orient = wrap_angle(orient)
        incl.flags.writeable = False
        orient.flags.writeable = False
        object.__setattr__(self, "inclination", incl)
        object.__setattr__(self, "orientation", orient)

    @property
    def tilt(self) -> np.ndarray:
        """Set-point tilt vectors ``theta* (cos phi*, sin phi*)``, shape (m, 2) [rad]."""
        return tilt_from_angles(self.inclination, self.orientation)
