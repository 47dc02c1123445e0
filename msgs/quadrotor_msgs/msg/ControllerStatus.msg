# Telemetry of the controller's last step.
#
# header.stamp: the stamp of the odometry message the step answered; header.frame_id: odom
std_msgs/Header header
string active_controller             # pid | backstepping | integral_backstepping
geometry_msgs/Vector3 position_error     # reference minus measured, world ENU, m
geometry_msgs/Vector3 attitude_error     # reference minus measured roll, pitch, yaw, rad (yaw wrapped to [-pi, pi])
bool has_lyapunov                    # false for pid
float64[6] lyapunov                  # V of the x, y, z, roll, pitch, yaw subsystems (0 when has_lyapunov is false)
bool saturated                       # true when a limit cut the last command (any of the four at the end)
float64[2] desired_roll_pitch        # from the position loop, rad
uint64 rejected_odometry             # count of odometry messages rejected (non-finite or absurd)
uint64 rejected_references           # count of references rejected
bool failsafe_active                 # true while the controller commands its failsafe output (stale odometry)
bool rotor_floor                     # last command: a rotor was asked for less than 0 N
bool rotor_ceiling                   # last command: a rotor was asked for more than its maximum thrust
bool tilt_limit                      # last command: the tilt limit cut the position loop's acceleration
bool thrust_boost_cap                # last command: the thrust law's tilt compensation was capped
bool lost_track                      # the flight so far: after the scenario's transient_s, the position error stayed above
                                     # lost_track_error_m for lost_track_time_s without a break (as metrics.json's lost_track)
uint32 other_command_writers         # writers of this controller's command topic in other participants (DDS discovery):
                                     # another controller, or a tool, commands the same plant; 0 when this one is alone
