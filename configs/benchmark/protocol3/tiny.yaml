# A tiny protocol-3 run (isolated trials): two cheap methods on 2 test shapes of the paper
# task at budget 20, one seed. For end-to-end checks of isolation, the protocol-3 raw export
# and `contirob verify`; finishes in seconds.
name: protocol3-tiny
description: protocol 3, task paper, 2 targets, budget 20, random search and Gauss-Newton
protocol: 3
task: paper
split: test
targets: 2
repeats: 1
seed: 0
budgets: [20]
methods:
  - {config: ../../methods/random.yaml, label: random}
  - {config: ../../methods/gauss-newton.yaml, label: gauss-newton}
