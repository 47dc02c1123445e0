# Hover at 1 m in still air, hit by one "1 - cosine" gust (MIL-F-8785C shape):
# 6 m/s peak along +x (east), starting at 10 s and lasting 2 s. The gust's peak
# equals the paper's wind step, but it is gone again after 2 s: this shows how
# each controller rejects a short disturbance rather than a lasting one.
name: hover_gust
description: "Hover at 1 m, 1-cosine gust of 6 m/s peak along +x from 10 s to 12 s, 30 s at 1 kHz"
vehicle_file: ../vehicles/f450.yaml
gains_file: ../controllers/gains.yaml
duration_s: 30.0
dt_s: 0.001
trajectory:
  type: hover
  position_m: [0.0, 0.0, 1.0]
  yaw_rad: 0.0
wind:
  model: gust
  base_velocity_mps: [0.0, 0.0, 0.0]
  onset_s: 10.0
  duration_s: 2.0
  peak_velocity_mps: [6.0, 0.0, 0.0]
metrics:
  transient_s: 5.0
  recovery_band_m: 0.05     # a hover should be held tighter than the spiral
  steady_state_window_s: 5.0
  divergence_error_m: 10.0
