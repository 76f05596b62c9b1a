"""Method adapters, one module each; importing this package fills the registry.

See :data:`contirob_gym.benchmark.protocol.REGISTRY` and ``contirob_gym.benchmark.get_method``.
"""

from contirob_gym.benchmark.methods import (  # noqa: F401  (registration side effects)
    amortised,
    bobyqa,
    cmaes,
    differential_evolution,
    gradient,
    least_squares,
    nelder_mead,
    ngopt,
    nsga2,
    ppo,
    random_search,
    sac,
    scipy_local,
)
