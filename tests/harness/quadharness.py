"""Helpers of the rclpy harness: the processes, the ROS 2 side, graph waits,
recorders, parameter calls and lock-step flights.

Everything here talks to the nodes the way any ROS 2 user would: over DDS, with
rclpy, knowing only the topics, types, parameters and services the nodes document.
The fixtures that use these helpers live in conftest.py. Pairing the recorded
messages and the tracking figures computed from them are flight_figures.py's
(shared with the container check, docker/check_flight.py); `build_track` below
only hands it the recordings.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable, Optional

import numpy as np
import rclpy
import rclpy.executors
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message

from nav_msgs.msg import Odometry
from quadrotor_msgs.msg import ControllerStatus, TrajectoryReference
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters

import flight_figures as ff

REPO = Path(__file__).resolve().parents[2]

#: The scenario the harness's flights fly (the nodes' default): its step and metrics settings.
PAPER = ff.load_scenario(REPO / "config" / "scenarios" / "paper.yaml")
#: Its step: stamps are k * DT_S.
DT_S = PAPER.dt_s
#: Stamps in nanoseconds are whole steps: k * STEP_NS.
STEP_NS = PAPER.step_ns
#: A header's (or a builtin_interfaces/Time's) stamp in nanoseconds.
stamp_ns = ff.stamp_ns

#: Topics the harness records; the depth holds a whole 60 s flight at 1 kHz, so a
#: Python side that falls behind for a while loses nothing (the recorders only
#: append raw bytes in the callback; decoding happens after the flight).
RECORD_DEPTH = 70_000


def qos(depth: int = 10) -> QoSProfile:
    """Reliable, keep-last, volatile: what the nodes use (their history is 10)."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.VOLATILE,
    )


def step_of(ns: int) -> int:
    """The step index of a stamp of the paper scenario (ff.OffGrid if it is none)."""
    return ff.step_of(ns, STEP_NS)


# --------------------------------------------------------------------------------
# waiting on conditions (never a fixed sleep: every wait polls a condition with a
# deadline and says what it waited for when it gives up; the one pause, keeping a
# node's start-up apart from rclpy's, is PARTICIPANT_SETTLE_S below, and says why)
# --------------------------------------------------------------------------------


class WaitTimeout(AssertionError):
    pass


def wait_until(predicate: Callable[[], object], timeout: float, what: str, poll: float = 0.01,
               context: Callable[[], str] | None = None):
    """Polls `predicate` until it returns something truthy (returned) or `timeout`
    seconds pass (WaitTimeout naming `what`, plus `context()` when given)."""
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() >= deadline:
            extra = f"\n{context()}" if context else ""
            raise WaitTimeout(f"timed out after {timeout:.1f} s waiting for {what}{extra}")
        time.sleep(poll)


def wait_while_progressing(predicate: Callable[[], object], progress: Callable[[], int], stall: float,
                           what: str, limit: float = 300.0, poll: float = 0.01,
                           context: Callable[[], str] | None = None):
    """As `wait_until`, for a backlog that Python works through: gives up only when
    `progress()` (a count that grows while messages still arrive) has not grown for
    `stall` seconds, or after `limit` seconds in all. On a loaded 2-core machine the
    rclpy executor can be many seconds behind the 1 kHz streams at the end of a
    flight; that is slow, not lost, and must not fail a test, while a message that
    never comes still does (the count stops growing)."""
    start = time.monotonic()
    last_count, last_change = progress(), start
    while True:
        value = predicate()
        if value:
            return value
        now = time.monotonic()
        count = progress()
        if count != last_count:
            last_count, last_change = count, now
        if now - last_change >= stall or now - start >= limit:
            extra = f"\n{context()}" if context else ""
            why = f"nothing new for {stall:.1f} s" if now - last_change >= stall else f"{limit:.0f} s in all"
            raise WaitTimeout(f"gave up waiting for {what} after {now - start:.1f} s ({why}; "
                              f"{count} messages received){extra}")
        time.sleep(poll)


# --------------------------------------------------------------------------------
# processes
# --------------------------------------------------------------------------------


class NodeProcess:
    """One node binary in its own process group (its own session), with stdout
    and stderr captured to files in the test's log directory."""

    def __init__(self, name: str, argv: list[str], env: dict[str, str], log_dir: Path,
                 report_path: Path | None = None):
        self.name = name
        self.argv = argv
        self.out_path = log_dir / f"{name}.out.log"
        self.err_path = log_dir / f"{name}.err.log"
        #: Where a plant writes its flight report (its `report_file`), None for the other nodes.
        self.report_path = report_path
        with open(self.out_path, "wb") as out, open(self.err_path, "wb") as err:
            out.write(("$ " + " ".join(argv) + "\n").encode())
            out.flush()
            self.popen = subprocess.Popen(
                argv, cwd=REPO, env=env, stdin=subprocess.DEVNULL, stdout=out, stderr=err,
                start_new_session=True,  # own session => own process group, pgid == pid
            )
        self.pgid = self.popen.pid
        self.started_at = time.monotonic()

    @property
    def pid(self) -> int:
        return self.popen.pid

    def running(self) -> bool:
        return self.popen.poll() is None

    def _signal_group(self, sig: int) -> None:
        # Only while the leader is not reaped: after that the group id may be reused.
        if self.popen.poll() is None:
            try:
                os.killpg(self.pgid, sig)
            except ProcessLookupError:
                pass

    def pause(self) -> None:
        self._signal_group(signal.SIGSTOP)

    def resume(self) -> None:
        self._signal_group(signal.SIGCONT)

    def kill(self) -> int:
        """SIGKILL to the whole group (a crash, as far as the others can tell)."""
        self._signal_group(signal.SIGKILL)
        return self.popen.wait(10)

    def stop(self, grace: float = 5.0) -> Optional[int]:
        """SIGTERM to the group (the nodes shut down cleanly on it), SIGKILL after `grace` s."""
        if self.popen.poll() is not None:
            return self.popen.returncode
        self._signal_group(signal.SIGCONT)  # a paused group cannot handle SIGTERM
        self._signal_group(signal.SIGTERM)
        try:
            return self.popen.wait(grace)
        except subprocess.TimeoutExpired:
            self._signal_group(signal.SIGKILL)
            return self.popen.wait(10)

    def wait(self, timeout: float) -> int:
        try:
            return self.popen.wait(timeout)
        except subprocess.TimeoutExpired:
            raise WaitTimeout(f"{self.name} did not exit within {timeout:.0f} s\n{self.tail()}") from None

    def stdout(self) -> str:
        return self.out_path.read_text(errors="replace")

    def has_report(self) -> bool:
        """Whether the plant has written its flight report (at the end of its
        flight, before it keeps its writers for `linger_s` or exits)."""
        return self.report_path is not None and self.report_path.is_file()

    def report(self, timeout: float = 30.0) -> "PlantReport":
        """The plant's flight report: waits for the file to appear, for up to
        `timeout` s, or until the plant has exited without writing it."""
        assert self.report_path is not None, f"{self.name} writes no flight report"
        wait_until(lambda: self.has_report() or not self.running(), timeout, f"the flight report of {self.name}",
                   context=self.tail)
        assert self.has_report(), f"{self.name} wrote no flight report to {self.report_path}\n{self.tail()}"
        return PlantReport.from_json(json.loads(self.report_path.read_text()))

    def stderr(self) -> str:
        return self.err_path.read_text(errors="replace")

    def tail(self, lines: int = 25) -> str:
        parts = []
        for label, path in (("stdout", self.out_path), ("stderr", self.err_path)):
            text = path.read_text(errors="replace").splitlines()
            if text:
                parts.append(f"--- {self.name} {label} (last {min(lines, len(text))} of {len(text)} lines, "
                             f"{path}) ---\n" + "\n".join(text[-lines:]))
        return "\n".join(parts) or f"--- {self.name}: no output ---"


#: How long an rclpy participant must have been up before a node starts beside it.
#: rustdds 0.15 (the nodes) and Fast DDS (rclpy) race when a node starts within
#: about a second of the rclpy participant: in about 1 start in 7 on the 2-core
#: machine under load, some of the node's endpoint announcements (SEDP) never
#: reach Fast DDS, so the rclpy graph never shows them (seen: the controller's
#: /command publisher and all its parameter services), while data between the
#: Rust nodes flows. Measured 2026-12-14 with tests/harness/test_graph.py's
#: checks: 3 failures in 20 with the nodes started right after rclpy, none in 10
#: with rclpy up 5 s before, none in 10 with rclpy started 3 s after the nodes.
#: This is not a wait for discovery (that is always watched on the graph); it
#: keeps the two start-ups apart. docs/nodes.md, "Known issues".
PARTICIPANT_SETTLE_S = 2.0

#: When each live RosSide's participant was created, by domain id.
_participant_created: dict[int, float] = {}


class Launcher:
    """Starts the node binaries on one domain; `stop_all` ends every group it started."""

    def __init__(self, bin_dir: Path, domain_id: int, log_dir: Path,
                 extra_env: dict[str, str] | None = None):
        self.bin_dir = bin_dir
        self.domain_id = domain_id
        self.log_dir = log_dir
        self.extra_env = dict(extra_env or {})
        self.processes: list[NodeProcess] = []
        self._names: dict[str, int] = {}

    def env(self) -> dict[str, str]:
        env = dict(os.environ)
        env.update(self.extra_env)
        env["ROS_DOMAIN_ID"] = str(self.domain_id)
        env.setdefault("ROS_DISTRO", "jazzy")
        env.setdefault("RUST_BACKTRACE", "1")
        return env

    def start(self, binary: str, *ros_args: str, label: str | None = None,
              netns: str | None = None) -> NodeProcess:
        """`binary` (plant, controller, reference) with `--ros-args ros_args...`;
        in the network namespace `netns` when given (`ip netns exec`, which
        execs the binary: the process is the node itself). A plant writes its
        flight report into the log directory (`NodeProcess.report`)."""
        path = self.bin_dir / binary
        assert path.is_file(), f"{path} not built (tests/harness/run.sh builds it)"
        label = label or binary
        n = self._names.get(label, 0)
        self._names[label] = n + 1
        name = label if n == 0 else f"{label}-{n + 1}"
        argv = [str(path)] + (["--ros-args", *ros_args] if ros_args else [])
        if netns is not None:
            argv = ["ip", "netns", "exec", netns] + argv
        report_path = None
        if binary == "plant":
            report_path = self.log_dir / f"{name}.report.json"
            argv += ([] if ros_args else ["--ros-args"]) + ["-p", f"report_file:={report_path}"]
        created = _participant_created.get(self.domain_id)
        if created is not None:
            time.sleep(max(0.0, created + PARTICIPANT_SETTLE_S - time.monotonic()))
        process = NodeProcess(name, argv, self.env(), self.log_dir, report_path)
        self.processes.append(process)
        return process

    def stop_all(self) -> None:
        for p in reversed(self.processes):
            try:
                p.stop()
            except Exception:  # noqa: BLE001 - keep stopping the others
                p._signal_group(signal.SIGKILL)

    def tails(self) -> str:
        return "\n".join(p.tail() for p in self.processes)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop_all()


# --------------------------------------------------------------------------------
# the ROS 2 side
# --------------------------------------------------------------------------------


class RosSide:
    """An rclpy context on one domain with one node, spun by a single-threaded
    executor in a background thread (callbacks only append; tests wait on the
    recorded data from the main thread)."""

    def __init__(self, domain_id: int, node_name: str = "harness"):
        self.domain_id = domain_id
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node(node_name, context=self.context)
        _participant_created[domain_id] = time.monotonic()
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, name=f"rclpy-spin-{domain_id}", daemon=True)
        self._spin_error: BaseException | None = None
        self._thread.start()

    def _spin(self):
        try:
            self.executor.spin()
        except BaseException as e:  # noqa: BLE001 - reported by check()
            if self.context.ok():
                self._spin_error = e

    def check(self):
        if self._spin_error is not None:
            raise self._spin_error

    def close(self):
        _participant_created.pop(self.domain_id, None)
        try:
            self.executor.shutdown(timeout_sec=5)
        finally:
            self._thread.join(5)
            try:
                self.node.destroy_node()
            finally:
                rclpy.shutdown(context=self.context)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # --- recorders ---------------------------------------------------------------

    def record(self, msg_type, topic: str, depth: int = RECORD_DEPTH) -> "Recorder":
        return Recorder(self, msg_type, topic, depth)

    # --- graph -------------------------------------------------------------------

    def nodes(self) -> set[tuple[str, str]]:
        return set(self.node.get_node_names_and_namespaces())

    def wait_for_nodes(self, names: Iterable[str], namespace: str = "/", timeout: float = 30.0):
        want = {(n, namespace) for n in names}
        return wait_until(lambda: want <= self.nodes(), timeout, f"nodes {sorted(want)} in the graph",
                          context=lambda: f"graph has {sorted(self.nodes())}")

    def endpoints_by_node(self, name: str, namespace: str = "/") -> dict[str, dict[str, set[str]]]:
        """{'pub': {topic: {types}}, 'sub': ..., 'srv': ...} of one node, as the graph shows them."""
        out: dict[str, dict[str, set[str]]] = {"pub": {}, "sub": {}, "srv": {}}
        getters = {
            "pub": self.node.get_publisher_names_and_types_by_node,
            "sub": self.node.get_subscriber_names_and_types_by_node,
            "srv": self.node.get_service_names_and_types_by_node,
        }
        for kind, get in getters.items():
            try:
                for topic, types in get(name, namespace):
                    out[kind].setdefault(topic, set()).update(types)
            except Exception:  # noqa: BLE001 - the node is not (yet) in the graph
                pass
        return out

    def wait_for_endpoints(self, name: str, namespace: str, expected: dict[str, dict[str, str]],
                           timeout: float = 30.0):
        """Waits until node `name` shows every `expected[kind][topic] = type`."""

        def missing():
            have = self.endpoints_by_node(name, namespace)
            return [(k, t, ty) for k, topics in expected.items() for t, ty in topics.items()
                    if ty not in have[k].get(t, set())]

        wait_until(lambda: not missing(), timeout, f"the endpoints of {namespace.rstrip('/')}/{name}",
                   context=lambda: f"missing {missing()}; node shows {self.endpoints_by_node(name, namespace)}")
        return self.endpoints_by_node(name, namespace)

    def publisher(self, msg_type, topic: str, depth: int = 10):
        return self.node.create_publisher(msg_type, topic, qos(depth))

    def wait_matched(self, publisher, node_name: str, timeout: float = 30.0):
        """Waits until `node_name` subscribes `publisher`'s topic in the graph and the
        publisher is matched with every subscription the graph shows."""
        topic = publisher.topic_name

        def ready():
            subs = self.node.get_subscriptions_info_by_topic(topic)
            return (any(s.node_name == node_name for s in subs)
                    and publisher.get_subscription_count() >= len(subs))

        wait_until(ready, timeout, f"{topic} matched with {node_name}")


class Recorder:
    """Every message of one topic with its DDS reception time, stored raw in the
    callback (cheap enough for 1 kHz streams) and decoded on demand."""

    def __init__(self, ros: RosSide, msg_type, topic: str, depth: int):
        self.msg_type = msg_type
        self.topic = topic
        self._raw: list[tuple[bytes, int]] = []
        self._decoded: list[tuple[object, int]] = []
        self._lock = threading.Lock()
        self.subscription = ros.node.create_subscription(msg_type, topic, self._on_message, qos(depth), raw=True)

    def _on_message(self, raw, info):
        self._raw.append((raw, info["received_timestamp"]))

    def count(self) -> int:
        return len(self._raw)

    def matched(self) -> int:
        return self.subscription.get_publisher_count()

    def _decode(self) -> list[tuple[object, int]]:
        with self._lock:
            n = len(self._raw)
            for raw, rx in self._raw[len(self._decoded):n]:
                self._decoded.append((deserialize_message(raw, self.msg_type), rx))
            return self._decoded[:n]

    def messages(self, exclude: Iterable[object] = ()) -> list[tuple[object, int]]:
        """(message, reception time in ns) in arrival order; `exclude` drops the
        messages equal to one of these (our own injections, which our own
        subscriptions receive too)."""
        excluded = {message_key(m) for m in exclude}
        decoded = self._decode()
        if not excluded:
            return decoded
        return [d for d in decoded if message_key(d[0]) not in excluded]

    def latest(self):
        """The newest message, decoded (None before the first)."""
        if not self._raw:
            return None
        raw, _ = self._raw[-1]
        return deserialize_message(raw, self.msg_type)

    def latest_stamp_ns(self) -> int:
        m = self.latest()
        return -1 if m is None else stamp_ns(m.header)

    def wait_for_count(self, n: int, timeout: float, what: str | None = None):
        return wait_until(lambda: self.count() >= n, timeout, what or f"{n} messages on {self.topic}")


def message_key(msg) -> tuple:
    """Every field of a message, flattened, NaN-aware (NaN != NaN otherwise), for
    telling messages apart. (Comparing serialized bytes does not work: the CDR
    padding bytes are not initialised.)"""
    out = []

    def walk(v):
        if hasattr(v, "get_fields_and_field_types"):
            for name in v.get_fields_and_field_types():
                walk(getattr(v, name))
        elif isinstance(v, (list, tuple, np.ndarray)):
            out.append(len(v))
            for x in v:
                walk(x)
        elif isinstance(v, float) and math.isnan(v):
            out.append("nan")
        else:
            out.append(v.item() if isinstance(v, np.generic) else v)

    walk(msg)
    return tuple(out)


# --------------------------------------------------------------------------------
# parameters
# --------------------------------------------------------------------------------


def parameter(name: str, value) -> Parameter:
    """An rcl_interfaces/Parameter of the type Python's `value` has (lists of
    floats are double arrays)."""
    v = ParameterValue()
    if isinstance(value, bool):
        v.type, v.bool_value = ParameterType.PARAMETER_BOOL, value
    elif isinstance(value, int):
        v.type, v.integer_value = ParameterType.PARAMETER_INTEGER, value
    elif isinstance(value, float):
        v.type, v.double_value = ParameterType.PARAMETER_DOUBLE, value
    elif isinstance(value, str):
        v.type, v.string_value = ParameterType.PARAMETER_STRING, value
    elif isinstance(value, (list, tuple)) and all(isinstance(x, float) for x in value):
        v.type, v.double_array_value = ParameterType.PARAMETER_DOUBLE_ARRAY, list(value)
    elif isinstance(value, (list, tuple)) and all(isinstance(x, str) for x in value):
        v.type, v.string_array_value = ParameterType.PARAMETER_STRING_ARRAY, list(value)
    else:
        raise TypeError(f"no parameter type for {value!r}")
    return Parameter(name=name, value=v)


def python_value(v: ParameterValue):
    """The Python value of an rcl_interfaces/ParameterValue."""
    t = v.type
    if t == ParameterType.PARAMETER_NOT_SET:
        return None
    if t == ParameterType.PARAMETER_BOOL:
        return v.bool_value
    if t == ParameterType.PARAMETER_INTEGER:
        return v.integer_value
    if t == ParameterType.PARAMETER_DOUBLE:
        return v.double_value
    if t == ParameterType.PARAMETER_STRING:
        return v.string_value
    if t == ParameterType.PARAMETER_DOUBLE_ARRAY:
        return [float(x) for x in v.double_array_value]
    if t == ParameterType.PARAMETER_INTEGER_ARRAY:
        return [int(x) for x in v.integer_array_value]
    if t == ParameterType.PARAMETER_STRING_ARRAY:
        return list(v.string_array_value)
    if t == ParameterType.PARAMETER_BOOL_ARRAY:
        return [bool(x) for x in v.bool_array_value]
    return bytes(v.byte_array_value)


#: How long a service may take to appear in the graph, or to answer, before a
#: test gives up: a hang guard, not a figure. Discovery of a node's services
#: beside three builds on a 2-core machine (load average 9 to 13) took longer
#: than the 30 s once used.
SERVICE_WAIT_S = 120.0


class ParameterClient:
    """The standard parameter services of one node (`/ns/name/get_parameters`, ...)."""

    def __init__(self, ros: RosSide, node_fqn: str):
        self.node_fqn = node_fqn.rstrip("/")
        self._get = ros.node.create_client(GetParameters, f"{self.node_fqn}/get_parameters")
        self._set = ros.node.create_client(SetParameters, f"{self.node_fqn}/set_parameters")

    def wait(self, timeout: float = SERVICE_WAIT_S):
        for client in (self._get, self._set):
            assert client.wait_for_service(timeout_sec=timeout), \
                f"service {client.srv_name} not in the graph after {timeout} s"

    @staticmethod
    def _call(client, request, timeout: float = SERVICE_WAIT_S / 3, attempts: int = 3):
        # The graph can show a service a moment before its request reader is
        # matched with ours, and the first request of a client is then lost: retry
        # (the calls made here are idempotent).
        for _ in range(attempts):
            response = client.call(request, timeout_sec=timeout)
            if response is not None:
                return response
        raise WaitTimeout(f"no response from {client.srv_name} to {attempts} requests of {timeout} s")

    def get(self, *names: str) -> dict[str, object]:
        response = self._call(self._get, GetParameters.Request(names=list(names)))
        assert len(response.values) == len(names), f"asked for {names}, got {len(response.values)} values"
        return {n: python_value(v) for n, v in zip(names, response.values)}

    def set(self, name: str, value=None, *, raw: Parameter | None = None):
        """Sets one parameter; returns its SetParametersResult (successful, reason)."""
        p = raw if raw is not None else parameter(name, value)
        response = self._call(self._set, SetParameters.Request(parameters=[p]))
        assert len(response.results) == 1
        return response.results[0]


# --------------------------------------------------------------------------------
# a flight
# --------------------------------------------------------------------------------


#: The `linger_s` of the harness's lock-step plants: until Flight.finish has the
#: last odometry and stops the plant (a cap, not a wait).
PLANT_LINGER_S = 300.0


@dataclass
class PlantReport:
    """The plant's flight report (the JSON of its `report_file`:
    quad_node_core's flight report, documented in docs/nodes.md)."""

    steps: int
    planned_steps: int
    wall_time_s: float
    interrupted: bool
    #: The tracking figures (metrics.json's, for this flight).
    figures: dict
    #: The whole report, every counter by its name.
    fields: dict

    @classmethod
    def from_json(cls, report: dict) -> "PlantReport":
        return cls(report["steps"], report["planned_steps"], report["wall_time_s"], report["interrupted"],
                   report["metrics"], report)

    def __getitem__(self, name: str):
        """A counter or figure of the report by its name (`report["failsafe_steps"]`)."""
        return self.fields[name]

    @property
    def text(self) -> str:
        """The report, for an assertion's message: a line of what was flown, then all of it."""
        return (f"plant: {self.steps} of {self.planned_steps} steps in {self.wall_time_s:.2f} s of wall time"
                f"{', interrupted' if self.interrupted else ''}\n{json.dumps(self.fields, indent=1, sort_keys=True)}")


@dataclass
class Flight:
    """A lock-step flight: the three nodes, and recorders that were matched with the
    plant and the reference node before the first step, so they see every step."""

    ros: RosSide
    launcher: Launcher
    plant: NodeProcess
    reference: NodeProcess
    controller: Optional[NodeProcess]
    odom: Recorder
    references: Recorder
    status: Optional[Recorder]
    report: Optional[PlantReport] = None
    deterministic: bool = False

    def sim_time_s(self) -> float:
        """The newest simulated time seen here: from the odometry, or from `status`
        (50 Hz of simulated time, so it reaches Python promptly even when the 1 kHz
        streams queue up in the executor)."""
        latest = self.odom.latest_stamp_ns()
        if self.status is not None:
            latest = max(latest, self.status.latest_stamp_ns())
        return latest / 1e9

    def wait_sim_time(self, t_s: float, stall: float = 20.0, limit: float = 600.0):
        """Until Python has seen simulated time `t_s` (or the plant has ended). As
        long as the flight still comes in: a lock-step flight goes at whatever
        pace the slowest reader keeps (Python's, beside two CPU hogs: 350
        steps/s, 27 s of flight in over a minute, once past a fixed 60 s wait);
        given up after `stall` s without a new message, or `limit` s in all."""
        def progress() -> int:
            return self.odom.count() + (self.status.count() if self.status is not None else 0)

        wait_while_progressing(lambda: self.sim_time_s() >= t_s or not self.plant.running(), progress, stall,
                               f"simulated time {t_s} s", limit=limit, context=self.launcher.tails)
        assert self.sim_time_s() >= t_s, f"the plant ended at {self.sim_time_s()} s before {t_s} s\n" \
                                         + self.launcher.tails()

    def finish(self, timeout: float = 900.0, stall: float = 30.0) -> PlantReport:
        """Waits for the end of the flight and its tail in Python, stops the plant;
        its report. Waits as long as the flight still moves here (the newest
        odometry stamp grows: the waiting plant's re-sends do not count), for up
        to `timeout` s in all: a 60 s lock-step flight took over 240 s beside two
        CPU hogs on a loaded 2-core machine (200 steps/s), while a stalled one
        is given up on after `stall` s."""
        if os.environ.get("QUAD_HARNESS_PROGRESS"):
            # Once a second: messages received in Python, and the newest odometry stamp.
            deadline = time.monotonic() + timeout
            while self.plant.running() and not self.plant.has_report() and time.monotonic() < deadline:
                try:
                    self.plant.popen.wait(1.0)
                except subprocess.TimeoutExpired:
                    print(f"progress: odom {self.odom.count()} references {self.references.count()} "
                          f"t {self.sim_time_s():.3f} s", flush=True)
        # The report comes when the flight is over; the plant then keeps its
        # writers (linger_s) so the tail of the flight still reaches Python however
        # far behind the executor is, and is stopped here once Python has it.
        wait_while_progressing(lambda: self.plant.has_report() or not self.plant.running(),
                               self.odom.latest_stamp_ns, stall, "the plant's report", limit=timeout, poll=0.05,
                               context=self.launcher.tails)
        self.report = self.plant.report()
        last_ns = self.report.steps * STEP_NS
        # The last odometry is the state after the last step. Everything before it
        # was delivered first (reliable, in order), so this waits for the tail.
        try:
            wait_while_progressing(lambda: self.odom.latest_stamp_ns() >= last_ns, self.odom.count, 10.0,
                                   f"the last odometry (stamp {last_ns} ns) in Python")
            # The references of every step flown too (build_track pairs each step
            # with its own): another writer, in another process, whose stream can
            # reach Python well after the odometry on a loaded machine (seen: the
            # last 4,210 steps' references still missing once the odometry was
            # all in, beside two CPU hogs). One writer, reliable and in order: the
            # last step's reference says the ones before it are in.
            last_step_ns = (self.report.steps - 1) * STEP_NS
            wait_while_progressing(lambda: self.newest_reference_ns() >= last_step_ns, self.references.count, 10.0,
                                   f"the reference of the last step (stamp {last_step_ns} ns) in Python", poll=0.1)
        finally:
            rc = self.plant.stop()
        assert rc == 0, f"plant exited with {rc}\n{self.launcher.tails()}"
        return self.report

    def newest_reference_ns(self) -> int:
        """The largest reference stamp received (-1 before the first): the newest
        in arrival order is not it when the reference node re-sends a window."""
        return max((stamp_ns(m.header) for m, _ in self.references.messages()), default=-1)

    def assert_deterministic(self):
        """After `finish`: the controller answered every odometry with the reference
        of its own stamp (it never said REFERENCE_FALLBACK), and the plant had a
        reference for every step it flew (its figures cover them all)."""
        assert self.report is not None, "finish() first"
        assert self.controller is not None and self.deterministic, "a flight started with deterministic=True"
        log = self.controller.stderr()
        assert REFERENCE_FALLBACK not in log, \
            "the controller flew a step without its stamped reference:\n" + self.controller.tail()
        assert self.report["steps_without_reference"] == 0, self.report.text


#: The controller flags of a deterministic lock-step flight: the reference of each
#: odometry's own stamp (`stamped`: never the newest one held, whatever the
#: reference node's progress), waited for up to 10 s of wall time before the
#: newest earlier one is flown instead. With the default `auto` and 0.5 s, a
#: reference node stalled for half a second on a loaded machine makes the
#: controller fly one step on a reference a step old (and, in `auto`, the
#: following ones on the newest held), which moves the flight by about 1e-7 m:
#: enough to fail a comparison with the in-process flight at 1e-9
#: (crates/quad-node-core/src/controller.rs, the module docs and `on_tick`).
#: `stamped` also waits out a failsafe before the first answer, which forgets the
#: references received so far (the waiting plant's repeated /clock makes the
#: reference node send its window again).
DETERMINISTIC_CONTROLLER_ARGS = ("-p", "reference_mode:=stamped", "-p", "reference_wait_s:=10.0")
#: What the controller says when it flies an odometry without its own stamped
#: reference (its `reference_wait_s` ran out).
REFERENCE_FALLBACK = "no reference for t ="
#: The streams a waiting lock-step plant re-sends with its first odometry, every
#: 0.2 s at most, until a command answers it (resolved names, root namespace).
RESENT_WHILE_WAITING = frozenset({"/odom", "/tf", "/clock"})
def start_lockstep_flight(ros: RosSide, launcher: Launcher, *, plant_args: Iterable[str] = (),
                          controller_args: Iterable[str] | None = (), reference_args: Iterable[str] = (),
                          status: bool = True, timeout: float = 30.0, also: Iterable["Recorder"] = (),
                          deterministic: bool = False) -> Flight:
    """Starts reference and plant, waits (on the graph and the first messages) until
    Python is matched with both, then starts the controller (None: no controller).
    The lock-step plant does not step before a controller answers, and re-sends its
    first odometry and /clock until then, so Python misses nothing of the flight.

    `also`: further recorders (made by the caller, before this call) to have
    matched before the controller starts: every one matched in Python's graph,
    and the streams the waiting plant re-sends (/odom, /tf, /clock) with a first
    message, which proves their writer sends to us. Without this, a recorder that
    matches late misses the first steps.

    `deterministic`: the controller with DETERMINISTIC_CONTROLLER_ARGS (before
    `controller_args`, which may override them), for flights compared with the
    in-process one to 1e-9; `Flight.assert_deterministic` then checks that no
    step was flown on a fallback."""
    also = list(also)
    odom = ros.record(Odometry, "odom")
    references = ros.record(TrajectoryReference, "reference")
    status_rec = ros.record(ControllerStatus, "status") if status else None
    reference = launcher.start("reference", *reference_args)
    plant = launcher.start("plant", "-p", f"linger_s:={PLANT_LINGER_S}", *plant_args)

    def waiting_for() -> list[str]:
        # Matched in the graph, and the re-sent first odometry and references arrived.
        missing = [r.topic for r in (odom, references) if not (r.matched() and r.count())]
        for r in also:
            resent = r.subscription.topic_name in RESENT_WHILE_WAITING
            if not r.matched() or (resent and not r.count()):
                missing.append(r.topic + (" (a first message)" if resent and r.matched() else " (matched)"))
        return missing

    wait_until(lambda: not waiting_for(), timeout,
               "the plant's odometry, the reference node's references and the other recorders in Python",
               context=lambda: f"still waiting for {waiting_for()}\n{launcher.tails()}")
    first = odom.messages()[0][0]
    assert stamp_ns(first.header) == 0, "the flight started before Python was matched"
    controller = None
    if controller_args is not None:
        extra = DETERMINISTIC_CONTROLLER_ARGS if deterministic else ()
        controller = launcher.start("controller", *extra, *controller_args)
    return Flight(ros, launcher, plant, reference, controller, odom, references, status_rec,
                  deterministic=deterministic)


def build_track(odom_records, ref_records, steps: int) -> ff.Track:
    """Every step 0..steps-1 of a paper-scenario flight from the recordings
    ((message, reception time) pairs, as `Recorder.messages` returns them):
    ff.build_track, which fails on a missing step or two different messages for one."""
    return ff.build_track((m for m, _ in odom_records), (m for m, _ in ref_records), steps, DT_S)
