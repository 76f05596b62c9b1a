# The paper benchmark's protocol on the synthetic task (known optimum 0): every synthetic test
# shape, budget 200, 5 seeds, every method. Runs before dataset v0 exists; times the paper config.
name: paper-synthetic
description: the paper protocol on the synthetic task (every test shape, budget 200, 5 seeds)
task: synthetic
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
  - ppo-synthetic
