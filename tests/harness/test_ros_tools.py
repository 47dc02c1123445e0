"""What the standard ROS 2 tools see of the nodes (issue 13, items 1 to 3):

- `/clock` carries one type, rosgraph_msgs/msg/Clock (`ros2 topic echo /clock`
  refuses a topic with two);
- the parameter services answer requests and replies of any size (`ros2 param
  list` asks for every name in one call), and keep answering afterwards;
- `describe_parameters` (`ros2 param describe`) answers the declarations:
  description, ranges, choices, read-only for start-up parameters.
"""

import re
import subprocess

from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import DescribeParameters, GetParameters, GetParameterTypes, ListParameters
from rclpy.serialization import serialize_message

import quadharness as qh

CLOCK = "rosgraph_msgs/msg/Clock"
#: One answer must be larger than this (four datagrams of rustdds's ~1.3 kB).
LARGE_REPLY_BYTES = 4096


def test_clock_carries_one_type_while_the_nodes_run(ros, launcher):
    launcher.start("reference")
    launcher.start("controller")
    launcher.start("plant", "-p", "duration_s:=30.0")
    ros.wait_for_nodes(["plant", "controller", "reference"])
    # The plant's writer, the reference node's reader, and each node's spinner
    # (ros2-client's sim-time reader): wait until all of them are in the graph.
    qh.wait_until(
        lambda: ros.node.get_publishers_info_by_topic("/clock")
        and len(ros.node.get_subscriptions_info_by_topic("/clock")) >= 4,
        30.0, "the /clock endpoints of the three nodes",
        context=lambda: [(i.node_name, i.topic_type) for i in ros.node.get_subscriptions_info_by_topic("/clock")])
    topics = dict(ros.node.get_topic_names_and_types())
    assert topics["/clock"] == [CLOCK], f"/clock has the types {topics['/clock']}"
    endpoints = (ros.node.get_publishers_info_by_topic("/clock")
                 + ros.node.get_subscriptions_info_by_topic("/clock"))
    assert {(i.node_name, i.topic_type) for i in endpoints if i.topic_type != CLOCK} == set()


class Services:
    """list/describe/get/get_types of one node, called once each (no retry
    after a reply that never comes: that is what is tested)."""

    def __init__(self, ros, node_fqn: str):
        node = ros.node
        self.list = node.create_client(ListParameters, f"{node_fqn}/list_parameters")
        self.describe = node.create_client(DescribeParameters, f"{node_fqn}/describe_parameters")
        self.get = node.create_client(GetParameters, f"{node_fqn}/get_parameters")
        self.types = node.create_client(GetParameterTypes, f"{node_fqn}/get_parameter_types")
        for c in (self.list, self.describe, self.get, self.types):
            assert c.wait_for_service(timeout_sec=qh.SERVICE_WAIT_S), f"{c.srv_name} not in the graph"

    @staticmethod
    def call(client, request, what: str, timeout: float = qh.SERVICE_WAIT_S / 3):
        response = client.call(request, timeout_sec=timeout)
        assert response is not None, f"no reply to {what} within {timeout} s"
        return response


def test_parameter_services_answer_replies_of_any_size(ros, launcher):
    launcher.start("controller")
    ros.wait_for_nodes(["controller"])
    s = Services(ros, "/controller")
    # A small call first: the graph can show a service a moment before its
    # request reader is matched with ours (the harness's ParameterClient retries
    # for that reason); this one may be retried, the large ones below may not.
    qh.ParameterClient._call(s.list, ListParameters.Request(prefixes=["controller_type"]))

    # What `ros2 param list /controller` sends: no prefix, depth 0.
    names = list(s.call(s.list, ListParameters.Request(), "list_parameters without prefix").result.names)
    assert len(names) >= 40 and "controller_type" in names and "gains.pid.position_kp" in names, names

    described = s.call(s.describe, DescribeParameters.Request(names=names), "describe_parameters of every name")
    assert [d.name for d in described.descriptors] == names
    values = s.call(s.get, GetParameters.Request(names=names), "get_parameters of every name")
    assert len(values.values) == len(names)
    assert all(v.type != ParameterType.PARAMETER_NOT_SET for v in values.values)
    types = s.call(s.types, GetParameterTypes.Request(names=names), "get_parameter_types of every name")
    assert [v.type for v in values.values] == list(types.types)

    # Larger still: every name four times in one call (names may repeat).
    big = s.call(s.describe, DescribeParameters.Request(names=names * 4), "describe_parameters of 4x every name")
    assert len(big.descriptors) == 4 * len(names)
    sizes = {what: len(serialize_message(r)) for what, r in [("describe", described), ("get", values),
                                                              ("describe 4x", big)]}
    print(f"\nreply sizes (B): {sizes}")
    assert sizes["describe 4x"] > LARGE_REPLY_BYTES, f"no reply larger than {LARGE_REPLY_BYTES} B: {sizes}"

    # The same clients still get answers afterwards, small and large.
    assert s.call(s.get, GetParameters.Request(names=["controller_type"]), "a small get after").values
    assert len(s.call(s.list, ListParameters.Request(), "list_parameters again").result.names) == len(names)


def help_lines(bin_dir, binary: str) -> dict[str, str]:
    """{name: line} of the parameter list of `binary --help` (one line a
    parameter; a declared struct's line is named `prefix.*`)."""
    out = subprocess.run([str(bin_dir / binary), "--help"], cwd=qh.REPO, capture_output=True, text=True,
                         timeout=30, check=True).stdout
    lines = {}
    for line in out.splitlines():
        m = re.match(r"^  (\S+)\s+(.*)$", line)
        if m:
            lines[m.group(1)] = line
    return lines


def test_descriptors_are_the_declarations(ros, launcher, bin_dir):
    launcher.start("controller")
    launcher.start("reference")
    ros.wait_for_nodes(["controller", "reference"])
    controller = Services(ros, "/controller")
    reference = Services(ros, "/reference")
    qh.ParameterClient._call(controller.list, ListParameters.Request(prefixes=["controller_type"]))
    qh.ParameterClient._call(reference.list, ListParameters.Request(prefixes=["lookahead_steps"]))

    def describe(services, *names):
        r = services.call(services.describe, DescribeParameters.Request(names=list(names)), f"describe {names}")
        return {d.name: d for d in r.descriptors}

    d = describe(controller, "odom_timeout_s", "controller_type", "reconnect_after_s", "gains.pid.position_kp")
    # A start-up double in (0, 60].
    t = d["odom_timeout_s"]
    assert t.type == ParameterType.PARAMETER_DOUBLE
    assert t.read_only is True
    assert [(r.from_value, r.to_value) for r in t.floating_point_range] == [(0.0, 60.0)]
    assert "greater than 0" in t.additional_constraints
    assert t.description.startswith("odometry age (wall s) that starts the failsafe")
    # A start-up double in [0, 3600].
    assert [(r.from_value, r.to_value) for r in d["reconnect_after_s"].floating_point_range] == [(0.0, 3600.0)]
    # A live string with choices.
    c = d["controller_type"]
    assert c.read_only is False
    assert c.type == ParameterType.PARAMETER_STRING
    assert c.additional_constraints == "one of: pid, backstepping, integral_backstepping, se3", \
        c.additional_constraints
    assert not c.floating_point_range and not c.integer_range
    # A live gain (x, y, z), checked with its group.
    g = d["gains.pid.position_kp"]
    assert g.read_only is False and g.type == ParameterType.PARAMETER_DOUBLE_ARRAY
    assert "exactly 3 values" in g.additional_constraints and "`gains.*`" in g.additional_constraints
    assert g.description.startswith("the gains of every law")
    # An integer range.
    lookahead = describe(reference, "lookahead_steps")["lookahead_steps"]
    assert lookahead.type == ParameterType.PARAMETER_INTEGER and lookahead.read_only is True
    assert [(r.from_value, r.to_value, r.step) for r in lookahead.integer_range] == [(0, 1000, 1)]

    # Every parameter of the controller, described in one call, says what its
    # `--help` line (the same declaration) says.
    names = list(controller.call(controller.list, ListParameters.Request(), "list_parameters").result.names)
    described = describe(controller, *names)
    lines = help_lines(bin_dir, "controller")
    for name, desc in described.items():
        assert "(description missing" not in desc.description, name
        if name == "use_sim_time":  # ros2-client's own parameter: no declaration of ours
            continue
        group = next((g for g in lines if g.endswith(".*") and name.startswith(g[:-1])), None)
        line = lines[group] if group else lines.get(name)
        assert line is not None, f"{name} is not in --help"
        assert desc.read_only == line.rstrip().endswith("start-up)"), (name, desc.read_only, line)
        if group is None:
            assert desc.description in line, (name, desc.description, line)
            if desc.floating_point_range:
                r = desc.floating_point_range[0]
                assert f"{r.from_value:g}, {r.to_value:g}]" in line, (name, line)
