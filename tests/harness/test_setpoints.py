"""Set-points from anyone: with no reference node, a plain rclpy publisher flies
the vehicle, the way a planner, a joystick node or `ros2 topic pub` would.

- `reference` (quadrotor_msgs/TrajectoryReference) at 50 Hz, stamped with the
  latest /clock as any node using sim time stamps, in real time;
- `setpoint` (geometry_msgs/PoseStamped, frame odom, stamp left at zero as
  `ros2 topic pub` leaves it) at 10 Hz, in lock-step.

Both fly to the set-point and hold it; the lock-step plant flies every step.
"""

import math
import threading

from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

import quadharness as qh

TARGET = (1.0, 1.0, 2.0)
#: Where the vehicle must end, m from the set-point (it starts about 1.7 m away).
ARRIVED_M = 0.15


def distance_to_target(odom: Odometry) -> float:
    p = odom.pose.pose.position
    return math.dist((p.x, p.y, p.z), TARGET)


class ClockStampedPublisher:
    """Publishes a TrajectoryReference at TARGET every `period_s`, stamped with the
    newest /clock it has heard (what a node with use_sim_time stamps)."""

    def __init__(self, ros: qh.RosSide, period_s: float):
        self.lock = threading.Lock()
        self.latest_clock = None
        self.sent = 0
        self.publisher = ros.publisher(qh.TrajectoryReference, "reference")
        self.clock_sub = ros.node.create_subscription(Clock, "/clock", self._on_clock, qh.qos(10))
        self.timer = ros.node.create_timer(period_s, self._tick)

    def _on_clock(self, msg: Clock):
        with self.lock:
            self.latest_clock = msg.clock

    def _tick(self):
        msg = qh.TrajectoryReference()
        msg.header.frame_id = "odom"
        with self.lock:
            if self.latest_clock is not None:
                msg.header.stamp = self.latest_clock
        msg.position.x, msg.position.y, msg.position.z = TARGET
        self.publisher.publish(msg)
        self.sent += 1


def test_a_reference_publisher_at_50_hz_flies_the_realtime_vehicle(ros, launcher):
    duration_s = 12.0
    odom = ros.record(Odometry, "odom")
    sender = ClockStampedPublisher(ros, 0.02)
    launcher.start("controller")
    ros.wait_for_endpoints("controller", "/", {"sub": {"/odom": "nav_msgs/msg/Odometry"}})
    ros.wait_matched(sender.publisher, "controller")
    # Commands count as fresh for 0.5 s (not the 20 ms and 50 ms defaults): this
    # test is about who sends the set-point, not how fresh the commands are, and
    # on a loaded 2-core machine Python's 1 kHz recording beside the loop makes
    # the controller's answers late, which the defaults fly as the failsafe.
    plant = launcher.start("plant", "-p", "timing_mode:=realtime", "-p", f"duration_s:={duration_s}",
                           "-p", "record_reference:=false", "-p", "max_command_age_s:=0.5",
                           "-p", "command_timeout_s:=0.5")
    assert plant.wait(duration_s + 30) == 0, plant.tail()
    report = plant.report()
    assert report.steps == report.planned_steps, report.text
    qh.wait_while_progressing(lambda: odom.latest_stamp_ns() >= (report.steps - 1) * qh.STEP_NS, odom.count, 10.0,
                              "the last odometry")
    last, _ = odom.messages()[-1]
    print(f"\nsent {sender.sent} references; failsafe steps {report['failsafe_steps']} of {report.steps}; "
          f"ended {distance_to_target(last):.3f} m from the set-point")
    assert distance_to_target(last) < ARRIVED_M, last.pose.pose.position
    # The controller answered: the plant's own failsafe covered the start (until
    # discovery matched the new plant with the controller, 0.1 to 2 s) and no
    # more than that.
    assert report["failsafe_steps"] < 0.25 * report.steps, report.text


def test_a_pose_setpoint_flies_the_lockstep_vehicle_every_step(ros, launcher):
    duration_s = 6.0
    odom = ros.record(Odometry, "odom")
    publisher = ros.node.create_publisher(PoseStamped, "setpoint",
                                          QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))

    def send():
        msg = PoseStamped()
        msg.header.frame_id = "odom"
        msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = TARGET
        msg.pose.orientation.w = 1.0
        publisher.publish(msg)

    timer = ros.node.create_timer(0.1, send)
    # The plant first: until a command answers it, it re-sends its first
    # odometry, so the recorder is matched before the flight starts (the whole
    # 6 s flight takes under a second of wall time). The controller answers no
    # odometry before it has a set-point, so the set-point is there from step 0.
    plant = launcher.start("plant", "-p", f"duration_s:={duration_s}", "-p", "record_reference:=false")
    qh.wait_until(lambda: odom.matched() and odom.count(), 30.0, "the plant's first odometry in Python",
                  context=launcher.tails)
    assert qh.stamp_ns(odom.messages()[0][0].header) == 0, "the flight started before Python was matched"
    launcher.start("controller")
    assert plant.wait(duration_s * 20 + 30) == 0, plant.tail()
    timer.cancel()
    report = plant.report()
    assert report.steps == report.planned_steps, report.text
    qh.wait_while_progressing(lambda: odom.latest_stamp_ns() >= (report.steps - 1) * qh.STEP_NS, odom.count, 10.0,
                              "the last odometry")
    last, _ = odom.messages()[-1]
    print(f"\nlock-step: {report.steps} steps; ended {distance_to_target(last):.3f} m from the set-point")
    assert distance_to_target(last) < ARRIVED_M, last.pose.pose.position
