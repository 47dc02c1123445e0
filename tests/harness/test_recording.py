"""Flights recorded to MCAP by the `recorder` node, read from Python with the
PyPI `mcap` and `mcap-ros2-support` packages, as Foxglove and `ros2 bag` read
them (issue 13):

- the file has the rosbag2 layout: profile `ros2`, schemas `ros2msg` named
  `pkg/msg/Type`, channels `cdr`, a summary whose counts are the messages';
- every message decodes with the schema the file carries (no ROS packages
  needed), and the odometry is exactly what an rclpy subscriber received, step
  by step; one odometry and one `/tf` per plant odometry, every step there;
- the plant's latched `scenario` is in it, and `quadsim replay` re-flies the
  recording to a difference of exactly 0.
"""

import json
import subprocess

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

import quadharness as qh

DURATION_S = 1.0


def test_a_recorded_lockstep_flight_decodes_in_python_and_replays_exactly(ros, launcher, bin_dir, tmp_path):
    path = tmp_path / "flight.mcap"
    recorder = launcher.start("recorder", "-p", f"output:={path}")
    ros.wait_for_nodes(["recorder"])
    flight = qh.start_lockstep_flight(ros, launcher, plant_args=["-p", f"duration_s:={DURATION_S}"])
    report = flight.finish()
    steps = report.steps
    assert steps == report.planned_steps == round(DURATION_S / qh.DT_S), report.text
    qh.wait_while_progressing(lambda: flight.odom.count() >= steps + 1, flight.odom.count, 10.0, "every odometry")
    assert not path.exists(), "the file is under its name only once the recorder stops"
    assert recorder.stop() == 0, recorder.tail()
    assert "recorder: wrote" in recorder.stdout(), recorder.tail()

    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        assert header.profile == "ros2"
        summary = reader.get_summary()
        assert summary is not None, "no summary section"
        schemas = {s.name: s for s in summary.schemas.values()}
        assert all(s.encoding == "ros2msg" for s in schemas.values()), schemas
        assert {"nav_msgs/msg/Odometry", "tf2_msgs/msg/TFMessage", "quadrotor_msgs/msg/RotorCommand",
                "quadrotor_msgs/msg/ControllerStatus", "std_msgs/msg/String"} <= set(schemas)
        channels = {c.topic: c for c in summary.channels.values()}
        assert all(c.message_encoding == "cdr" for c in channels.values()), channels
        counted = {channels_id: n for channels_id, n in summary.statistics.channel_message_counts.items()}

        decoded: dict[str, list] = {}
        for _schema, channel, _message, message in reader.iter_decoded_messages():
            decoded.setdefault(channel.topic, []).append(message)

    # The summary's counts are the messages in the file.
    for topic, channel in channels.items():
        assert counted.get(channel.id, 0) == len(decoded.get(topic, [])), topic

    # Every step's odometry, each exactly as rclpy received it.
    by_stamp = {}
    for m in decoded["/odom"]:
        by_stamp.setdefault(m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec, m)
    assert sorted(by_stamp) == [k * qh.STEP_NS for k in range(steps + 1)]
    received = {qh.stamp_ns(m.header): m for m, _ in flight.odom.messages()}
    assert set(received) == set(by_stamp)
    for stamp, m in by_stamp.items():
        r = received[stamp]
        assert (m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z) == (
            r.pose.pose.position.x, r.pose.pose.position.y, r.pose.pose.position.z), stamp
        assert m.twist.twist.angular.z == r.twist.twist.angular.z, stamp
        assert m.child_frame_id == "base_link" and m.header.frame_id == "odom"
    # One /tf per odometry the plant sent, with its pose.
    assert len(decoded["/tf"]) == len(decoded["/odom"])
    last_tf = decoded["/tf"][-1].transforms[0]
    assert last_tf.child_frame_id == "base_link"
    assert len(decoded["/tf_static"]) == 1 and len(decoded["/tf_static"][0].transforms) == 4
    # Commands for every step, the controller's status, the reference stream.
    commands = {c.header.stamp.sec * 1_000_000_000 + c.header.stamp.nanosec for c in decoded["/command"]}
    assert {k * qh.STEP_NS for k in range(steps)} <= commands
    assert decoded["/status"][0].active_controller == "backstepping"
    assert len(decoded["/reference"]) >= steps
    scenario = json.loads(decoded["/scenario"][0].data)
    assert scenario["name"] == "paper" and scenario["duration_s"] == DURATION_S

    replay = subprocess.run([str(bin_dir / "quadsim"), "replay", str(path), "--max-difference", "0", "--json"],
                            capture_output=True, text=True, timeout=120)
    assert replay.returncode == 0, replay.stderr
    found = json.loads(replay.stdout)
    assert found["largest_state_difference"] == 0.0, found
    assert found["missing_odometries"] == 0 and found["unmatched_odometries"] == 0, found
