"""Nelder-Mead simplex search (Nelder & Mead, Computer Journal 7(4), 1965) via scipy, restarted.

``scipy.optimize.minimize(method="Nelder-Mead", bounds=...)`` on ``MSE1 + MSE2``, recast to
ask/tell (one candidate per ask). When a run converges before the budget is spent it restarts from
a new uniform point, so the method always uses its budget; the runner keeps the best candidate.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

from contirob_gym.benchmark.methods._recast import RecastOptimizer
from contirob_gym.benchmark.protocol import register


@dataclass(frozen=True)
class NelderMeadSettings:
    """Settings of restarted Nelder-Mead.

    Attributes
    ----------
    xatol, fatol : float
        scipy's convergence tolerances on the simplex and on the fitness.
    adaptive : bool
        Dimension-adapted coefficients (Gao & Han 2012).
    first_start : str
        ``"center"`` (the straight rod) or ``"random"``; restarts are always uniform.
    """

    xatol: float = 1e-6
    fatol: float = 1e-10
    adaptive: bool = True
    first_start: str = "random"

    def __post_init__(self) -> None:
        if self.first_start not in ("center", "random"):
            raise ValueError(f"first_start must be 'center' or 'random', got {self.first_start!r}")


@register("nelder-mead", "scipy Nelder-Mead on MSE1 + MSE2, restarted until the budget")
class NelderMead(RecastOptimizer):
    """Restarted scipy Nelder-Mead."""

    Settings = NelderMeadSettings
    information = "scalar"

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        if self.budget is None:
            raise ValueError("nelder-mead restarts until its budget is spent: budget must be set")

    def run(self, objective) -> None:
        s = self.settings
        rng = np.random.default_rng(self.seed)
        lo, hi = self.space.lower, self.space.upper
        x0 = (lo + hi) / 2 if s.first_start == "center" else self.space.uniform(rng, 1)[0]
        while True:  # ends when the runner stops the trial (budget spent)
            minimize(
                lambda x: float(objective(x[None, :]).fitness[0]),
                x0,
                method="Nelder-Mead",
                bounds=list(zip(lo, hi, strict=True)),
                options={
                    "xatol": s.xatol,
                    "fatol": s.fatol,
                    "adaptive": s.adaptive,
                    "maxfev": self.budget,
                },
            )
            x0 = self.space.uniform(rng, 1)[0]
