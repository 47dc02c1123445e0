# The paper's spiral flown through seeded turbulence instead of a clean step:
# from 10 s, a mean wind of 4 m/s along +x (east) plus Dryden-spectrum
# Gauss-Markov turbulence (sigma 1.0 / 1.0 / 0.5 m/s, length scales 30 / 30 / 10 m,
# low-altitude MIL-F-8785C magnitudes). The same seed gives the same gusts bit
# for bit; `quadsim ... --seed N` draws another realisation.
name: turbulence
description: "Spiral, from 10 s mean wind 4 m/s along +x plus Dryden turbulence (seed 7), 60 s at 1 kHz"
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
  model: turbulence
  mean_velocity_mps: [4.0, 0.0, 0.0]
  sigma_mps: [1.0, 1.0, 0.5]
  length_scale_m: [30.0, 30.0, 10.0]
  onset_s: 10.0
  seed: 7
metrics:
  transient_s: 5.0
  recovery_band_m: 0.1      # turbulence never stops, so "recovery" is rarely reached
  steady_state_window_s: 5.0
  divergence_error_m: 10.0
