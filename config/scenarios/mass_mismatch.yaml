# Model mismatch, the classic test of backstepping: the vehicle weighs 2.3 kg
# (a 0.3 kg payload), the controllers believe the 2.0 kg of f450.yaml. Hover at
# 1 m in still air. Plain backstepping has no integral and sags by
# g (m / m_c - 1) / (1 + c7 c8) = 0.147 m; PID and integral backstepping do not.
name: mass_mismatch
description: "Hover at 1 m, vehicle 2.3 kg, controllers assume 2.0 kg, still air, 20 s at 1 kHz"
vehicle_file: ../vehicles/f450_heavy.yaml
gains_file: ../controllers/gains.yaml
duration_s: 20.0
dt_s: 0.001
controller_model:
  vehicle_file: ../vehicles/f450.yaml   # what the controllers believe
  # Relative errors on top of it are possible too (all default to 0):
  # mass_error_fraction, inertia_error_fraction: [x, y, z], arm_length_error_fraction,
  # yaw_moment_per_thrust_error_fraction, rotor_max_thrust_error_fraction.
trajectory:
  type: hover
  position_m: [0.0, 0.0, 1.0]
  yaw_rad: 0.0
metrics:
  transient_s: 5.0
  recovery_band_m: 0.05
  steady_state_window_s: 5.0
  divergence_error_m: 10.0
