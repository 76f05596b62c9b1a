"""The feature vector of a sensed shape, and the regressor's training pairs.

The feature of a shape (:func:`shape_features`) is the 27-vector
``(p(s_i) / (L sqrt 8), i = 1..8; t(L))`` of the sensed division points and the TCP vector,
flattened (points first, ``x, y, z`` per point). It is scaled like the benchmark's residual, so
the squared distance between two shapes' features is the fitness ``MSE1 + MSE2`` of one shape's
sensed data measured against the other's.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from contirob_gym.tasks import Task

#: Length of a shape's feature vector: 8 division points x 3 and the TCP vector.
FEATURE_DIM = 27


def shape_features(points: np.ndarray, tcp: np.ndarray, length: float) -> np.ndarray:
    """The feature vector of sensed shapes (see the module docstring).

    Parameters
    ----------
    points : ndarray, shape (..., 8, 3)
        Sensed division points.
    tcp : ndarray, shape (..., 3)
        TCP (unit tip tangent) vectors.
    length : float
        Backbone length ``L``.

    Returns
    -------
    ndarray, shape (..., 27)
        ``(points / (L sqrt 8)).reshape(..., 24)`` followed by ``tcp``.
    """
    p = np.asarray(points, dtype=np.float64)
    t = np.asarray(tcp, dtype=np.float64)
    if p.shape[-2:] != (8, 3) or t.shape[-1:] != (3,) or p.shape[:-2] != t.shape[:-1]:
        raise ValueError(f"points must be (..., 8, 3) and tcp (..., 3), got {p.shape}, {t.shape}")
    scaled = p.reshape(*p.shape[:-2], 24) / (float(length) * np.sqrt(8.0))
    return np.concatenate([scaled, t], axis=-1)


def task_of(name: str) -> Task:
    """The protocol-2 task ``name`` (the learned models' tasks)."""
    from contirob_gym.tasks import get_task

    return get_task(name)


def training_pairs(task_name: str, split: str) -> tuple[np.ndarray, np.ndarray]:
    """Inputs and targets of the regressor on ``split`` (``"train"`` or ``"val"`` only).

    Parameters
    ----------
    task_name : str
        Protocol-2 task name.
    split : str
        ``"train"`` or ``"val"``; ``"test"`` is refused (nothing is ever fitted on it).

    Returns
    -------
    X : ndarray, shape (n, 27)
        :func:`shape_features` of the sensed shapes (:meth:`~contirob_gym.tasks.Task.reading`:
        the task's noise model, one seeded draw per shape, and unsensed points as 0).
    Y : ndarray, shape (n, 2K)
        Reference-optimum coefficients, flat layout ``(c_x0..c_x{K-1}, c_y0..)``.
    """
    if split not in ("train", "val"):
        raise ValueError(f"the regressor learns from 'train' and 'val' only, not {split!r}")
    task = task_of(task_name)
    shapes = task.targets(split)
    if not task.exact_sensing:
        points = np.stack([task.reading(split, i) for i in range(len(shapes))])
    else:
        points = np.asarray(shapes.division_points)
    X = shape_features(points, shapes.tcp, shapes.length)
    coeffs = np.asarray(shapes.optimum(task.K).coeffs)
    return X, coeffs.reshape(coeffs.shape[0], -1).astype(np.float64)
