"""quadrotor_msgs from rclpy: the package built by setup_env.sh imports, has the
fields the Rust mirrors (crate quad-msgs) have, and a RotorCommand crosses DDS
between a publisher and a subscriber in one process.

Run:  tests/harness/run.sh (or, with the venv and the binaries in place,
      ROS_PYTHON_CHECK_FIELDS=1 "$VENV/bin/python" -m pytest tests/harness -q)
"""

import os
import time

# Jazzy's generated classes read this when their module is imported: without it
# they do not check field types or array lengths.
os.environ["ROS_PYTHON_CHECK_FIELDS"] = "1"
# Keep discovery on this machine.
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
import rclpy  # noqa: E402
import rclpy.executors  # noqa: E402
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402

from quadrotor_msgs.msg import ControllerStatus, RotorCommand, TrajectoryReference  # noqa: E402


# rosidl_parser's lark (0.12) imports the deprecated sre_parse module: not ours to fix.
pytestmark = pytest.mark.filterwarnings("ignore:module 'sre_:DeprecationWarning")


def test_the_custom_messages_have_the_fields_of_the_msg_files():
    assert RotorCommand.get_fields_and_field_types() == {
        "header": "std_msgs/Header",
        "collective_thrust_n": "double",
        "moment_nm": "geometry_msgs/Vector3",
        "rotor_thrusts_n": "double[4]",
        "saturated": "boolean",
        "rotor_floor": "boolean",
        "rotor_ceiling": "boolean",
        "tilt_limit": "boolean",
        "thrust_boost_cap": "boolean",
    }
    assert list(TrajectoryReference.get_fields_and_field_types()) == [
        "header", "position", "velocity", "acceleration", "jerk", "yaw", "yaw_rate", "yaw_acceleration",
    ]
    assert ControllerStatus.get_fields_and_field_types() == {
        "header": "std_msgs/Header",
        "active_controller": "string",
        "position_error": "geometry_msgs/Vector3",
        "attitude_error": "geometry_msgs/Vector3",
        "has_lyapunov": "boolean",
        "lyapunov": "double[6]",
        "saturated": "boolean",
        "desired_roll_pitch": "double[2]",
        "rejected_odometry": "uint64",
        "rejected_references": "uint64",
        "failsafe_active": "boolean",
        "rotor_floor": "boolean",
        "rotor_ceiling": "boolean",
        "tilt_limit": "boolean",
        "thrust_boost_cap": "boolean",
        "lost_track": "boolean",
        "other_command_writers": "uint32",
    }


def test_field_checks_are_on():
    with pytest.raises(AssertionError):
        RotorCommand(rotor_thrusts_n=[1.0, 2.0, 3.0])


def test_a_rotor_command_crosses_dds_in_one_process(domain_id):
    # domain_id (conftest.py): a domain of this test's own, so parallel runs and
    # stale endpoints of earlier runs do not meet this one.
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id)
    try:
        node = rclpy.create_node("quadrotor_msgs_harness_check", context=context)
        qos = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)
        received = []
        node.create_subscription(RotorCommand, "rotor_command", received.append, qos)
        publisher = node.create_publisher(RotorCommand, "rotor_command", qos)
        executor = rclpy.executors.SingleThreadedExecutor(context=context)
        executor.add_node(node)

        deadline = time.monotonic() + 10.0
        while publisher.get_subscription_count() == 0 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        assert publisher.get_subscription_count() > 0, "the subscriber was never matched"

        sent = RotorCommand()
        sent.header.stamp.sec = 12
        sent.header.stamp.nanosec = 345_000_000
        sent.header.frame_id = "base_link"
        sent.collective_thrust_n = 7.848
        sent.moment_nm.x = 0.01
        sent.moment_nm.y = -0.02
        sent.moment_nm.z = 0.003
        sent.rotor_thrusts_n = [1.9, 2.0, 1.95, 1.998]
        sent.saturated = True
        publisher.publish(sent)

        while not received and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        assert received, "no RotorCommand arrived within 10 s"
        got = received[0]
        assert (got.header.stamp.sec, got.header.stamp.nanosec) == (12, 345_000_000)
        assert got.header.frame_id == "base_link"
        assert got.collective_thrust_n == 7.848
        assert (got.moment_nm.x, got.moment_nm.y, got.moment_nm.z) == (0.01, -0.02, 0.003)
        assert isinstance(got.rotor_thrusts_n, np.ndarray)
        assert got.rotor_thrusts_n.tolist() == [1.9, 2.0, 1.95, 1.998]
        assert got.saturated is True
        executor.shutdown()
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
