# Tuned by `bridgead tune --controller stanley --trials 30 --budget-s 150 --seed 2`; figures under `tuned`.
kind: stanley
dt: 0.05
k_gain: 0.38576049479317837
k_soft_mps: 0.3678230461305111
k_yaw_rate: 0.004553985721229703
curvature_feedforward: true
latency_comp_s: 0.0010627879580385107
speed:
  kp: 4.678156422414537
  preview_s: 0.3
  ki: 0.1
  kd: 0.0
  k_station: 1.8896507768320205
  feedforward: false
  integral_limit: 3.0
tuned:
  objective: mean over maneuvers of lateral_rms_m + 0.1 speed_rms_mps + 0.005 steer_rate_peak_radps
    + fallback fraction
  objective_value: 0.09301513005649924
  initial_objective_value: 0.12586547203710383
  trials: 23
  seed: 2
  budget_s: 150.0
  wall_s: 150.33857729200008
  maneuvers:
    double_lane_change@15:
      lateral_rms_m: 0.11448098406089886
      lateral_max_m: 0.3042687780482043
      heading_rms_rad: 0.025684970089756558
      speed_rms_mps: 0.039217693111456634
      steer_rate_peak_radps: 0.7833918632692716
      fallback_steps: 0
      steps: 174
      solve_ms_p50: 0.21291699999892444
    slalom@12:
      lateral_rms_m: 0.23671933099343362
      lateral_max_m: 0.7003038650947438
      heading_rms_rad: 0.051299597833841214
      speed_rms_mps: 0.06910154611060816
      steer_rate_peak_radps: 0.7960272109281744
      fallback_steps: 0
      steps: 387
      solve_ms_p50: 0.2633220001371228
    stop_and_go@10:
      lateral_rms_m: 1.627170550809555e-14
      lateral_max_m: 7.103672894623396e-14
      heading_rms_rad: 3.765410192504862e-15
      speed_rms_mps: 0.0853739106113952
      steer_rate_peak_radps: 3.1632237680816905e-12
      fallback_steps: 0
      steps: 540
      solve_ms_p50: 0.25302699987150845
    curve@15:
      lateral_rms_m: 0.05341287398588218
      lateral_max_m: 0.12723420449771328
      heading_rms_rad: 0.01022535185160046
      speed_rms_mps: 0.02431108298721376
      steer_rate_peak_radps: 0.7269156508158092
      fallback_steps: 0
      steps: 178
      solve_ms_p50: 0.2915139998549421
    hard_stop@15:
      lateral_rms_m: 5.228569655966289e-16
      lateral_max_m: 7.364106815472343e-16
      heading_rms_rad: 5.35462975605028e-16
      speed_rms_mps: 0.27130364335110346
      steer_rate_peak_radps: 9.879676357269918e-13
      fallback_steps: 0
      steps: 130
      solve_ms_p50: 0.2677595000477595
