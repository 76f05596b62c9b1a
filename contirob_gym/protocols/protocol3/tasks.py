"""Protocol 3's task registry: protocol 2's tasks (same datasets, robots, ``K``, boxes and
sensing), tagged ``protocol=3`` so that every rule read off a task is protocol 3's."""

from __future__ import annotations

import dataclasses

from contirob_gym.tasks import TASKS as _PROTOCOL2_TASKS
from contirob_gym.tasks import Task

__all__ = ["TASKS"]

#: Protocol 3's tasks, by name.
TASKS: dict[str, Task] = {
    name: dataclasses.replace(task, protocol=3) for name, task in _PROTOCOL2_TASKS.items()
}
