# The F450 of f450.yaml carrying a 0.3 kg payload (2.3 kg): the vehicle of
# config/scenarios/mass_mismatch.yaml, whose controllers still assume 2.0 kg.
# ROS 2 parameter layout, like f450.yaml.
/**:
  ros__parameters:
    vehicle:
      gravity_mps2: 9.81
      mass_kg: 2.3                  # 2.0 kg + 0.3 kg payload at the centre of mass
      inertia_kg_m2: [0.0035, 0.0035, 0.0050]  # a compact payload: inertia kept
      arm_length_m: 0.225
      frame: x
      rotor_max_thrust_n: 10.0
      yaw_moment_per_thrust_m: 0.016
      motor_time_constant_s: 0.02
      drag:
        linear_n_per_mps: [0.25, 0.25, 0.1]
        quadratic_n_per_mps2: [0.03, 0.03, 0.06]
        quadratic_form: per_axis
