# The training sweep of `quadsim tune` (docs/controller-comparison.md): the
# disturbance families of paper_monte_carlo.yaml, a few draws each, seed 101
# (tune_validate.yaml has the same families with another seed).
# Only the cases and draws are used; tune flies the controller it tunes.
name: tune_train
description: "Steady wind, gusts, turbulence, model error, fast reference: 4 draws each, seed 101"
seed: 101
controllers: [pid, backstepping, integral_backstepping, se3]
cases:
  - name: steady_wind
    scenario: ../scenarios/paper.yaml
    draws: 4
    wind:
      model: step
      speed_mps: {uniform: [2.0, 8.0]}
      azimuth_rad: {uniform: [0.0, 6.283185307179586]}
      vertical_mps: {uniform: [-0.5, 0.5]}
      onset_s: {uniform: [15.0, 35.0]}
  - name: gust
    scenario: ../scenarios/paper.yaml
    draws: 4
    wind:
      model: gust
      speed_mps: {uniform: [3.0, 10.0]}
      azimuth_rad: {uniform: [0.0, 6.283185307179586]}
      vertical_mps: {uniform: [-1.0, 1.0]}
      onset_s: {uniform: [15.0, 40.0]}
      gust_length_s: {uniform: [0.5, 4.0]}
  - name: turbulence
    scenario: ../scenarios/paper.yaml
    draws: 4
    wind:
      model: turbulence
      speed_mps: {uniform: [0.0, 6.0]}
      azimuth_rad: {uniform: [0.0, 6.283185307179586]}
      intensity_mps: {uniform: [0.5, 2.0]}
      onset_s: {uniform: [5.0, 20.0]}
  - name: model_error
    scenario: ../scenarios/paper.yaml
    draws: 4
    mass_error_fraction: {uniform: [-0.2, 0.2]}
    inertia_error_fraction: {uniform: [-0.3, 0.3]}
  - name: fast_reference
    scenario: ../scenarios/fast_spiral.yaml
    draws: 4
    wind:
      model: step
      speed_mps: {uniform: [0.0, 6.0]}
      azimuth_rad: {uniform: [0.0, 6.283185307179586]}
      onset_s: {uniform: [15.0, 35.0]}
