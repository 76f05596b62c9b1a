"""What protocol 3's forkserver imports for policy methods before it forks trial workers.

stable-baselines3 and Gymnasium, and the env's compiled step kernel
(:mod:`contirob_gym.kinematics.fused`, loaded from numba's disk cache or compiled), warmed by
stepping :class:`~contirob_gym.envs.ContinuumFitEnv` made from a target given as data (the
straight rod, :class:`~contirob_gym.envs.TargetReading`) at ``K = 3`` and ``K = 5`` in protocol
1's wide box, so no dataset is read. An isolated policy trial then starts with them ready
(:mod:`contirob_gym.protocols.protocol3.isolation`).
"""

from __future__ import annotations

import numpy as np
import stable_baselines3  # noqa: F401  (the policies' library, imported by the adapters on load)

from contirob_gym.envs import TargetReading
from contirob_gym.envs.continuum_fit import ContinuumFitEnv
from contirob_gym.tasks import get_task


def _warm() -> None:
    points = np.zeros((8, 3))
    points[:, 2] = np.arange(1, 9) / 8.0
    rod = TargetReading(points, np.array([0.0, 0.0, 1.0]), 1.0)
    for name in ("paper", "s-shape"):  # K = 3 and K = 5, wide box: no dataset
        env = ContinuumFitEnv(task=get_task(name, 1), target=rod)
        env.reset(seed=0)
        env.step(np.zeros(2 * env.K, dtype=np.float32))
        env.close()


_warm()
