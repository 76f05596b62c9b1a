"""Benchmark protocols, one package each, frozen as a unit once published (docs/design.md §5).

A *protocol* is everything that decides a leaderboard figure: the task registry (targets, box,
sensing), how a trial is run and counted, the raw-row format and the scoring and ranking rules.
The vocabulary is the same in code, configs, CLI and docs: "protocol N", published as
``contirob-bench-vN``; a config says ``protocol: N``.

- protocol 1 and protocol 2 are published and frozen (their code predates this package and lives
  in :mod:`contirob_gym.tasks`, :mod:`contirob_gym.scoring` and :mod:`contirob_gym.leaderboard`);
- :mod:`contirob_gym.protocols.protocol3` is in development: its rules may still change until its
  pages are committed.
"""

from __future__ import annotations

__all__: list[str] = []
