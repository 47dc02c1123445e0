# Gains chosen by `quadsim tune` (docs/controller-comparison.md): each law tuned on its own,
# with the same budget (20 Nelder-Mead iterations) on config/sweeps/tune_train.yaml, and
# checked on config/sweeps/tune_validate.yaml (docs/comparison/tune/<law>/tune.json).
# Each section is the one its own run wrote; yaw gains and clamps as in gains.yaml.
# NOT pole-matched: each law has its own optimum. The default stays gains.yaml.
/**:
  ros__parameters:
    gains:
      pid:
        position_kp:
        - 24.2356655921307
        - 24.2356655921307
        - 4.858288799680287
        position_ki:
        - 15.086997999743819
        - 15.086997999743819
        - 1.5964703391619148
        position_kd:
        - 8.987766653139259
        - 8.987766653139259
        - 2.6720366325607756
        attitude_kp:
        - 253.59158600149522
        - 253.59158600149522
        - 69.0
        attitude_ki:
        - 0.0
        - 0.0
        - 32.0
        attitude_kd:
        - 32.01546034158673
        - 32.01546034158673
        - 16.0
        max_tilt_rad: 0.6
        integral_limit_position_m_s: 2.0
        integral_limit_attitude_rad_s: 0.5
      backstepping:
        position:
        - 4.992125720005843
        - 4.992125720005843
        - 5.858529270976214
        velocity:
        - 3.868862168495654
        - 3.868862168495654
        - 5.274842285379506
        attitude:
        - 14.587683930930204
        - 14.587683930930204
        - 8.0
        rate:
        - 4.223762256769766
        - 4.223762256769766
        - 8.0
        max_tilt_rad: 0.6
        command_filter_radps: 50.0
      integral_backstepping:
        position:
        - 2.8187474134583583
        - 2.8187474134583583
        - 2.4782327041113312
        velocity:
        - 3.7477248670622343
        - 3.7477248670622343
        - 4.225980701539054
        attitude:
        - 11.097500746757447
        - 11.097500746757447
        - 8.0
        rate:
        - 12.459055858689112
        - 12.459055858689112
        - 8.0
        max_tilt_rad: 0.6
        command_filter_radps: 50.0
        integral_position:
        - 4.552932445475967
        - 4.552932445475967
        - 3.253497005932633
        integral_attitude:
        - 0.0
        - 0.0
        - 4.0
        integral_limit_position_m_s: 2.0
        integral_limit_attitude_rad_s: 0.5
      se3:
        position_kp:
        - 17.46399848783846
        - 17.46399848783846
        - 28.182582979831754
        position_kd:
        - 8.118631336780563
        - 8.118631336780563
        - 10.433844137919335
        attitude_kp:
        - 100.64540064881787
        - 100.64540064881787
        - 65.0
        attitude_kd:
        - 21.37876805703731
        - 21.37876805703731
        - 16.0
        max_tilt_rad: 0.6
