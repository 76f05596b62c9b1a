"""A target given as data: what a method senses of one shape, without its dataset or optimum.

:class:`TargetReading` is the ``target=`` argument of
:class:`~contirob_gym.envs.ContinuumFitEnv`: the env then fits that one shape and never loads a
dataset, reads a reference optimum or draws sensor noise (docs/design.md §5: protocol 3's isolated
workers hand an amortised method the target's *reading* only). Only numpy is imported here, so
the class is cheap to import wherever a reading is built.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["TargetReading"]

#: Division points of a reading (``s_i = i L / 8``, ``i = 1..8``; the fixed base is left out).
N_POINTS = 8


def _frozen(value: object, shape: tuple[int, ...], name: str) -> np.ndarray:
    """``value`` as a read-only C-contiguous float64 copy of ``shape``, finite, else ValueError."""
    try:
        arr = np.array(value, dtype=np.float64, order="C")
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be an array of numbers of shape {shape}") from None
    if arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got NaN or infinity")
    arr.flags.writeable = False
    return arr


@dataclass(frozen=True, eq=False)
class TargetReading:
    """One target's reading: the sensed division points, the TCP vector and the length.

    The same three values an amortised method is given by ``observe_target`` (and that
    :meth:`contirob_gym.tasks.Task.reading` returns for the points): on a noisy task the one
    fixed noisy reading of the target, on a partial-sensing task with its unsensed points at 0.
    The arrays are copied on construction and read-only; equality is identity.

    Attributes
    ----------
    points : ndarray, shape (8, 3)
        Sensed division points ``q_i`` at ``s_i = i L / 8``, ``i = 1..8`` [m], base frame.
    tcp : ndarray, shape (3,)
        Ideal TCP (approach) vector ``t_ideal(L)``, the unit tangent at the tip.
    length : float
        Backbone length ``L`` [m], ``> 0``.
    target_id : str
        A label for ``info["target_id"]`` (default empty: the env is not told which target of
        which split it is).

    Raises
    ------
    ValueError
        A field of the wrong shape or type, not finite, or ``length <= 0`` (the message names
        the field).
    """

    points: np.ndarray
    tcp: np.ndarray
    length: float
    target_id: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "points", _frozen(self.points, (N_POINTS, 3), "points"))
        object.__setattr__(self, "tcp", _frozen(self.tcp, (3,), "tcp"))
        length = self.length
        if isinstance(length, bool) or not isinstance(length, int | float | np.number):
            raise ValueError(f"length must be a number (metres), got {length!r}")
        if not (np.isfinite(length) and length > 0):
            raise ValueError(f"length must be finite and > 0 (metres), got {length!r}")
        object.__setattr__(self, "length", float(length))
        if not isinstance(self.target_id, str):
            raise ValueError(f"target_id must be a str, got {type(self.target_id).__name__}")
