"""The ROS 2 graph, as `ros2 node info` would show it: the three nodes, their topics
with the documented types and QoS, and the controller's parameter services."""
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

import quadharness as qh

ODOM = "nav_msgs/msg/Odometry"
CLOCK = "rosgraph_msgs/msg/Clock"
COMMAND = "quadrotor_msgs/msg/RotorCommand"
REFERENCE = "quadrotor_msgs/msg/TrajectoryReference"
STATUS = "quadrotor_msgs/msg/ControllerStatus"
LOG = "rcl_interfaces/msg/Log"

# Each node's /rosout writer too, its first endpoint: the one Fast DDS lost most
# often when the nodes start beside rclpy (docs/nodes.md, "Known issues"), until
# the rustdds patch announced the endpoints again after start-up.
EXPECTED = {
    "plant": {"pub": {"/odom": ODOM, "/clock": CLOCK, "/rosout": LOG},
              "sub": {"/command": COMMAND, "/reference": REFERENCE}},
    "controller": {"pub": {"/command": COMMAND, "/status": STATUS, "/rosout": LOG},
                   "sub": {"/odom": ODOM, "/reference": REFERENCE}},
    "reference": {"pub": {"/reference": REFERENCE, "/rosout": LOG},
                  "sub": {"/clock": CLOCK}},
}

PARAMETER_SERVICES = {
    f"/controller/{name}": f"rcl_interfaces/srv/{srv}"
    for name, srv in [
        ("describe_parameters", "DescribeParameters"),
        ("get_parameter_types", "GetParameterTypes"),
        ("get_parameters", "GetParameters"),
        ("list_parameters", "ListParameters"),
        ("set_parameters", "SetParameters"),
        ("set_parameters_atomically", "SetParametersAtomically"),
    ]
}


def test_the_graph_shows_the_nodes_their_topics_and_the_parameter_services(ros, launcher):
    launcher.start("reference")
    launcher.start("controller")
    # Real time, for longer than the test looks (stopped at the end): a lock-step
    # flight of 30 s was over in 10 s, and a controller 4 s without odometry
    # re-creates its participant, a new start-up under the checks below. (CI,
    # 2026-12-21: the controller's /rosout and parameter services missing for
    # 30 s, through two re-creations: the start-up race of docs/nodes.md,
    # "Known issues", before the rustdds patch's re-announce.)
    launcher.start("plant", "-p", "timing_mode:=realtime", "-p", "duration_s:=300.0")

    ros.wait_for_nodes(["plant", "controller", "reference"])
    shown = {name: ros.wait_for_endpoints(name, "/", expected) for name, expected in EXPECTED.items()}

    for name, expected in EXPECTED.items():
        for kind in ("pub", "sub"):
            for topic, msg_type in expected[kind].items():
                types = shown[name][kind][topic]
                assert types == {msg_type}, f"{name} {kind} {topic}: {types}"

    # Nothing else publishes our topics, and every type on them is the documented one.
    topics = dict(ros.node.get_topic_names_and_types())
    for topic, msg_type in [("/odom", ODOM), ("/command", COMMAND), ("/reference", REFERENCE), ("/status", STATUS)]:
        assert topics.get(topic) == [msg_type], f"{topic}: {topics.get(topic)}"
    assert CLOCK in topics["/clock"]
    for info in ros.node.get_publishers_info_by_topic("/clock"):
        assert info.topic_type == CLOCK, f"/clock published as {info.topic_type} by {info.node_name}"
    assert not [t for t in topics if "//" in t], f"malformed topic names: {sorted(topics)}"

    # Reliable and volatile, as the nodes document (rclpy's defaults match them).
    for topic in ("/odom", "/command", "/reference", "/status", "/clock"):
        for info in ros.node.get_publishers_info_by_topic(topic):
            assert info.qos_profile.reliability == ReliabilityPolicy.RELIABLE, (topic, info.node_name)
            assert info.qos_profile.durability == DurabilityPolicy.VOLATILE, (topic, info.node_name)

    # The controller's standard parameter services, with their types ...
    services = qh.wait_until(
        lambda: (s := ros.endpoints_by_node("controller", "/")["srv"])
        and all(PARAMETER_SERVICES[n] in s.get(n, set()) for n in PARAMETER_SERVICES) and s,
        30.0, "the controller's parameter services",
        context=lambda: f"the controller shows {ros.endpoints_by_node('controller', '/')['srv']}; nodes "
                        f"{sorted(ros.node.get_node_names_and_namespaces())}; services in the graph "
                        f"{sorted(n for n, _ in ros.node.get_service_names_and_types() if 'controller' in n)}")
    for name, srv_type in PARAMETER_SERVICES.items():
        assert services[name] == {srv_type}, (name, services[name])
    # ... which answer: the documented parameters are declared.
    params = qh.ParameterClient(ros, "/controller")
    params.wait()
    values = params.get("controller_type", "gains.pid.position_kp", "odom_timeout_s", "vehicle.mass_kg")
    assert values == {
        "controller_type": "backstepping",
        "gains.pid.position_kp": [9.25, 9.25, 13.0],
        "odom_timeout_s": 0.5,
        "vehicle.mass_kg": 2.0,
    }
