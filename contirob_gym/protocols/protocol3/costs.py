"""Evaluation costs of benchmark protocol 3 (``contirob-bench-v3``), frozen with the protocol.

A Jacobian of the 27 residuals (the ``gradient`` information class, docs/design.md §5) is charged
:data:`JACOBIAN_COST_BY_K` ``[K]`` forward evaluations: the batched time of the protocol-3
Jacobian kernel (:func:`contirob_gym.kinematics.evaluate_tangent`, the forward tangents of the
Magnus steps in :mod:`contirob_gym.kinematics._tangent`) over the time of one batched forward
evaluation (:func:`contirob_gym.kinematics.evaluate` without the Jacobian), measured in one
process, rounded up. Measured by::

    contirob bench kinematics --protocol3 --timer cpu --repeat 11    # "protocol 3 (tangent)"
    NUMBA_CPU_NAME=haswell contirob bench kinematics --protocol3 --timer cpu --repeat 11

on batches of 1024, the functions timed in turn, best of 11 rounds, on the thread's CPU clock (the
machine was shared: wall-clock ratios of the same kernels moved between 2.9 and 7.5 with the
load, the CPU-clock ones by about 10 %).

The figures the table was frozen from are in :data:`MEASURED`. Protocols 1 and 2 keep their
frozen ``contirob_gym.kinematics.JACOBIAN_COST`` (6 at every K).
"""

from __future__ import annotations

from types import MappingProxyType

#: Measured ratios (Jacobian time / forward time) the table was frozen from, per instruction set
#: and K: ``{isa: {K: ratio}}`` (AMD EPYC znver3; "haswell" is ``NUMBA_CPU_NAME=haswell``).
MEASURED: MappingProxyType[str, MappingProxyType[int, float]] = MappingProxyType(
    {
        "avx2-native": MappingProxyType({3: 3.867, 5: 3.797}),
        "avx2-haswell": MappingProxyType({3: 3.262, 5: 3.568}),
    }
)

#: Cost of one residual Jacobian in forward evaluations, per K (protocol 3), the largest
#: measured ratio rounded up.
JACOBIAN_COST_BY_K: MappingProxyType[int, int] = MappingProxyType({3: 4, 5: 4})


def jacobian_cost(K: int) -> int:
    """The protocol-3 charge of one Jacobian at ``K`` modes per axis.

    Raises
    ------
    KeyError
        For a K the table was not measured at (the protocol's tasks use K = 3 and K = 5).
    """
    try:
        return JACOBIAN_COST_BY_K[K]
    except KeyError:
        raise KeyError(
            f"protocol 3 froze Jacobian costs for K in {sorted(JACOBIAN_COST_BY_K)} only, "
            f"got K={K}; measure it with `contirob bench kinematics` first"
        ) from None
