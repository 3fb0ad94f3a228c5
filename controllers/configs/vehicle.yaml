# Identified on the car by `bridgead tune --identify`; see provenance.
wheelbase_m: 2.7007391567996604
understeer_s2pm: 4.923067983477097e-06
steer_tau_s: 0.075
accel_tau_s: 0.0
accel_gain: 1.0000000000000002
max_steer_rad: 0.5999958001785904
max_steer_rate_radps: 0.7999753400640575
max_accel_mps2: 3.9988275416378523
max_decel_mps2: 8.488512611516727
max_jerk_mps3: 20.0
mass_kg: 1500.0
yaw_inertia_kgm2: 2600.0
cg_to_front_m: 1.1500000000000001
cornering_front_npr: 1046664.4982984653
cornering_rear_npr: 725023.490579286
provenance:
  method: 'controllers.identification.identify_vehicle: steering steps (rate limit,
    angle limit, lag), acceleration steps (lag, gain, full-brake and full-drive plateaus),
    steady-state cornering at 6/10/14/18 m/s (L + K v^2 fit, cornering stiffness from
    axle forces); mass, yaw inertia and CG position from the car''s data sheet; jerk
    limit a design choice; max_decel = 0.9 x measured full braking'
  command: bridgead tune --identify --out controllers/configs/vehicle.yaml
  source: mujoco car on the straight world
  date: '2026-12-13'
  fit:
    steer_fit_rms_rad: 0.0031565207788484396
    accel_fit_rms_mps: 0.0028054938201541534
    wheelbase_fit_rms_m: 5.276674117296357e-05
    measured_full_brake_mps2: 9.43168067946303
    measured_full_drive_mps2_at_8mps: 3.9988275416378523
    cornering_points:
    - v: 5.995124387197558
      vy: -0.026380573556877618
      r: 0.4161961644023888
      delta: 0.1853481383053277
    - v: 9.996081791023089
      vy: -0.02638839118344394
      r: 0.24978629463528385
      delta: 0.06739814661623379
    - v: 13.996375713854773
      vy: -0.026389072325173447
      r: 0.17841049648560867
      delta: 0.0344256150871902
    - v: 17.996352204284342
      vy: -0.02638648245809784
      r: 0.13874635049408643
      delta: 0.020830799906152324
