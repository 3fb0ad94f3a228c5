# Starting point for tuning (hand-set lateral weight); replaced by the tuned file.
kind: mpc
dt: 0.05
horizon_steps: 20
step_s: 0.1
model: kinematic
integrator_substeps: 2
n_obstacle_rows: 0
sqp_iterations: 1
weights:
  lateral: 30.0
  longitudinal: 28.552454275795025
  heading: 11.265438868144182
  speed: 13.55334530456889
  steer: 0.20067130827953567
  accel: 0.1903101482904564
  steer_rate: 0.1975097106486624
  jerk: 0.01592863132885695
  terminal: 2.4294558204413725
osqp:
  eps_abs: 0.0001
  eps_rel: 0.0001
  max_iter: 200
  rho: 0.1
  adaptive_rho: true
  polish: false
ipopt_max_iter: 100
ipopt_tol: 1.0e-06
