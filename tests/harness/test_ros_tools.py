"""What the standard ROS 2 tools see of the nodes (issue 13):

- the parameter services answer requests and replies of any size (`ros2 param
  list` asks for every name in one call), and keep answering afterwards.
"""

from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import DescribeParameters, GetParameters, GetParameterTypes, ListParameters
from rclpy.serialization import serialize_message

import quadharness as qh

#: One answer must be larger than this (four datagrams of rustdds's ~1.3 kB).
LARGE_REPLY_BYTES = 4096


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
            assert c.wait_for_service(timeout_sec=30.0), f"{c.srv_name} not in the graph"

    @staticmethod
    def call(client, request, what: str, timeout: float = 8.0):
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
