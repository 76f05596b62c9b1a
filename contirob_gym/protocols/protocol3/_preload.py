"""What protocol 3's forkserver imports before it forks isolated trial workers.

The method registry (every adapter and the libraries it imports, including those the adapters
import on first use: torch, cma, scipy's quasi-Monte Carlo), and the numba kernels
of the one evaluator, compiled (or loaded from numba's disk cache) by evaluating the straight rod
against a dummy shape at ``K = 3`` and ``K = 5``, with and without the Jacobian and with a
partial-sensing mask. No dataset is read: every worker forked from the server starts with the
kernels ready and no dataset array in its memory
(:mod:`contirob_gym.protocols.protocol3.isolation`).
"""

from __future__ import annotations

# Imported here because the methods import them on first use, and an isolated worker may load no
# native library itself (its audit hook refuses ctypes).
import cma  # noqa: F401
import numpy as np
import scipy.stats.qmc  # noqa: F401
import torch

import contirob_gym.benchmark  # registers the methods
import contirob_gym.benchmark.methods._recast
import contirob_gym.benchmark.runner
import contirob_gym.protocols.protocol3.isolation  # noqa: F401
from contirob_gym.kinematics import evaluate


def _warm() -> None:
    points = np.zeros((8, 3))
    tcp = np.array([0.0, 0.0, 1.0])
    mask = np.array([False, True] * 4)
    for K in (3, 5):
        X = np.zeros((2, 2 * K))
        for jac in (False, True):
            evaluate(X, points, tcp, 1.0, K=K, jacobian=jac)
            evaluate(X, points, tcp, 1.0, K=K, jacobian=jac, mask=mask)
    x = torch.zeros(2, dtype=torch.float64, requires_grad=True)  # torch's lazy first-op set-up
    torch.optim.Adam([x], lr=0.1).zero_grad()
    (x * x).sum().backward()


_warm()
