# A flat circle of 2 m radius, one turn every 4 s (3.1 m/s), in still air, 30 s:
# within the F450's reach (about 27 degrees of tilt), but the PID, which has no
# feed-forward of the reference's acceleration, falls behind into an orbit metres
# inside the circle: `lost_track` true without `diverged` (metrics.json, the
# table and the controller's `status.lost_track`). Backstepping follows it.
name: fast_circle
description: "Flat circle of 2 m radius, one turn every 4 s, still air, 30 s at 1 kHz"
vehicle_file: ../vehicles/f450.yaml
gains_file: ../controllers/gains.yaml
duration_s: 30.0
dt_s: 0.001
trajectory:
  type: spiral
  center_m: [0.0, 0.0, 1.0]
  radius_m: 2.0
  angular_rate_radps: 1.5707963267948966   # 2 pi / 4 s
  climb_rate_mps: 0.0
  yaw_rad: 0.0
metrics:
  transient_s: 5.0
  recovery_band_m: 0.1
  steady_state_window_s: 5.0
  divergence_error_m: 10.0
  lost_track_error_m: 1.0
  lost_track_time_s: 5.0
