# torch Adam on MSE1 + MSE2 with the analytic gradient 2 J^T r (information class gradient).
method: adam
settings:
  lr: 0.02
  beta1: 0.9
  beta2: 0.999
