"""The look-up table of a task's ``train`` shapes and their reference optima.

The nearest-neighbour start matches a sensed shape against the table by brute-force Euclidean
distance on :func:`~contirob_gym.learned.features.shape_features` (the squared distance is the
fitness ``MSE1 + MSE2`` of one shape's sensed data measured against the other's). The table holds
the noise-free ``train`` shapes (noise on the table would only add to the distance's error); on
a partial-sensing task the unsensed points read as 0, as in the trials' targets.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from contirob_gym.learned.features import shape_features, task_of

if TYPE_CHECKING:
    from contirob_gym.tasks import Sensing


@dataclass(frozen=True)
class LookupTable:
    """The ``train`` shapes of a task and their reference optima (read-only arrays).

    Attributes
    ----------
    dataset, robot : str
        Dataset and robot of the shapes.
    K : int
        Modes per axis of the optima.
    length : float
        Backbone length ``L`` of the shapes.
    ids : ndarray, shape (n,)
        Shape ids.
    features : ndarray, shape (n, 27)
        :func:`shape_features` of the noise-free shapes, as sensed (unsensed points read as 0).
    coeffs : ndarray, shape (n, 2K)
        Their reference-optimum coefficients (flat layout).
    seconds : float
        Wall time this process took to build the table.
    sensing : Sensing
        The sensing contract of the task the table was built for: its features hold the sensed
        points only (unsensed ones 0). Part of the table's cache key.
    """

    dataset: str
    robot: str
    K: int
    length: float
    ids: np.ndarray
    features: np.ndarray
    coeffs: np.ndarray
    seconds: float
    sensing: Sensing

    def nearest(self, feature: np.ndarray) -> int:
        """Row of the table closest to ``feature`` ``(27,)`` (Euclidean; first on ties)."""
        d2 = np.sum((self.features - np.asarray(feature, dtype=np.float64)) ** 2, axis=1)
        return int(np.argmin(d2))


def build_table(task_name: str) -> LookupTable:
    """Build the table of ``task_name``'s ``train`` split in this process (not memoised: use
    :func:`lookup_table`)."""
    start = time.perf_counter()
    task = task_of(task_name)
    shapes = task.targets("train")
    points = np.asarray(shapes.division_points)
    sensing = task.sensing
    if sensing.partial:  # compare what is sensed: unsensed points read as 0
        points = np.where(sensing.mask[:, None], points, 0.0)
    features = shape_features(points, shapes.tcp, shapes.length)
    coeffs = np.asarray(shapes.optimum(task.K).coeffs)
    coeffs = np.array(coeffs.reshape(coeffs.shape[0], -1), dtype=np.float64)
    for a in (features, coeffs):
        a.flags.writeable = False
    seconds = time.perf_counter() - start
    return LookupTable(task.dataset, task.robot, task.K, float(shapes.length),
                       shapes.ids, features, coeffs, seconds, sensing)  # fmt: skip


def lookup_table(task_name: str) -> LookupTable:
    """The look-up table of a task's ``train`` split, built once per process.

    Memoised in the one dataset cache (:func:`contirob_gym.datasets.cached`, so a different
    data folder gets its own) under the task's dataset, robot, ``K`` and sensing key
    (:attr:`~contirob_gym.tasks.Sensing.key`): tasks on the same shapes that sense differently
    (``helical`` senses every point, ``sparse`` and ``fewer`` only some) never share a table.
    """
    from contirob_gym.datasets import cached

    task = task_of(task_name)
    key = ("amortised.lookup_table", task.dataset, task.robot, task.K, task.sensing.key)
    return cached(key, lambda: build_table(task_name))
