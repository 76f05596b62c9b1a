# Levenberg-Marquardt on the 27 residuals with the analytic Jacobian (information class gradient:
# each Jacobian costs JACOBIAN_COST evaluations), from the straight rod, restarting uniformly in
# the box after convergence.
method: gauss-newton
settings:
  lambda0: 1.0e-3
  ftol: 1.0e-15
  xtol: 1.0e-12
  restarts: true
