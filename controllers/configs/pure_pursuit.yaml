# Tuned by `bridgead tune --controller pure_pursuit --trials 30 --budget-s 100 --seed 3`; figures under `tuned`.
kind: pure_pursuit
dt: 0.05
lookahead_min_m: 1.4856847078550361
lookahead_gain_s: 0.23667252935337657
latency_comp_s: 0.0010000000000000002
speed:
  kp: 3.8748754109564834
  preview_s: 0.3
  ki: 0.1
  kd: 0.0
  k_station: 0.7958911351576028
  feedforward: false
  integral_limit: 3.0
tuned:
  objective: mean over maneuvers of lateral_rms_m + 0.1 speed_rms_mps + 0.005 steer_rate_peak_radps
    + fallback fraction
  objective_value: 0.021799248541621817
  initial_objective_value: 0.025691081977966317
  trials: 25
  seed: 3
  budget_s: 100.0
  wall_s: 102.50973139999996
  maneuvers:
    double_lane_change@15:
      lateral_rms_m: 0.01993172340341865
      lateral_max_m: 0.07832979792363244
      heading_rms_rad: 0.006567854110560568
      speed_rms_mps: 0.023406949989257107
      steer_rate_peak_radps: 0.48032436259003874
      fallback_steps: 0
      steps: 174
      solve_ms_p50: 0.1483110002027388
    slalom@12:
      lateral_rms_m: 0.03172610159706405
      lateral_max_m: 0.1114905400423684
      heading_rms_rad: 0.011293937182459805
      speed_rms_mps: 0.04135617251900003
      steer_rate_peak_radps: 0.794710210451754
      fallback_steps: 0
      steps: 387
      solve_ms_p50: 0.19602200018198346
    stop_and_go@10:
      lateral_rms_m: 1.5566657716645475e-17
      lateral_max_m: 6.928524685213762e-17
      heading_rms_rad: 0.0
      speed_rms_mps: 0.06464235582042269
      steer_rate_peak_radps: 3.479201572289259e-15
      fallback_steps: 0
      steps: 540
      solve_ms_p50: 0.2593070000784792
    curve@15:
      lateral_rms_m: 0.014037878853454935
      lateral_max_m: 0.02503532945478426
      heading_rms_rad: 0.0029363498738865248
      speed_rms_mps: 0.01681163484766905
      steer_rate_peak_radps: 0.14245501973754626
      fallback_steps: 0
      steps: 178
      solve_ms_p50: 0.24764899990259437
    hard_stop@15:
      lateral_rms_m: 1.2100387970696745e-16
      lateral_max_m: 4.0938753228655227e-16
      heading_rms_rad: 0.0
      speed_rms_mps: 0.21591379572639688
      steer_rate_peak_radps: 5.586624197296517e-15
      fallback_steps: 0
      steps: 130
      solve_ms_p50: 0.3023810002105165
