# stable-baselines3 PPO acting in ContinuumFit-v1 (protocol 2: the task's physical box; one env
# step = one evaluation), trained on task s-shape's train split only, three independent training
# seeds (one model each; a trial's repeat r acts with model r):
#   contirob train ppo configs/methods/ppo-s-shape.yaml
# Its tuned variant: contirob tune-ppo configs/methods/ppo-s-shape.yaml (configs/methods/tuned/s-shape/).
method: ppo
description: SB3 PPO (protocol 2), deterministic policy, 3 training seeds, task s-shape
settings:
  task: s-shape
  protocol: 2
  models: [ppo-s-shape.seed0.zip, ppo-s-shape.seed1.zip, ppo-s-shape.seed2.zip]
  model: ppo-s-shape.seed0.zip
  max_step: 0.2
  start: zeros
  deterministic: true
train:
  total_timesteps: 1000000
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
