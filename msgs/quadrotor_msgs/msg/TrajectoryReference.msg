# Desired flight state, world frame odom (ENU: x east, y north, z up; REP-103/105).
#
# header.stamp: the time the reference is for; header.frame_id: odom
std_msgs/Header header
geometry_msgs/Point position         # m
geometry_msgs/Vector3 velocity       # m/s
geometry_msgs/Vector3 acceleration   # m/s^2
geometry_msgs/Vector3 jerk           # m/s^3
float64 yaw                          # rad, about world +z, 0 = body x along world x (east)
float64 yaw_rate                     # rad/s
float64 yaw_acceleration             # rad/s^2
