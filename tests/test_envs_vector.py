"""The batched vector env reproduces SyncVectorEnv over gymnasium.make copies, step for step."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from contirob_gym.envs import ENV_IDS, ContinuumFitVectorEnv, _core
from contirob_gym.envs._testing import assert_same
from tests._vector_helpers import compare_with_sync


def _compare(env_id, num_envs, n_steps, seed, **kwargs):
    return compare_with_sync(env_id, ContinuumFitVectorEnv, num_envs, n_steps, seed, **kwargs)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_vector_env_matches_sync_vector_env(env_id, fake_v0):
    # short horizon and a loose success tolerance: truncations, terminations and autoresets (an
    # id with sensing="task" takes its success rule from the task: a short horizon only)
    from contirob_gym.envs import VARIANTS

    loose = {} if VARIANTS[env_id].get("sensing") == "task" else {"success_atol": 0.6}
    terminations, truncations = _compare(env_id, 6, 40, seed=5, max_episode_steps=9, **loose)
    assert truncations > 0
    if loose:
        assert terminations > 0


@pytest.mark.parametrize("env_id", ["ContinuumFitSynthetic-v0", "ContinuumFitNoisy-v0"])
def test_vector_env_matches_sync_with_random_starts(env_id, fake_v0):
    # autoresets draw start coefficients (and sensor readings) from every sub-env's generator
    terminations, truncations = _compare(
        env_id, 5, 30, seed=3, max_episode_steps=7, success_atol=0.6, start="random"
    )
    assert terminations + truncations > 0


def test_bad_actions_change_nothing():
    """A rejected step, with or without pending autoresets, leaves every sub-env as it was."""
    kwargs = {"num_envs": 5, "vectorization_mode": "vector_entry_point", "max_episode_steps": 3}
    vec = gym.make_vec("ContinuumFitSynthetic-v0", **kwargs)
    twin = gym.make_vec("ContinuumFitSynthetic-v0", **kwargs)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (5, 6)).astype(np.float32)
    mask = np.array([True, False, True, False, False])
    for env in (vec, twin):  # sub-envs 0 and 2 one step behind the others
        env.reset(seed=1)
        env.step(actions)
        env.reset(options={"reset_mask": mask.copy()})
    bad = np.zeros((5, 6), np.float32)
    bad[2, 1] = 1.5
    rejected_with_resets = 0
    for t in range(9):
        pending = vec.unwrapped._autoreset.copy()
        if not pending[2]:  # an autoresetting sub-env ignores its action
            with pytest.raises(ValueError, match=r"actions\[2, 1\] must be in \[-1, 1\]"):
                vec.step(bad)
            rejected_with_resets += bool(pending.any())
        actions = rng.uniform(-1, 1, (5, 6)).astype(np.float32)
        assert_same(vec.step(actions), twin.step(actions), f"step {t}")
    assert rejected_with_resets >= 2


def test_vector_env_matches_sync_over_the_registered_budget():
    terminations, truncations = _compare("ContinuumFitSynthetic-v0", 64, 205, seed=11)
    assert terminations + truncations == 64  # every sub-env ended once by step 200


def test_threads_do_not_change_results():
    outs = []
    for threads in (1, 2):
        vec = gym.make_vec(
            "ContinuumFitSynthetic-v0",
            num_envs=40,
            vectorization_mode="vector_entry_point",
            num_threads=threads,
        )
        assert vec.unwrapped._batch.n_chunks == min(threads, _core.numba.config.NUMBA_NUM_THREADS)
        rng = np.random.default_rng(0)
        run = [vec.reset(seed=2)[0]]
        for _ in range(20):
            run.append(vec.step(rng.uniform(-1, 1, (40, 6)))[0])
        outs.append(np.array(run))
    np.testing.assert_array_equal(outs[0], outs[1])


def test_reset_mask_and_per_env_targets():
    kwargs = {"num_envs": 4}
    vec = gym.make_vec(
        "ContinuumFitSynthetic-v0", vectorization_mode="vector_entry_point", **kwargs
    )
    sync = gym.make_vec("ContinuumFitSynthetic-v0", vectorization_mode="sync", **kwargs)
    assert_same(vec.reset(seed=0), sync.reset(seed=0), "reset")
    actions = np.full((4, 6), 0.5, np.float32)
    assert_same(vec.step(actions), sync.step(actions), "step")
    mask = np.array([True, False, True, False])
    out_v = vec.reset(options={"reset_mask": mask.copy(), "target_index": 3})
    out_s = sync.reset(options={"reset_mask": mask.copy(), "target_index": 3})
    assert_same(out_v, out_s, "masked reset")
    assert list(out_v[1]["_target_index"]) == list(mask)
    _, info = vec.reset(options={"target_index": [0, 1, 2, 3]})
    assert list(info["target_index"]) == [0, 1, 2, 3]


def test_vector_bad_input():
    vec = gym.make_vec(
        "ContinuumFitSynthetic-v0", num_envs=3, vectorization_mode="vector_entry_point"
    )
    vec.reset(seed=0)
    with pytest.raises(ValueError, match=r"actions must have shape \(3, 6\)"):
        vec.step(np.zeros((3, 5)))
    bad = np.zeros((3, 6))
    bad[1, 4] = np.nan
    with pytest.raises(ValueError, match=r"actions\[1, 4\] must be finite"):
        vec.step(bad)
    with pytest.raises(ValueError, match="unknown reset option"):
        vec.reset(options={"bogus": 1})
    with pytest.raises(ValueError, match=r"must be one index or 3 indices"):
        vec.reset(options={"target_index": [0, 1]})
    with pytest.raises(ValueError, match=r"unknown ContinuumFitEnv argument\(s\) \['noise'\]"):
        gym.make_vec("ContinuumFitSynthetic-v0", vectorization_mode="vector_entry_point", noise=1)
    with pytest.raises(ValueError, match="num_threads"):
        ContinuumFitVectorEnv(2, task="synthetic", num_threads=0)


def test_step_info_layout():
    vec = gym.make_vec(
        "ContinuumFitSynthetic-v0", num_envs=3, vectorization_mode="vector_entry_point"
    )
    vec.reset(seed=0)
    _, rewards, _, _, info = vec.step(np.zeros((3, 6), np.float32))
    assert list(info) == [name for key in _core.INFO_KEYS for name in (key, f"_{key}")]
    mask = info["_mse1"]
    assert mask.all() and not mask.flags.writeable  # one shared, read-only all-true mask
    with pytest.raises(ValueError, match="read-only"):
        mask[0] = False
    np.testing.assert_array_equal(rewards, -(info["mse1"] + info["mse2"]))


def test_gymnasium_vector_wrappers_work():
    from gymnasium.wrappers.vector import DictInfoToList, NormalizeReward, RecordEpisodeStatistics

    vec = gym.make_vec(
        "ContinuumFitSynthetic-v0",
        num_envs=4,
        vectorization_mode="vector_entry_point",
        max_episode_steps=5,
    )
    env = DictInfoToList(RecordEpisodeStatistics(NormalizeReward(vec)))
    env.reset(seed=0)
    for _ in range(5):
        *_, truncated, infos = env.step(np.zeros((4, 6), np.float32))
    assert truncated.all() and len(infos) == 4
    assert all(info["episode"]["l"] == 5 and info["evaluations"] == 5 for info in infos)


def test_actions_of_any_real_dtype_and_layout():
    kwargs = {"num_envs": 3, "vectorization_mode": "vector_entry_point"}
    vec = gym.make_vec("ContinuumFitSynthetic-v0", **kwargs)
    twin = gym.make_vec("ContinuumFitSynthetic-v0", **kwargs)
    vec.reset(seed=0), twin.reset(seed=0)
    a = np.random.default_rng(0).uniform(-1, 1, (6, 3)).astype(np.float32)
    for actions in (a.T, a.T.astype(np.float16), a.T.tolist(), a.T.astype(">f4")):
        reference = np.asarray(actions, dtype=np.float64)  # every dtype converts exactly
        assert_same(vec.step(actions), twin.step(reference), str(np.asarray(actions).dtype))


_CACHED_ROLLOUT = """
import gymnasium as gym, numpy as np, contirob_gym
rng = np.random.default_rng(0)
out = []
for threads in (1, 2):
    vec = gym.make_vec("ContinuumFitSynthetic-v0", num_envs=40, max_episode_steps=4,
                       vectorization_mode="vector_entry_point", num_threads=threads)
    vec.reset(seed=0)
    out += [vec.step(rng.uniform(-1, 1, (40, 6)))[1].sum() for _ in range(9)]
env = gym.make("ContinuumFitSynthetic-v0")
env.reset(seed=0)
out.append(env.step(np.zeros(6, np.float32))[1])
print(repr(out))
"""


@pytest.mark.slow
def test_rollouts_from_a_warm_numba_cache(tmp_path):
    """The second process loads every kernel from numba's disk cache and gets the same numbers
    (a cached function calling a parallel one can crash there, numba issue #8578). About 20 s:
    the first process compiles everything."""
    import os
    import subprocess
    import sys

    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    runs = [
        subprocess.run(
            [sys.executable, "-c", _CACHED_ROLLOUT], env=env, capture_output=True, text=True
        )
        for _ in range(2)
    ]
    for run in runs:
        assert run.returncode == 0, run.stderr[-2000:]
    assert runs[0].stdout == runs[1].stdout
    assert any(tmp_path.rglob("*.nbc"))
