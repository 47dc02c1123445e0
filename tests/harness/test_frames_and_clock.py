"""The plant as a tf2 broadcaster and as the one clock authority (issue 13,
item 7 and tf2):

- `/tf` carries `odom -> base_link` for every odometry, stamped with it, equal
  to its pose, under the `frame_prefix` (`uav1/odom`); `/tf_static` carries the
  rotor frames transient-local, so a listener that comes later still gets them;
  QoS as tf2_ros's broadcasters;
- with two namespaced vehicles, only the plant left with `publish_clock` true
  publishes `/clock`, and an rclpy `use_sim_time` node sees its time never go
  backwards; two plants that both publish it say so at start-up, and time then
  does jump back (which is why the parameter exists).
"""

import threading
import time

import numpy as np
import rclpy.node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from tf2_msgs.msg import TFMessage

import quadharness as qh

ROTORS = ["rotor_1", "rotor_2", "rotor_3", "rotor_4"]
#: config/vehicles/f450.yaml's arm length, m.
ARM_LENGTH_M = 0.225
CLOCK_WARNING = "other writer(s) on /clock besides this plant"


def tf_static_listener(ros):
    """What tf2_ros's static listener subscribes: reliable, transient-local."""
    got = []
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
    ros.node.create_subscription(TFMessage, "/tf_static", got.append, qos)
    return got


def test_tf_is_the_odometry_pose_and_tf_static_has_the_rotors(ros, launcher):
    tf = ros.record(TFMessage, "/tf")
    # The /tf recorder too has the waiting plant's re-sent first transform before
    # the flight starts, or it may miss the first steps (asserted below: one
    # transform for every odometry).
    flight = qh.start_lockstep_flight(ros, launcher, plant_args=["-p", "duration_s:=2.0", "-p", "frame_prefix:=uav1"],
                                      also=[tf])
    # Joined after the plant sent its one /tf_static sample (when it opened its
    # writers): transient-local hands it over all the same.
    static = tf_static_listener(ros)
    qh.wait_until(lambda: static, 30.0, "the rotor frames on /tf_static")
    # QoS as tf2_ros: /tf reliable volatile, /tf_static reliable transient-local.
    for topic, durability in (("/tf", DurabilityPolicy.VOLATILE), ("/tf_static", DurabilityPolicy.TRANSIENT_LOCAL)):
        # Each writer is announced on its own: the /tf_static sample may come in
        # before the /tf writer's announcement (CI 2026-12-21: no plant publisher
        # on /tf yet, right after the /tf_static sample).
        infos = qh.wait_until(
            lambda: [i for i in ros.node.get_publishers_info_by_topic(topic) if i.node_name == "plant"],
            10.0, f"the plant's publisher on {topic} in the ROS graph")
        assert infos[0].qos_profile.reliability == ReliabilityPolicy.RELIABLE, topic
        assert infos[0].qos_profile.durability == durability, topic
    report = flight.finish()
    assert report.steps == report.planned_steps, report.text
    qh.wait_while_progressing(lambda: tf.count() >= report.steps + 1, tf.count, 10.0, "every /tf message")

    rotors = {t.child_frame_id: t for t in static[-1].transforms}
    assert sorted(rotors) == [f"uav1/{r}" for r in ROTORS]
    for t in rotors.values():
        assert t.header.frame_id == "uav1/base_link"
        v = t.transform.translation
        assert abs(np.hypot(v.x, v.y) - ARM_LENGTH_M) < 1e-9 and v.z == 0.0, t
        assert t.transform.rotation.w == 1.0

    # One transform per odometry, same stamp, same pose, the prefixed frames.
    odometry = {qh.stamp_ns(m.header): m for m, _ in flight.odom.messages()}
    transforms = [t for m, _ in tf.messages() for t in m.transforms]
    assert len(transforms) >= report.steps
    for t in transforms:
        assert (t.header.frame_id, t.child_frame_id) == ("uav1/odom", "uav1/base_link")
        odom = odometry[qh.stamp_ns(t.header)]
        assert (odom.header.frame_id, odom.child_frame_id) == ("uav1/odom", "uav1/base_link")
        p, q = odom.pose.pose.position, odom.pose.pose.orientation
        v, r = t.transform.translation, t.transform.rotation
        assert (v.x, v.y, v.z) == (p.x, p.y, p.z)
        assert (r.x, r.y, r.z, r.w) == (q.x, q.y, q.z, q.w)
    assert {qh.stamp_ns(t.header) for t in transforms} == set(odometry)


class SimTimeWatcher:
    """An rclpy node with use_sim_time, whose clock is sampled every millisecond,
    and the /clock messages it gets: both must never go backwards."""

    def __init__(self, ros):
        self.ros = ros
        self.node = rclpy.node.Node("sim_time_watcher", context=ros.context,
                                    parameter_overrides=[Parameter("use_sim_time", value=True)])
        ros.executor.add_node(self.node)
        self.clock_msgs = []
        self.node.create_subscription(Clock, "/clock", lambda m: self.clock_msgs.append(qh.stamp_ns(m.clock)),
                                      qh.qos(1000))
        self.samples = []
        self._stop = False
        self._thread = threading.Thread(target=self._sample, daemon=True)
        self._thread.start()

    def _sample(self):
        while not self._stop:
            self.samples.append(self.node.get_clock().now().nanoseconds)
            time.sleep(0.001)

    def stop(self):
        self._stop = True
        self._thread.join(5)
        self.ros.executor.remove_node(self.node)
        self.node.destroy_node()

    @staticmethod
    def backward_jumps(series) -> int:
        a = np.asarray(series, dtype=np.int64)
        return int((np.diff(a) < 0).sum()) if a.size > 1 else 0


def start_realtime_vehicle(launcher, ns: str, *plant_args: str):
    launcher.start("plant", "-r", f"__ns:={ns}", "-p", "timing_mode:=realtime", "-p", "duration_s:=6.0",
                   "-p", "linger_s:=0.0", *plant_args, label=f"plant{ns.replace('/', '-')}")


def test_one_plant_publishes_clock_for_two_vehicles_and_sim_time_never_goes_back(ros, launcher):
    watcher = SimTimeWatcher(ros)
    start_realtime_vehicle(launcher, "/uav1")
    # The second starts seconds later, so its simulated time is seconds behind.
    time.sleep(3.0)
    start_realtime_vehicle(launcher, "/uav2", "-p", "publish_clock:=false")
    ros.wait_for_nodes(["plant"], namespace="/uav2")
    qh.wait_until(lambda: len(watcher.clock_msgs) > 300, 30.0, "/clock in the use_sim_time node")
    time.sleep(3.0)
    writers = {(i.node_namespace, i.node_name) for i in ros.node.get_publishers_info_by_topic("/clock")}
    watcher.stop()
    assert writers == {("/uav1", "plant")}, writers
    assert SimTimeWatcher.backward_jumps(watcher.clock_msgs) == 0
    assert SimTimeWatcher.backward_jumps(watcher.samples) == 0
    assert max(watcher.samples) > 0, "the use_sim_time clock never moved"
    for p in launcher.processes:
        assert CLOCK_WARNING not in p.stderr(), p.tail()


def test_two_plants_on_clock_say_so_and_time_jumps_back(ros, launcher):
    watcher = SimTimeWatcher(ros)
    # The first flies long enough to overlap the second by seconds even when
    # the watcher matches the second's /clock late on a loaded machine.
    start_realtime_vehicle(launcher, "/uav1", "-p", "duration_s:=15.0")
    time.sleep(3.0)
    start_realtime_vehicle(launcher, "/uav2")
    ros.wait_for_nodes(["plant"], namespace="/uav2")
    second = launcher.processes[-1]
    qh.wait_until(lambda: CLOCK_WARNING in second.stderr(), 30.0, "the second plant's warning",
                  context=second.tail)
    # Waited for, not slept for: the watcher may match the second /clock writer
    # some time after the warning.
    qh.wait_until(lambda: SimTimeWatcher.backward_jumps(watcher.clock_msgs) > 0, 30.0,
                  "/clock going back in the use_sim_time node (two clocks 3 s apart)",
                  context=lambda: f"{len(watcher.clock_msgs)} /clock messages; writers "
                  f"{[(i.node_namespace, i.node_name) for i in ros.node.get_publishers_info_by_topic('/clock')]}")
    watcher.stop()
    assert SimTimeWatcher.backward_jumps(watcher.clock_msgs) > 0, "two clocks 3 s apart never jumped back"


def test_paths_grow_decimated_and_stay_bounded(ros, launcher):
    from nav_msgs.msg import Path

    every, max_poses = 100, 10
    flown = ros.record(Path, "flown_path")
    reference = ros.record(Path, "reference_path")
    flight = qh.start_lockstep_flight(ros, launcher, plant_args=[
        "-p", "duration_s:=3.0", "-p", f"path_every_steps:={every}", "-p", f"path_max_poses:={max_poses}"])
    report = flight.finish()
    assert report.steps == report.planned_steps, report.text
    odometry = {qh.stamp_ns(m.header): m for m, _ in flight.odom.messages()}
    # A pose at steps 0, 100, ..., 3000: the last path ends at the last step.
    last_ns = report.steps // every * every * qh.STEP_NS
    qh.wait_until(lambda: flown.latest() is not None and qh.stamp_ns(flown.latest().header) == last_ns, 10.0,
                  "the last flown path")
    for recorder in (flown, reference):
        paths = [m for m, _ in recorder.messages()]
        assert paths, f"no {recorder.topic}"
        lengths = [len(p.poses) for p in paths]
        assert max(lengths) == max_poses and lengths[-1] == max_poses, lengths
        assert lengths == sorted(lengths), f"{recorder.topic} shrank: {lengths}"
        for p in paths:
            assert p.header.frame_id == "odom" and all(q.header.frame_id == "odom" for q in p.poses)
            stamps = [qh.stamp_ns(q.header) for q in p.poses]
            # Decimated: one pose every `every` steps, oldest first.
            assert all(b - a == every * qh.STEP_NS for a, b in zip(stamps, stamps[1:])), stamps
            assert qh.stamp_ns(p.header) == stamps[-1]
    # The flown path is the odometry at those stamps.
    for q in paths_of(flown)[-1].poses:
        o = odometry[qh.stamp_ns(q.header)].pose.pose
        assert (q.pose.position.x, q.pose.position.y, q.pose.position.z) == (o.position.x, o.position.y,
                                                                              o.position.z)


def paths_of(recorder):
    return [m for m, _ in recorder.messages()]


def test_markers_show_the_body_the_rotor_thrusts_and_the_wind_in_the_vehicle_frames(ros, launcher):
    """`markers` (visualization_msgs/MarkerArray) every path_every_steps: arms and
    rotor discs in the prefixed base_link, one thrust arrow per rotor whose
    length follows its thrust, and the wind as an arrow in odom from the vehicle
    along the scenario's constant wind [4, 3, 0] m/s."""
    from visualization_msgs.msg import Marker, MarkerArray

    scenario = "scenario_file:=config/scenarios/hover_constant_wind.yaml"
    every = 100
    markers = ros.record(MarkerArray, "markers")
    # Markers are sent only for steps flown (not while the plant waits): the
    # recorder must be matched before the controller starts, or it misses the
    # first arrays (asserted below: one every `every` steps).
    flight = qh.start_lockstep_flight(
        ros, launcher,
        plant_args=["-p", scenario, "-p", "duration_s:=1.0", "-p", f"path_every_steps:={every}",
                    "-p", "frame_prefix:=uav1"],
        reference_args=["-p", scenario], controller_args=["-p", scenario], also=[markers])
    report = flight.finish()
    assert report.steps == report.planned_steps, report.text
    qh.wait_while_progressing(lambda: markers.count() >= report.steps // every, markers.count, 10.0, "the markers")
    arrays = [m for m, _ in markers.messages()]
    assert len(arrays) == report.steps // every, len(arrays)
    odometry = {qh.stamp_ns(m.header): m for m, _ in flight.odom.messages()}
    for array in arrays:
        by_ns = {}
        for m in array.markers:
            by_ns.setdefault(m.ns, []).append(m)
        assert sorted((ns, len(ms)) for ns, ms in by_ns.items()) == [
            ("body", 1), ("rotors", 4), ("thrust", 4), ("wind", 1)]
        stamp = qh.stamp_ns(array.markers[0].header)
        assert stamp % (every * qh.STEP_NS) == 0 and stamp in odometry
        for m in by_ns["body"] + by_ns["rotors"] + by_ns["thrust"]:
            assert m.header.frame_id == "uav1/base_link" and m.frame_locked, m
        (arms,) = by_ns["body"]
        assert arms.type == Marker.LINE_LIST and len(arms.points) == 8
        for disc in by_ns["rotors"]:
            assert disc.type == Marker.CYLINDER
            assert abs(np.hypot(disc.pose.position.x, disc.pose.position.y) - ARM_LENGTH_M) < 1e-9
        lengths = [a.points[1].z - a.points[0].z for a in by_ns["thrust"]]
        assert all(a.type == Marker.ARROW for a in by_ns["thrust"])
        # Hovering: the four arrows together stand for about the weight.
        assert 0.2 < sum(lengths) < 1.2 and min(lengths) > 0.0, lengths
        (wind,) = by_ns["wind"]
        assert wind.header.frame_id == "uav1/odom" and wind.type == Marker.ARROW
        start, end = wind.points
        p = odometry[stamp].pose.pose.position
        assert (start.x, start.y, start.z) == (p.x, p.y, p.z)
        d = np.array([end.x - start.x, end.y - start.y, end.z - start.z])
        assert np.allclose(d / np.linalg.norm(d), [0.8, 0.6, 0.0], atol=0.05), d


def test_the_rviz_and_foxglove_views_show_topics_the_nodes_publish():
    """docs/viz: both files parse, and every topic they show is one the nodes
    publish (with the message field the Foxglove plots read); both show the
    markers. (Opened in the GUIs by hand only: no display here.)"""
    import json

    import yaml

    nodes_publish = {"/odom", "/flown_path", "/reference_path", "/markers", "/status", "/command", "/tf",
                     "/tf_static"}
    rviz = yaml.safe_load((qh.REPO / "docs/viz/quadrotor.rviz").read_text())
    displays = rviz["Visualization Manager"]["Displays"]
    rviz_topics = {d["Topic"]["Value"] for d in displays if "Topic" in d}
    assert rviz_topics <= nodes_publish, rviz_topics
    assert "rviz_default_plugins/MarkerArray" in {d["Class"] for d in displays}
    assert rviz["Visualization Manager"]["Global Options"]["Fixed Frame"] == "odom"

    layout = json.loads((qh.REPO / "docs/viz/foxglove-layout.json").read_text())
    text = json.dumps(layout)
    shown = set()
    for config in layout["configById"].values():
        shown |= set(config.get("topics", {}))
        for path in config.get("paths", []):
            shown.add(path["value"].split(".")[0])
        if "topicPath" in config:
            shown.add(config["topicPath"].split(".")[0])
    assert "/markers" in shown and shown <= nodes_publish, shown
    # The plotted fields exist in the messages.
    from quadrotor_msgs.msg import ControllerStatus, RotorCommand
    assert hasattr(ControllerStatus(), "position_error") and hasattr(RotorCommand(), "rotor_thrusts_n")
    assert "rotor_thrusts_n[3]" in text
