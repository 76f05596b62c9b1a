"""One trial's spec for tests that run single trials through the runner (the isolation tests)."""

from __future__ import annotations

from contirob_gym.benchmark.runner import TrialSpec, trial_seed
from contirob_gym.tasks import get_task


def trial_spec(
    method: str, settings: dict, *, task: str, index: int, budget: int, protocol: int
) -> TrialSpec:
    """The spec of ``method`` on test target ``index`` of ``task``, repeat 0, run seed 0."""
    tid = str(get_task(task, protocol).targets("test").ids[index].item())
    return TrialSpec(
        label=method,
        method=method,
        settings=dict(settings),
        task=task,
        split="test",
        target_index=index,
        target_id=tid,
        repeat=0,
        budget=budget,
        entropy=trial_seed(0, method, tid, 0),
        config_hash="test",
        protocol=protocol,
    )
