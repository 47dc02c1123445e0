# Still air; the set-point jumps 1 m east and 0.5 m up at 5 s (a step response:
# overshoot and settling of each controller's outer loop). The metrics treat the
# step like any onset only when there is wind, so here recovery and the
# before/after split are null; look at error.png and position.png.
name: setpoint_step
description: "Hover at 1 m, set-point step of 1 m east and 0.5 m up at 5 s, still air, 20 s at 1 kHz"
vehicle_file: ../vehicles/f450.yaml
gains_file: ../controllers/gains.yaml
duration_s: 20.0
dt_s: 0.001
trajectory:
  type: step
  initial_position_m: [0.0, 0.0, 1.0]
  final_position_m: [1.0, 0.0, 1.5]
  step_time_s: 5.0
  yaw_rad: 0.0
metrics:
  transient_s: 2.0
  recovery_band_m: 0.05
  steady_state_window_s: 5.0
  divergence_error_m: 10.0
