<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>tf2_msgs</name>
  <version>0.36.0</version>
  <description>
    The one message of ROS 2 Jazzy's tf2_msgs that the harness needs
    (TFMessage, on /tf and /tf_static), for the rclpy harness only: tf2_msgs
    has no PyPI wheel. Same package name, type name and fields as upstream, so
    the DDS type (tf2_msgs::msg::dds_::TFMessage_) matches a real ROS install.
  </description>
  <maintainer email="quadrotor@example.com">quadrotor maintainers</maintainer>
  <license>BSD-3-Clause</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>

  <depend>geometry_msgs</depend>

  <exec_depend>rosidl_default_runtime</exec_depend>

  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
