# The quick benchmark (protocol 2): every method on 10 test shapes of dataset v0 (one-segment
# robot, the paper task's physical box), 2 seeds, the budget ladder 20/50/200 read off one
# best-so-far curve per trial. Finishes in well under 2 minutes on 2 cores.
name: quick
description: quick check of every method class and the least-squares reference (protocol 2)
protocol: 2
task: paper
split: test
targets: 10
repeats: 2
seed: 0
budgets: [20, 50, 200]
methods:
  - random
  - nsga2-paper
  - nsga2
  - cmaes
  - nelder-mead
  - differential-evolution
  - least-squares-fd
  - gauss-newton
  - adam
  - lbfgs
  - nearest-neighbour
  - regressor
  - ppo-paper
  - least-squares
