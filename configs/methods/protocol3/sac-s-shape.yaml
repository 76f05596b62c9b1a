# stable-baselines3 SAC acting in ContinuumFitPhysical-v1 (protocol 3: the task's physical box and
# its sensing; one env step = one evaluation), trained on task s-shape's train split only, three
# independent training seeds (one model each; a trial's repeat r acts with model r):
#   contirob train sac configs/methods/protocol3/sac-s-shape.yaml
# Keywords: SB3's SAC defaults, which rl-baselines3-zoo keeps for its low-dimensional
# continuous-control envs (Pendulum-v1: MlpPolicy, net_arch [256, 256], 20,000 steps; MuJoCo:
# the defaults, learning_starts 10,000 of 1 M), learning_starts SB3's 100.
# Training length: 16000 env steps (80 episodes of 200 steps), about 9.2 min per model on one
# core (the trainer ran at 29 env steps per CPU second on this task, measured on the shared
# 2-core machine: one gradient step of batch 256 per env step).
method: sac
description: SB3 SAC (protocol 3), deterministic policy, 3 training seeds, task s-shape
settings:
  task: s-shape
  protocol: 3
  models: [sac-s-shape.seed0.zip, sac-s-shape.seed1.zip, sac-s-shape.seed2.zip]
  max_step: 0.2
  start: zeros
  deterministic: true
train:
  total_timesteps: 16000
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
