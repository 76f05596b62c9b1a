"""stable-baselines3 PPO trains for a few thousand steps on every registered id (API check)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from contirob_gym.envs import ENV_IDS

PPO = pytest.importorskip("stable_baselines3").PPO


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_ppo_trains_a_few_rollouts(env_id, fake_v0):
    import torch

    torch.set_num_threads(1)
    env = gym.make(env_id)
    model = PPO("MlpPolicy", env, n_steps=512, batch_size=128, n_epochs=2, seed=0, device="cpu")
    model.learn(total_timesteps=3072)  # six rollouts, fifteen episodes of the paper's budget
    assert model.num_timesteps >= 3072
    obs, _ = env.reset(seed=0)
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == env.action_space.shape and np.all(np.abs(action) <= 1)
    _, reward, *_ = env.step(action)
    assert np.isfinite(reward) and reward <= 0
