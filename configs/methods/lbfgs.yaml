# torch L-BFGS with the strong-Wolfe line search on MSE1 + MSE2 with the analytic gradient
# (information class gradient), restarting uniformly in the box after convergence.
method: lbfgs
settings:
  history_size: 10
  max_iter: 100
  tolerance_grad: 1.0e-14
  tolerance_change: 1.0e-16
  restarts: true
