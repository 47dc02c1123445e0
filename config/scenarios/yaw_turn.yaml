# A turning heading at a flight stack's control rate: hover at 1 m in a steady
# 3 m/s wind from the west, the vehicle starting at 90 degrees (north), the
# reference heading starting at 0 and turning at 0.3 rad/s, stepped by -90 degrees at
# 12 s. The controllers run at 250 Hz against the 1 kHz physics, their command
# held in between (zero-order hold).
name: yaw_turn
description: "Hover at 1 m in 3 m/s wind, start heading 90 deg, heading turning 0.3 rad/s and stepping -90 deg at 12 s, control 250 Hz, 20 s at 1 kHz"
vehicle_file: ../vehicles/f450.yaml
gains_file: ../controllers/gains.yaml
duration_s: 20.0
dt_s: 0.001
control_rate_hz: 250.0
initial_yaw_rad: 1.5707963267948966
trajectory:
  type: hover
  position_m: [0.0, 0.0, 1.0]
  yaw_rad: 0.0
  yaw_rate_radps: 0.3
  yaw_steps:
    - {time_s: 12.0, change_rad: -1.5707963267948966}
wind:
  model: constant
  velocity_mps: [3.0, 0.0, 0.0]
metrics:
  transient_s: 5.0
  recovery_band_m: 0.05
  steady_state_window_s: 5.0
  divergence_error_m: 10.0
