# A fast reference: the paper's spiral flown in 8 s a turn instead of 20 s
# (1.57 m/s, 1.2 m/s^2 of centripetal acceleration), the heading turning at
# 0.2 rad/s, in still air (the sweeps add their wind). 60 s at 1 kHz.
name: fast_spiral
description: "Spiral of radius 2 m, one turn every 8 s, heading turning 0.2 rad/s, still air, 60 s at 1 kHz"
vehicle_file: ../vehicles/f450.yaml
gains_file: ../controllers/gains.yaml
duration_s: 60.0
dt_s: 0.001
trajectory:
  type: spiral
  center_m: [0.0, 0.0, 1.0]
  radius_m: 2.0
  angular_rate_radps: 0.7853981633974483   # one turn every 8 s
  climb_rate_mps: 0.05
  yaw_rad: 0.0
  yaw_rate_radps: 0.2
metrics:
  transient_s: 5.0
  recovery_band_m: 0.1
  steady_state_window_s: 5.0
  divergence_error_m: 10.0
