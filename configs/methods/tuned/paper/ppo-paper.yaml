# PPO tuned on the val split of task paper (never test) by `contirob tune-ppo configs/methods/ppo-paper.yaml`:
# 6 Optuna TPE trials (seed 0), each a training of 100000 timesteps (1/10 of the full 1000000),
# scored by the mean log10(fitness / optimum) over 20 val targets at budget 200:
# default 5.8542, tuned 5.6587 (trial 1). Retrain at full length: contirob train ppo <this file>
method: ppo
description: SB3 PPO tuned on paper/val
settings:
  task: paper
  protocol: 2
  models:
  - ppo-paper-tuned.seed0.zip
  - ppo-paper-tuned.seed1.zip
  - ppo-paper-tuned.seed2.zip
  model: ppo-paper-tuned.seed0.zip
  max_step: 0.15993783676618298
  start: zeros
  deterministic: true
train:
  total_timesteps: 1000000
  n_envs: 8
  seed: 0
  learning_rate: 0.0006466422717414558
  n_steps: 128
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 4.9501595537331986e-05
  net_arch:
  - 64
  - 64
  torch_threads: 1
