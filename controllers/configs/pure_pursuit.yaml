# Tuned by `bridgead tune --controller pure_pursuit --trials 30 --budget-s 150 --seed 0`; figures under `tuned`.
kind: pure_pursuit
dt: 0.05
lookahead_min_m: 1.8782797569616838
lookahead_gain_s: 0.17724097013301718
latency_comp_s: 0.0010000000000000002
speed:
  kp: 2.1811631476974513
  preview_s: 0.3
  ki: 0.1
  kd: 0.0
  k_station: 0.8972582179737687
  feedforward: false
  integral_limit: 3.0
tuned:
  objective: mean over maneuvers of lateral_rms_m + 0.1 speed_rms_mps + 0.005 steer_rate_peak_radps
    + fallback fraction
  objective_value: 0.025684560905649346
  initial_objective_value: 0.15118206026981268
  trials: 14
  seed: 0
  budget_s: 150.0
  wall_s: 152.2472991349996
  maneuvers:
    double_lane_change@15:
      lateral_rms_m: 0.016450156973760097
      lateral_max_m: 0.069904227051408
      heading_rms_rad: 0.007230202185685115
      speed_rms_mps: 0.02412179751365725
      steer_rate_peak_radps: 0.6260916342911773
      fallback_steps: 0
      steps: 174
      solve_ms_p50: 0.24744799998188682
    slalom@12:
      lateral_rms_m: 0.033479047905432865
      lateral_max_m: 0.18344104126117053
      heading_rms_rad: 0.013644852681489492
      speed_rms_mps: 0.049845263363131755
      steer_rate_peak_radps: 0.7961119508455841
      fallback_steps: 0
      steps: 387
      solve_ms_p50: 0.21251699990898487
    stop_and_go@10:
      lateral_rms_m: 2.2748287351057514e-17
      lateral_max_m: 1.3163478710764527e-16
      heading_rms_rad: 0.0
      speed_rms_mps: 0.13630553997163206
      steer_rate_peak_radps: 3.1598399618963176e-15
      fallback_steps: 0
      steps: 540
      solve_ms_p50: 0.25007750036820653
    curve@15:
      lateral_rms_m: 0.012379495725119911
      lateral_max_m: 0.024281617778415202
      heading_rms_rad: 0.0028989899442128384
      speed_rms_mps: 0.012443988856238312
      steer_rate_peak_radps: 0.16863626349739264
      fallback_steps: 0
      steps: 178
      solve_ms_p50: 0.2206789999945613
    hard_stop@15:
      lateral_rms_m: 2.8166776530649204e-16
      lateral_max_m: 9.867218826741987e-16
      heading_rms_rad: 5.508248727768381e-17
      speed_rms_mps: 0.358882457102967
      steer_rate_peak_radps: 2.2095289306110574e-14
      fallback_steps: 0
      steps: 130
      solve_ms_p50: 0.26141450007344247
