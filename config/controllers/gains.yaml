# Controller gains (docs/controllers.md: derivation and tuning).
# The PID gains give, axis by axis, the same linearised closed-loop poles as the
# integral backstepping gains: kd = c_i + c_{i+1}, kp = 1 + lambda + c_i c_{i+1},
# ki = c_{i+1} lambda. Change one, recompute the other, or the comparison is unfair.
/**:
  ros__parameters:
    gains:
      backstepping:
        position: [2.5, 2.5, 3.0]   # c on x, y, z errors (z: the paper's c7), 1/s
        velocity: [2.5, 2.5, 3.0]   # c on x, y, z velocity errors (z: c8), 1/s
        attitude: [16.0, 16.0, 8.0] # c1, c3, c5 (roll, pitch, yaw), 1/s
        rate: [16.0, 16.0, 8.0]     # c2, c4, c6, 1/s
        max_tilt_rad: 0.6
        command_filter_radps: 50.0
      integral_backstepping:
        position: [2.5, 2.5, 3.0]
        velocity: [2.5, 2.5, 3.0]
        attitude: [16.0, 16.0, 8.0]
        rate: [16.0, 16.0, 8.0]
        max_tilt_rad: 0.6
        command_filter_radps: 50.0
        integral_position: [2.0, 2.0, 3.0]  # lambda on integrated x, y, z errors, 1/s^2
        integral_attitude: [0.0, 0.0, 4.0]  # lambda on integrated roll, pitch, yaw errors, 1/s^2
        integral_limit_position_m_s: 2.0
        integral_limit_attitude_rad_s: 0.5
      pid:
        position_kp: [9.25, 9.25, 13.0]   # 1/s^2
        position_ki: [5.0, 5.0, 9.0]      # 1/s^3
        position_kd: [5.0, 5.0, 6.0]      # 1/s
        attitude_kp: [257.0, 257.0, 69.0] # per unit inertia, 1/s^2
        attitude_ki: [0.0, 0.0, 32.0]     # 1/s^3
        attitude_kd: [32.0, 32.0, 16.0]   # 1/s
        max_tilt_rad: 0.6
        integral_limit_position_m_s: 2.0
        integral_limit_attitude_rad_s: 0.5
      se3:                                # Lee, Leok & McClamroch 2010 (docs/controllers.md)
        position_kp: [7.25, 7.25, 10.0]   # k_x per unit mass, 1/s^2: 1 + c_i c_{i+1} of backstepping
        position_kd: [5.0, 5.0, 6.0]      # k_v per unit mass, 1/s: c_i + c_{i+1}
        attitude_kp: [257.0, 257.0, 65.0] # k_R per unit inertia, 1/s^2
        attitude_kd: [32.0, 32.0, 16.0]   # k_W per unit inertia, 1/s
        max_tilt_rad: 0.6
