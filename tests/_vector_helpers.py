"""The vector-env tests' shared check: a batched vector env against Gymnasium's SyncVectorEnv."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, SyncVectorEnv

from contirob_gym.envs._testing import assert_same


def compare_with_sync(
    env_id: str, vector_class: type, num_envs: int, n_steps: int, seed: int, **kwargs
) -> tuple[int, int]:
    """Step ``env_id``'s vector entry point (an instance of ``vector_class``) and a SyncVectorEnv
    of ``gymnasium.make`` copies with the same seeded random actions, asserting every reset and
    step output identical (keys, dtypes, shapes, bits); returns (terminations, truncations that
    were not also terminations) summed over the sub-envs."""
    vec = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point", **kwargs)
    sync = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="sync", **kwargs)
    assert isinstance(vec.unwrapped, vector_class)
    assert isinstance(sync, SyncVectorEnv)
    assert vec.metadata["autoreset_mode"] == sync.metadata["autoreset_mode"]
    assert vec.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert vec.single_observation_space == sync.single_observation_space
    assert vec.single_action_space == sync.single_action_space
    assert_same(vec.reset(seed=seed), sync.reset(seed=seed), "reset")
    rng = np.random.default_rng(seed)
    terminations = truncations = 0
    for t in range(n_steps):
        actions = rng.uniform(-1, 1, vec.action_space.shape).astype(np.float32)
        out_v, out_s = vec.step(actions), sync.step(actions)
        for name, a, b in zip(
            ("obs", "reward", "term", "trunc", "info"), out_v, out_s, strict=True
        ):
            assert_same(a, b, f"step {t} {name}")
        terminations += int(np.sum(out_v[2]))
        truncations += int(np.sum(out_v[3] & ~out_v[2]))
    vec.close()
    sync.close()
    return terminations, truncations
