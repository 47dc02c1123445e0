# The F450-class quadrotor of the paper's Table 1, completed with the values the
# paper does not give (docs/paper-errata.md says where each comes from).
# ROS 2 parameter layout: the plant node reads this file with --params-file, and
# quadsim reads the same file through a scenario's `vehicle_file`.
/**:
  ros__parameters:
    vehicle:
      gravity_mps2: 9.81            # Table 1
      mass_kg: 2.0                  # Table 1
      inertia_kg_m2: [0.0035, 0.0035, 0.0050]  # Table 1 (its unit kg/m^2 is a typo for kg m^2)
      arm_length_m: 0.225           # Table 1, centre to rotor
      frame: x                      # cross configuration (x | plus)
      rotor_max_thrust_n: 10.0      # ~1 kgf per rotor: thrust-to-weight 2.0 (not in the paper)
      yaw_moment_per_thrust_m: 0.016  # c_Q/c_T of a 10x4.5 propeller (not in the paper)
      motor_time_constant_s: 0.02   # first-order motor lag (not in the paper)
      drag:                         # on the air-relative velocity, body axes (not in the paper)
        linear_n_per_mps: [0.25, 0.25, 0.1]
        quadratic_n_per_mps2: [0.03, 0.03, 0.06]
        quadratic_form: per_axis    # per_axis: k_i |v_i| v_i (the paper figures); isotropic: k_i |v| v_i
