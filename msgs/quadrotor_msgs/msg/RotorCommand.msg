# Command from the controller to the plant (body frame base_link, FLU: x forward,
# y left, z up; REP-103).
#
# header.stamp: the stamp of the odometry message this command answers (lock-step
# matching); header.frame_id: base_link
std_msgs/Header header
float64 collective_thrust_n          # along body +z, N
geometry_msgs/Vector3 moment_nm      # body moments about x (roll), y (pitch), z (yaw), N m
float64[4] rotor_thrusts_n           # per-rotor thrust commands, N, PX4 "Quadrotor X" numbering (see quad_model::mixer)
bool saturated                       # true when a limit cut what the law asked for (any of the four below)
bool rotor_floor                     # a rotor was asked for less than 0 N (rotors only push)
bool rotor_ceiling                   # a rotor was asked for more than its maximum thrust
bool tilt_limit                      # the position loop's acceleration needed more tilt than the limit (scaled down)
bool thrust_boost_cap                # the thrust law's 1/(cos(roll) cos(pitch)) compensation was capped (tilt past 60 degrees)
# collective_thrust_n and moment_nm are the wrench that rotor_thrusts_n produce
# (the achieved wrench, equal to the controller's request unless a rotor limit bound). The
# plant acts on rotor_thrusts_n; each lies in [0, rotor max thrust].
