# The paper's question over many flights: 5 disturbance families x 50 draws x
# 4 controllers = 1,000 flights of 60 s at 1 kHz. Every draw is flown by every
# controller (paired comparison). Draw g of the sweep takes its random numbers
# from the seed and g only, so any machine, thread count or shard flies the same.
#
#   quadsim batch --sweep config/sweeps/paper_monte_carlo.yaml --out out/paper_monte_carlo
#
# Distributions: a number (fixed) or {uniform: [min, max]}. Wind velocity =
# speed (cos azimuth, sin azimuth, 0) + (0, 0, vertical), ENU, the direction the
# air moves toward. Model errors are the controllers': value believed =
# true value * (1 + error); one inertia error for all three axes.
name: paper_monte_carlo
description: "The paper's spiral under steady wind from every direction, gusts, turbulence, model error and a fast reference: 5 families x 50 draws x 4 controllers"
seed: 20261216
controllers: [pid, backstepping, integral_backstepping, se3]
cases:
  - name: steady_wind           # the paper's step, from any direction, with a vertical part
    scenario: ../scenarios/paper.yaml
    draws: 50
    wind:
      model: step
      speed_mps: {uniform: [2.0, 8.0]}
      azimuth_rad: {uniform: [0.0, 6.283185307179586]}
      vertical_mps: {uniform: [-0.5, 0.5]}
      onset_s: {uniform: [15.0, 35.0]}
  - name: gust                  # one 1-cosine gust on still air
    scenario: ../scenarios/paper.yaml
    draws: 50
    wind:
      model: gust
      speed_mps: {uniform: [3.0, 10.0]}
      azimuth_rad: {uniform: [0.0, 6.283185307179586]}
      vertical_mps: {uniform: [-1.0, 1.0]}
      onset_s: {uniform: [15.0, 40.0]}
      gust_length_s: {uniform: [0.5, 4.0]}
  - name: turbulence            # mean wind plus Dryden turbulence, seed drawn
    scenario: ../scenarios/paper.yaml
    draws: 50
    wind:
      model: turbulence
      speed_mps: {uniform: [0.0, 6.0]}
      azimuth_rad: {uniform: [0.0, 6.283185307179586]}
      intensity_mps: {uniform: [0.5, 2.0]}
      onset_s: {uniform: [5.0, 20.0]}
  - name: model_error           # still air; the controllers' mass and inertia wrong
    scenario: ../scenarios/paper.yaml
    draws: 50
    mass_error_fraction: {uniform: [-0.2, 0.2]}
    inertia_error_fraction: {uniform: [-0.3, 0.3]}
  - name: fast_reference        # 8 s a turn, heading turning, in a steady wind step
    scenario: ../scenarios/fast_spiral.yaml
    draws: 50
    wind:
      model: step
      speed_mps: {uniform: [0.0, 6.0]}
      azimuth_rad: {uniform: [0.0, 6.283185307179586]}
      onset_s: {uniform: [15.0, 35.0]}
