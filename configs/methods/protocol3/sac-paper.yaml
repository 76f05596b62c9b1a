# stable-baselines3 SAC acting in ContinuumFitPhysical-v1 (protocol 3: the task's physical box and
# its sensing; one env step = one evaluation), trained on task paper's train split only, three
# independent training seeds (one model each; a trial's repeat r acts with model r):
#   contirob train sac configs/methods/protocol3/sac-paper.yaml
# Keywords: SB3's SAC defaults, which rl-baselines3-zoo keeps for its low-dimensional
# continuous-control envs (Pendulum-v1: MlpPolicy, net_arch [256, 256], 20,000 steps; MuJoCo:
# the defaults, learning_starts 10,000 of 1 M), learning_starts SB3's 100.
# Training length: 20000 env steps (100 episodes of 200 steps), about 9.5 min per model on one
# core (the trainer ran at 35 env steps per CPU second on this task, measured on the shared
# 2-core machine: one gradient step of batch 256 per env step).
method: sac
description: SB3 SAC (protocol 3), deterministic policy, 3 training seeds, task paper
settings:
  task: paper
  protocol: 3
  models: [sac-paper.seed0.zip, sac-paper.seed1.zip, sac-paper.seed2.zip]
  max_step: 0.2
  start: zeros
  deterministic: true
train:
  total_timesteps: 20000
  n_envs: 1
  seed: 0
  learning_rate: 0.0003
  buffer_size: 1000000
  learning_starts: 100
  batch_size: 256
  tau: 0.005
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  ent_coef: auto
  net_arch: [256, 256]
  torch_threads: 1
  curve_every: 1000
