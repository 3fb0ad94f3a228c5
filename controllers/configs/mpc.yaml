# Tuned by `bridgead tune --controller mpc --trials 40 --budget-s 240 --seed 1`; figures under `tuned`.
kind: mpc
dt: 0.05
horizon_steps: 20
step_s: 0.1
model: kinematic
integrator_substeps: 2
n_obstacle_rows: 0
sqp_iterations: 1
codegen: true
weights:
  lateral: 33.69593108288447
  longitudinal: 10.732036751891345
  heading: 5.49941478373736
  speed: 23.032512961585326
  steer: 0.3017284068810186
  accel: 0.12960729633158702
  steer_rate: 0.19738546124254797
  jerk: 0.02081059713599288
  terminal: 3.217838598843087
osqp:
  eps_abs: 0.0001
  eps_rel: 0.0001
  max_iter: 200
  rho: 0.1
  adaptive_rho: true
  polish: false
ipopt_max_iter: 100
ipopt_tol: 1.0e-06
tuned:
  objective: mean over maneuvers of lateral_rms_m + 0.1 speed_rms_mps + 0.005 steer_rate_peak_radps
    + fallback fraction
  objective_value: 0.01708104285370616
  initial_objective_value: 0.01714057886807812
  trials: 11
  seed: 1
  budget_s: 240.0
  wall_s: 240.52894402300012
  maneuvers:
    double_lane_change@15:
      lateral_rms_m: 0.015465227561193737
      lateral_max_m: 0.06430375948561534
      heading_rms_rad: 0.006852415630008586
      speed_rms_mps: 0.015350203142692602
      steer_rate_peak_radps: 0.6995011111243556
      fallback_steps: 0
      steps: 174
      solve_ms_p50: 0.7962165000208188
    slalom@12:
      lateral_rms_m: 0.0270423781713992
      lateral_max_m: 0.12498241740949523
      heading_rms_rad: 0.012519864919921348
      speed_rms_mps: 0.030786544677406748
      steer_rate_peak_radps: 0.7952073208256639
      fallback_steps: 0
      steps: 387
      solve_ms_p50: 0.7641490001333295
    stop_and_go@10:
      lateral_rms_m: 4.25046832253453e-15
      lateral_max_m: 1.4555988430033733e-14
      heading_rms_rad: 1.1378406915538665e-15
      speed_rms_mps: 0.04578689901885535
      steer_rate_peak_radps: 2.919340307076742e-13
      fallback_steps: 0
      steps: 540
      solve_ms_p50: 0.7297325000763522
    curve@15:
      lateral_rms_m: 0.008670440010706715
      lateral_max_m: 0.01805754198645808
      heading_rms_rad: 0.0026690733417275075
      speed_rms_mps: 0.0061069556499808424
      steer_rate_peak_radps: 0.2887817003143198
      fallback_steps: 0
      steps: 178
      solve_ms_p50: 0.5433294998056226
    hard_stop@15:
      lateral_rms_m: 1.0041411298719338e-16
      lateral_max_m: 8.138175431865221e-16
      heading_rms_rad: 0.0
      speed_rms_mps: 0.15506657615010053
      steer_rate_peak_radps: 4.6681941002670435e-15
      fallback_steps: 0
      steps: 130
      solve_ms_p50: 0.6945294999241014
