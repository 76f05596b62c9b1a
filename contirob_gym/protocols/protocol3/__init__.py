"""Benchmark protocol 3 (``contirob-bench-v3``), in development.

Protocol 3 keeps protocol 2's tasks and targets and changes how trials are run and scored:

- every trial's method runs isolated in a worker process that sees only what its information
  class allows; the counter, the target, its optimum and the truth stay in the parent;
- raw rows carry each trial's final coefficients and best-so-far curve, re-evaluated by
  ``contirob verify``;
- noisy tasks are scored twice: optimisation against the in-box optimum of each reading, and
  estimation against the truth;
- one "solved" rule for every task, relative to the task's own optimum, and ties decided by
  overlapping confidence intervals, never by float noise.

Submodules: :mod:`.tasks` (the registry).
"""

from __future__ import annotations

__all__: list[str] = []
