# Tuned by `bridgead tune --controller mpc --trials 30 --budget-s 150 --seed 3`; figures under `tuned`.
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
  lateral: 46.31331017199817
  longitudinal: 10.355368716317
  heading: 9.749894179959561
  speed: 100.00000000000004
  steer: 0.1246924578085139
  accel: 0.04298808369494696
  steer_rate: 0.14934739011729067
  jerk: 0.052131306329982155
  terminal: 19.999999999999996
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
  objective_value: 0.016240688564559964
  initial_objective_value: 0.016611960652509864
  trials: 29
  seed: 3
  budget_s: 150.0
  wall_s: 153.50052438400007
  maneuvers:
    double_lane_change@15:
      lateral_rms_m: 0.013677225946298983
      lateral_max_m: 0.06172554436162016
      heading_rms_rad: 0.006671525508269903
      speed_rms_mps: 0.022643787129241442
      steer_rate_peak_radps: 0.6786713559926568
      fallback_steps: 0
      steps: 174
      solve_ms_p50: 0.5166745002043172
    slalom@12:
      lateral_rms_m: 0.023421699441726396
      lateral_max_m: 0.09020012804205017
      heading_rms_rad: 0.012879334207197472
      speed_rms_mps: 0.04315157917798405
      steer_rate_peak_radps: 0.7898839231305286
      fallback_steps: 0
      steps: 387
      solve_ms_p50: 0.507736000145087
    stop_and_go@10:
      lateral_rms_m: 4.51943956943192e-18
      lateral_max_m: 2.1888552701775346e-17
      heading_rms_rad: 0.0
      speed_rms_mps: 0.0427389977904859
      steer_rate_peak_radps: 2.012074225887525e-15
      fallback_steps: 0
      steps: 540
      solve_ms_p50: 0.4075719998581917
    curve@15:
      lateral_rms_m: 0.009140587975724833
      lateral_max_m: 0.020637843661757378
      heading_rms_rad: 0.003081968174501114
      speed_rms_mps: 0.00939515616260247
      steer_rate_peak_radps: 0.3315319432998025
      fallback_steps: 0
      steps: 178
      solve_ms_p50: 0.4684680000082153
    hard_stop@15:
      lateral_rms_m: 2.4411194922365178e-17
      lateral_max_m: 1.1254712270324925e-16
      heading_rms_rad: 0.0
      speed_rms_mps: 0.14170541320903224
      steer_rate_peak_radps: 5.104698860653609e-15
      fallback_steps: 0
      steps: 130
      solve_ms_p50: 0.41510350024509535
