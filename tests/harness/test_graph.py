"""The ROS 2 graph, as `ros2 node info` would show it: the three nodes, their topics
with the documented types and QoS, and the controller's parameter services."""
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

import quadharness as qh

ODOM = "nav_msgs/msg/Odometry"
CLOCK = "rosgraph_msgs/msg/Clock"
COMMAND = "quadrotor_msgs/msg/RotorCommand"
REFERENCE = "quadrotor_msgs/msg/TrajectoryReference"
STATUS = "quadrotor_msgs/msg/ControllerStatus"

EXPECTED = {
    "plant": {"pub": {"/odom": ODOM, "/clock": CLOCK},
              "sub": {"/command": COMMAND, "/reference": REFERENCE}},
    "controller": {"pub": {"/command": COMMAND, "/status": STATUS},
                   "sub": {"/odom": ODOM, "/reference": REFERENCE}},
    "reference": {"pub": {"/reference": REFERENCE},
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
    launcher.start("plant", "-p", "duration_s:=30.0")  # flies while we look; stopped at the end

    ros.wait_for_nodes(["plant", "controller", "reference"])
    shown = {name: ros.wait_for_endpoints(name, "/", expected) for name, expected in EXPECTED.items()}

    for name, expected in EXPECTED.items():
        for kind in ("pub", "sub"):
            for topic, msg_type in expected[kind].items():
                types = shown[name][kind][topic]
                assert types == {msg_type}, f"{name} {kind} {topic}: {types}"
        # Not asserted: the node's /rosout writer. When rclpy starts at the same
        # moment as the nodes, rustdds sometimes never announces a participant's
        # first endpoints to it (ros2-client's ros_discovery_info writer, /rosout,
        # /parameter_events); ros2_edge::session::announce_nodes_periodically makes up for
        # the node list, nothing here for /rosout (reported upstream).
        if shown[name]["pub"].get("/rosout") != {"rcl_interfaces/msg/Log"}:
            print(f"\nnote: {name}'s /rosout writer is not in the rclpy graph")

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
        30.0, "the controller's parameter services")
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
