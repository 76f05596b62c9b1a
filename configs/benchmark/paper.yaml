# The paper benchmark: every test shape of dataset v0 (one-segment robot), the paper's budget of
# 200 evaluations, 5 seeds, every method. Leaderboards read this run.
name: paper
description: every method on every v0 test shape at the paper's budget of 200 evaluations
task: paper
protocol: 1
split: test
targets: all
repeats: 5
seed: 0
budget: 200
methods:
  - random
  - nsga2-paper
  - nsga2
  - cmaes
  - nelder-mead
  - differential-evolution
  - least-squares
  - ppo   # needs configs/methods/ppo.model.zip: contirob train ppo configs/methods/ppo.yaml
