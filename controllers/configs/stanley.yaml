# Tuned by `bridgead tune --controller stanley --trials 30 --budget-s 100 --seed 3`; figures under `tuned`.
kind: stanley
dt: 0.05
k_gain: 0.38916608409981246
k_soft_mps: 1.019312572101311
k_yaw_rate: 0.004717596429610281
curvature_feedforward: true
latency_comp_s: 0.0010000000000000002
speed:
  kp: 3.194969412312949
  preview_s: 0.3
  ki: 0.1
  kd: 0.0
  k_station: 2.9469324235696095
  feedforward: false
  integral_limit: 3.0
tuned:
  objective: mean over maneuvers of lateral_rms_m + 0.1 speed_rms_mps + 0.005 steer_rate_peak_radps
    + fallback fraction
  objective_value: 0.09039495017822963
  initial_objective_value: 0.09301867946881787
  trials: 30
  seed: 3
  budget_s: 100.0
  wall_s: 99.20057416300006
  maneuvers:
    double_lane_change@15:
      lateral_rms_m: 0.1143465644422765
      lateral_max_m: 0.3023812596117339
      heading_rms_rad: 0.025790371318509135
      speed_rms_mps: 0.04307277791594321
      steer_rate_peak_radps: 0.7825741908731099
      fallback_steps: 0
      steps: 174
      solve_ms_p50: 0.2240040000742738
    slalom@12:
      lateral_rms_m: 0.23638162196739887
      lateral_max_m: 0.6854175043465295
      heading_rms_rad: 0.05112400309083852
      speed_rms_mps: 0.07082029302696781
      steer_rate_peak_radps: 0.7951589966386191
      fallback_steps: 0
      steps: 387
      solve_ms_p50: 0.22807999994256534
    stop_and_go@10:
      lateral_rms_m: 1.3543280491804404e-15
      lateral_max_m: 5.564347781647937e-15
      heading_rms_rad: 3.580361673049448e-16
      speed_rms_mps: 0.05184283136545007
      steer_rate_peak_radps: 7.611841392157926e-13
      fallback_steps: 0
      steps: 540
      solve_ms_p50: 0.1981000002615474
    curve@15:
      lateral_rms_m: 0.05339113817672489
      lateral_max_m: 0.12732970802944554
      heading_rms_rad: 0.010189427468161935
      speed_rms_mps: 0.022479728946502072
      steer_rate_peak_radps: 0.7258557618491343
      fallback_steps: 0
      steps: 178
      solve_ms_p50: 0.21184050001465948
    hard_stop@15:
      lateral_rms_m: 6.022112535293023e-16
      lateral_max_m: 1.0935059873822122e-15
      heading_rms_rad: 5.003115363325499e-16
      speed_rms_mps: 0.1751591843244933
      steer_rate_peak_radps: 4.3028564594737297e-13
      fallback_steps: 0
      steps: 130
      solve_ms_p50: 0.22175050003170327
