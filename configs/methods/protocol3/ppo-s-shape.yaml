# stable-baselines3 PPO acting in ContinuumFitPhysical-v1 (protocol 3: the task's physical box and
# its sensing; one env step = one evaluation), trained on task s-shape's train split only, three
# independent training seeds (one model each; a trial's repeat r acts with model r):
#   contirob train ppo configs/methods/protocol3/ppo-s-shape.yaml
# Training length: 600000 env steps, about 8.6 min per model on one core (the trainer ran at
# 1164 env steps per CPU second on this task, measured on the shared 2-core machine). The
# keywords are protocol 2's PPO (configs/methods/ppo-s-shape.yaml), tuned only through
# 'contirob tune' on val.
method: ppo
description: SB3 PPO (protocol 3), deterministic policy, 3 training seeds, task s-shape
settings:
  task: s-shape
  protocol: 3
  models: [ppo-s-shape.seed0.zip, ppo-s-shape.seed1.zip, ppo-s-shape.seed2.zip]
  model: ppo-s-shape.seed0.zip
  max_step: 0.2
  start: zeros
  deterministic: true
train:
  total_timesteps: 600000
  n_envs: 8
  seed: 0
  learning_rate: 0.0003
  n_steps: 256
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  net_arch: [64, 64]
  torch_threads: 1
