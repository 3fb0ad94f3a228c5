# Starting point for tuning; replaced by the tuned file.
kind: stanley
dt: 0.05
k_gain: 0.5
k_soft_mps: 1.0
k_yaw_rate: 0.05
latency_comp_s: 0.0010000000000000002
speed:
  kp: 1.5
  preview_s: 0.3
  ki: 0.1
  kd: 0.0
  k_station: 0.5
  feedforward: false
  integral_limit: 3.0
