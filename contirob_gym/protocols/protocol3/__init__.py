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

Submodules:

- :mod:`.tasks`: the task registry (protocol 2's tasks tagged ``protocol=3``);
- :mod:`.isolation`: each trial's method in a worker process behind one narrow channel;
- :mod:`.raw`: raw rows with coefficients, the best-so-far curve and the seen fitness;
- :mod:`.verify`: ``contirob verify RAW``, a seeded sample of raw rows re-evaluated;
- :mod:`.scoring`: the optimisation ratio, success and solved rules, noisy tasks scored apart;
- :mod:`.ranking`: shared ranks for rows the data cannot tell apart;
- :mod:`.references`: the in-box optima of noisy tasks' readings;
- :mod:`.labels`: the measured cost of amortised methods' training labels;
- :mod:`.costs`: per-K Jacobian costs;
- :mod:`.board`: the pages ``leaderboards/protocol3/<task>.md`` / ``.csv``, their index, and
  the export of a run into ``leaderboards/raw/protocol3/``.
"""

from __future__ import annotations

__all__: list[str] = []
