# scipy least_squares (trust-region reflective) on the 27 residuals at the benchmark budget, with
# 2-point finite differences whose every probe is a counted evaluation; from the straight rod,
# restarting from deterministic Sobol starts after convergence (information class residual).
method: least-squares-fd
settings:
  tol: 1.0e-12
  diff_step: null
  restarts: true
