"""Start-up configuration, as `ros2 run ... --ros-args` gives it: a ROS 2 params
YAML (`--params-file`), `-p name:=value` (which wins over the file), the
`__ns` / `__node` remaps and topic remaps. Checked through the parameter services and through
behaviour (the controller `status` reports, when the plant stops, how far ahead
the reference node publishes)."""

import textwrap

import quadharness as qh
from quadrotor_msgs.msg import RotorCommand
from rosgraph_msgs.msg import Clock

PARAMS_YAML = """\
# Start-up configuration of a harness test, in the ROS 2 params layout.
/**:
  ros__parameters:
    odom_timeout_s: 0.75
controller:
  ros__parameters:
    controller_type: pid
    gains:
      pid:
        position_kp: [8.0, 8.0, 12.0]
plant:
  ros__parameters:
    duration_s: 1.5
    clock_every_steps: 1
reference:
  ros__parameters:
    lookahead_steps: 30
"""


def write_params(test_log_dir, text=PARAMS_YAML):
    path = test_log_dir / "params.yaml"
    path.write_text(textwrap.dedent(text))
    return path


def fly_short(ros, launcher, *, plant_args, controller_args, reference_args, node="/controller"):
    clock = ros.record(Clock, "/clock")
    flight = qh.start_lockstep_flight(ros, launcher, plant_args=plant_args, controller_args=controller_args,
                                      reference_args=reference_args)
    params = qh.ParameterClient(ros, node)
    params.wait()
    values = params.get("controller_type", "gains.pid.position_kp", "gains.pid.position_kd",
                        "odom_timeout_s", "reference_wait_s")
    report = flight.finish()
    return flight, values, report, clock


def lookahead_seen(flight, clock, expected: int) -> int:
    """How many steps ahead of the last /clock the reference node published.

    Both tails come from other streams than the odometry `Flight.finish` waited
    for: the plant's last /clock (with clock_every_steps 1, the last step's),
    and the reference node's answer to it, from another process, which can reach
    Python well after the plant's last odometry on a loaded machine. So this
    waits for both, as long as they still come in (for the references: until
    `expected` steps ahead, or nothing new for 10 s), and returns what it saw;
    the caller asserts equality, so a node that published further is caught too."""
    last_step_ns = flight.report.steps * qh.STEP_NS

    def newest(recorder, stamp) -> int:
        return max((stamp(m) for m, _ in recorder.messages()), default=-1)

    def clock_stamp(m):
        return qh.stamp_ns(m.clock)

    def reference_stamp(m):
        return qh.stamp_ns(m.header)

    qh.wait_while_progressing(lambda: newest(clock, clock_stamp) >= last_step_ns, clock.count, 10.0,
                              "the last step's /clock")
    last_clock = newest(clock, clock_stamp)
    try:
        qh.wait_while_progressing(
            lambda: newest(flight.references, reference_stamp) >= last_clock + expected * qh.STEP_NS,
            flight.references.count, 10.0, f"references {expected} steps ahead of the last /clock")
    except qh.WaitTimeout:
        pass  # the equality asserted by the caller says how far it got
    return (newest(flight.references, reference_stamp) - last_clock) // qh.STEP_NS


def test_a_params_file_configures_the_nodes(ros, launcher, test_log_dir):
    path = str(write_params(test_log_dir))
    flight, values, report, clock = fly_short(
        ros, launcher, plant_args=["--params-file", path], controller_args=["--params-file", path],
        reference_args=["--params-file", path])
    assert values == {
        "controller_type": "pid",                       # node entry
        "gains.pid.position_kp": [8.0, 8.0, 12.0],      # node entry, nested
        "gains.pid.position_kd": [5.0, 5.0, 6.0],       # not in the file: the gains file's default
        "odom_timeout_s": 0.75,                         # the /** wildcard entry
        "reference_wait_s": 0.5,                        # not in the file: the default
    }
    assert {m.active_controller for m, _ in flight.status.messages()} == {"pid"}
    assert report.steps == report.planned_steps == 1500, report.text      # plant: duration_s 1.5
    assert flight.odom.latest_stamp_ns() == 1500 * qh.STEP_NS
    assert lookahead_seen(flight, clock, 30) == 30                              # reference: lookahead_steps 30


def test_command_line_parameters_win_over_the_file(ros, launcher, test_log_dir):
    path = str(write_params(test_log_dir))
    flight, values, report, clock = fly_short(
        ros, launcher,
        plant_args=["--params-file", path, "-p", "duration_s:=1.0"],
        controller_args=["--params-file", path, "-p", "controller_type:=integral_backstepping",
                         "-p", "gains.pid.position_kp:=[7.0, 7.0, 11.0]", "-p", "reference_wait_s:=0.08"],
        reference_args=["--params-file", path, "-p", "lookahead_steps:=12"])
    assert values == {
        "controller_type": "integral_backstepping",
        "gains.pid.position_kp": [7.0, 7.0, 11.0],
        "gains.pid.position_kd": [5.0, 5.0, 6.0],
        "odom_timeout_s": 0.75,                         # still from the file
        "reference_wait_s": 0.08,
    }
    assert {m.active_controller for m, _ in flight.status.messages()} == {"integral_backstepping"}
    assert report.steps == report.planned_steps == 1000, report.text
    assert lookahead_seen(flight, clock, 12) == 12


def test_namespace_and_node_name_remaps_move_the_whole_vehicle(ros, launcher, test_log_dir):
    path = str(write_params(test_log_dir, """\
        /uav1/fc:
          ros__parameters:
            controller_type: pid
        """))
    ns = ["-r", "__ns:=/uav1"]
    odom = ros.record(qh.Odometry, "/uav1/odom")
    status = ros.record(qh.ControllerStatus, "/uav1/status")
    launcher.start("reference", *ns)
    plant = launcher.start("plant", *ns, "-p", "duration_s:=1.0")
    # The 1 s flight takes a fraction of a second once a controller answers: have
    # Python matched with the plant (it re-sends its first odometry while it waits)
    # before the controller starts, or the flight may be over before Python sees it.
    qh.wait_until(lambda: odom.matched() and odom.count(), 30.0, "the waiting plant's /uav1/odom in Python",
                  context=launcher.tails)
    launcher.start("controller", *ns, "-r", "__node:=fc", "--params-file", path)

    ros.wait_for_nodes(["plant", "fc", "reference"], namespace="/uav1")
    endpoints = ros.wait_for_endpoints("fc", "/uav1", {
        "pub": {
            "/uav1/command": "quadrotor_msgs/msg/RotorCommand",
            "/uav1/status": "quadrotor_msgs/msg/ControllerStatus",
        },
        "sub": {"/uav1/odom": "nav_msgs/msg/Odometry", "/uav1/reference": "quadrotor_msgs/msg/TrajectoryReference"},
        "srv": {"/uav1/fc/set_parameters": "rcl_interfaces/srv/SetParameters"},
    })
    assert "/uav1/clock" not in endpoints["sub"], "/clock is global, not namespaced"
    params = qh.ParameterClient(ros, "/uav1/fc")
    params.wait()
    assert params.get("controller_type") == {"controller_type": "pid"}

    assert plant.wait(60) == 0, plant.tail()
    report = plant.report()
    assert report.steps == report.planned_steps == 1000, report.text
    qh.wait_while_progressing(lambda: odom.latest_stamp_ns() == 1000 * qh.STEP_NS, odom.count, 10.0,
                              "the last /uav1/odom")
    statuses = [m for m, _ in status.messages()]
    assert statuses and {m.active_controller for m in statuses} == {"pid"}
    # Nothing of this vehicle is on the root namespace's topics.
    topics = dict(ros.node.get_topic_names_and_types())
    assert not {"/odom", "/command", "/status", "/reference"} & set(topics), sorted(topics)


def test_topic_remaps_put_the_vehicle_on_the_users_topic_names(ros, launcher):
    """`-r odom:=/vehicle/state -r command:=/vehicle/rotor_command`, given to the
    plant and the controller as a launch file would, moves those two topics and
    nothing else, and the flight flies on them."""
    remaps = ["-r", "odom:=/vehicle/state", "-r", "command:=/vehicle/rotor_command"]
    state = ros.record(qh.Odometry, "/vehicle/state")
    commands = ros.record(RotorCommand, "/vehicle/rotor_command")
    launcher.start("reference")
    plant = launcher.start("plant", *remaps, "-p", "duration_s:=1.0")
    # As in the namespace test: Python matched before the (short) flight starts.
    qh.wait_until(lambda: state.matched() and state.count(), 30.0, "the waiting plant's /vehicle/state in Python",
                  context=launcher.tails)
    launcher.start("controller", *remaps)

    endpoints = ros.wait_for_endpoints("controller", "/", {
        "pub": {"/vehicle/rotor_command": "quadrotor_msgs/msg/RotorCommand",
                "/status": "quadrotor_msgs/msg/ControllerStatus"},
        "sub": {"/vehicle/state": "nav_msgs/msg/Odometry", "/reference": "quadrotor_msgs/msg/TrajectoryReference"},
    })
    assert "/odom" not in endpoints["sub"] and "/command" not in endpoints["pub"], endpoints
    assert plant.wait(60) == 0, plant.tail()
    report = plant.report()
    assert report.steps == report.planned_steps == 1000, report.text
    qh.wait_while_progressing(lambda: state.latest_stamp_ns() == 1000 * qh.STEP_NS, state.count, 10.0,
                              "the last /vehicle/state")
    qh.wait_while_progressing(lambda: commands.latest_stamp_ns() >= 999 * qh.STEP_NS, commands.count, 10.0,
                              "the command of the last step on /vehicle/rotor_command")
    # Python matches the controller's writer a moment after the flight has begun:
    # from the first command it saw, every step was answered on the new name.
    answered = {qh.stamp_ns(m.header) // qh.STEP_NS for m, _ in commands.messages()}
    missing = set(range(min(answered), 1000)) - answered
    assert not missing, f"steps without a command on /vehicle/rotor_command: {sorted(missing)[:10]}"
    topics = dict(ros.node.get_topic_names_and_types())
    assert not {"/odom", "/command"} & set(topics), sorted(topics)
