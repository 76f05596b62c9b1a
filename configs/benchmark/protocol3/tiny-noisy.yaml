# A tiny protocol-3 run on the noisy task (isolated trials): 3 test shapes, budget 200 read at the
# rungs 20 and 200, one seed. Random search and Gauss-Newton (budgeted at every rung), the
# nearest-neighbour look-up (amortised: its label cost goes on the page) and CMA-ES tuned on
# noisy/val at 200 evaluations (shown at that rung only). For end-to-end checks of the
# seen-objective curve (optimisation scored on the reading at every rung), the estimation
# columns and the protocol-3 board; finishes in about a minute.
name: protocol3-tiny-noisy
description: protocol 3, task noisy, 3 targets, budget 200, random, Gauss-Newton, nearest neighbour, CMA-ES tuned
protocol: 3
task: noisy
split: test
targets: 3
repeats: 1
seed: 0
budget: 200
budgets: [20, 200]
methods:
  - {config: ../../methods/random.yaml, label: random}
  - {config: ../../methods/gauss-newton.yaml, label: gauss-newton}
  - {config: ../../methods/nearest-neighbour-noisy.yaml, label: nearest-neighbour}
  - {config: ../../methods/tuned/noisy/cmaes.yaml, label: cmaes-tuned}
