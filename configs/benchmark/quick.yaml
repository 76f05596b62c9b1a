# The quick benchmark: every method on 10 test shapes of dataset v0 (one-segment robot), 2 seeds,
# the paper's budget of 200 evaluations. Finishes in well under 2 minutes on 2 cores.
name: quick
description: quick check of every budgeted method and the least-squares reference
task: paper
split: test
targets: 10
repeats: 2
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
  - gauss-newton
  - adam
  - lbfgs
  - ppo   # trained by: contirob train ppo configs/methods/ppo.yaml
