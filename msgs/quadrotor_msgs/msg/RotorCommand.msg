# Command from the controller to the plant (body frame base_link, FLU: x forward,
# y left, z up; REP-103).
#
# header.stamp: the stamp of the odometry message this command answers (lock-step
# matching); header.frame_id: base_link
std_msgs/Header header
float64 collective_thrust_n          # along body +z, N
geometry_msgs/Vector3 moment_nm      # body moments about x (roll), y (pitch), z (yaw), N m
float64[4] rotor_thrusts_n           # per-rotor thrust commands, N, PX4 "Quadrotor X" numbering (see quad_model::mixer)
bool saturated                       # true when the allocation had to change the request to fit the rotor limits
# collective_thrust_n and moment_nm are the wrench that rotor_thrusts_n produce
# (the achieved wrench, equal to the controller's request unless saturated). The
# plant acts on rotor_thrusts_n; each lies in [0, rotor max thrust].
