# Hover at 1 m in a steady wind of 5 m/s from the south-west (air moving toward
# +x and +y), present from t = 0. The onset is therefore 0 s: there is no
# "before the disturbance" (its RMSE is null), and the steady-state error shows
# which controllers reject a constant force (those with integral action).
name: hover_constant_wind
description: "Hover at 1 m in constant wind [4, 3, 0] m/s (5 m/s) from t = 0, 30 s at 1 kHz"
vehicle_file: ../vehicles/f450.yaml
gains_file: ../controllers/gains.yaml
duration_s: 30.0
dt_s: 0.001
trajectory:
  type: hover
  position_m: [0.0, 0.0, 1.0]
  yaw_rad: 0.0
wind:
  model: constant
  velocity_mps: [4.0, 3.0, 0.0]
metrics:
  transient_s: 5.0
  recovery_band_m: 0.05
  steady_state_window_s: 5.0
  divergence_error_m: 10.0
