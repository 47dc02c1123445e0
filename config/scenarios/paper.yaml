# The paper's experiment (section 4): the F450 of Table 1 tracking a spiral, the
# wind speed stepping from 0 to 6 m/s at t = 25 s (a Simulink Step block), 60 s.
# The paper gives neither the spiral's parameters nor the wind's direction: the
# values below are ours (docs/paper-errata.md).
name: paper
description: "Spiral, wind step 0 -> 6 m/s along +x at 25 s, 60 s at 1 kHz"
vehicle_file: ../vehicles/f450.yaml
gains_file: ../controllers/gains.yaml
duration_s: 60.0
dt_s: 0.001
trajectory:
  type: spiral
  center_m: [0.0, 0.0, 1.0]
  radius_m: 2.0
  angular_rate_radps: 0.3141592653589793   # one turn every 20 s: 0.63 m/s
  climb_rate_mps: 0.1
  yaw_rad: 0.0
wind:
  model: step
  onset_s: 25.0
  initial_speed_mps: 0.0
  final_speed_mps: 6.0
  direction: [1.0, 0.0, 0.0]   # air moving toward +x (east)
metrics:
  transient_s: 5.0
  recovery_band_m: 0.1
  steady_state_window_s: 5.0
  divergence_error_m: 10.0
