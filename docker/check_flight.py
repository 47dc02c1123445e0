"""Flight check from a host of its own: listens to a flight of the `plant`,
`controller` and `reference` nodes over DDS (rclpy, Fast DDS) and computes its
tracking figures from what it receives, independently of the plant.

    python check_flight.py --scenario config/scenarios/paper.yaml \
        --controller integral_backstepping [--mode lockstep|realtime] [--json-out FILE]

What it does:
1. Subscribes to `odom` (nav_msgs/Odometry), `reference`
   (quadrotor_msgs/TrajectoryReference), `status` (quadrotor_msgs/ControllerStatus),
   and `/rosout` (the nodes log their failsafes there with the simulated time);
   with --commands (on in real time) also to `command` (quadrotor_msgs/RotorCommand).
   The 1 kHz topics are stored raw in the callbacks and decoded with rclpy's
   `deserialize_message` after the flight: a reliable reader that falls behind
   slows the writers down (docs/docker.md, finding 3), and decoding each message
   as it comes costs more than the harness's share of two cores at a lock-step
   flight's pace.
2. Prints `check_flight: ready` once it has matched the publishers (lock-step: once
   the plant's first odometry and a reference have arrived, which the plant re-sends
   while it waits for a controller; real time: once the controller's and the
   reference's publishers are seen, before the plant starts). A driver starts the
   rest of the flight after that line, so no sample of the flight is missed.
3. Stops when the odometry of the last step has arrived (or on --timeout-s), pairs
   each odometry with the reference of the same stamp and computes the figures with
   tests/harness/flight_figures.py, the harness's module, which computes them as
   quad_sim's MetricsRecorder does (RMSE from `metrics.transient_s` on, before and
   after the wind onset, the largest error after it, recovery, the steady-state
   mean, the largest tilt). Also: how many of the steps were received, and every
   failsafe the nodes logged, with the largest error during each plant failsafe,
   the drift from the hold point, and the error in the 5 s after it ended.
4. Compares, when --mode lockstep and the scenario and controller have a figure
   below, the RMSE with the in-process figure of docs/flight-core-results.md:
   |rmse - expected| <= 10 % of expected + 1 mm (lock-step runs compute what the
   in-process loop computes, so in practice they agree to rounding). With
   --plant-metrics it also checks that its RMSE equals the one the plant wrote in
   metrics.json (to 1e-9 m) when every step was received.
The fault flights of docker/run.sh are judged on the JSON written here by
docker/flight_checks.py.
Exit code: 0 when every check passed, 1 when one failed, 2 on a usage or set-up error.
"""

from __future__ import annotations

import argparse
import faulthandler
import itertools
import json
import os
import re
import signal
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional

# Jazzy's generated classes check field types only with this set.
os.environ.setdefault("ROS_PYTHON_CHECK_FIELDS", "1")

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests" / "harness"))

import flight_figures as ff  # noqa: E402
import rclpy  # noqa: E402
from rclpy.experimental import EventsExecutor  # noqa: E402
from rclpy.serialization import deserialize_message  # noqa: E402
from rclpy.signals import SignalHandlerOptions  # noqa: E402
from rclpy.task import Future  # noqa: E402
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
import yaml  # noqa: E402

from nav_msgs.msg import Odometry  # noqa: E402
from quadrotor_msgs.msg import ControllerStatus, RotorCommand, TrajectoryReference  # noqa: E402
from rcl_interfaces.msg import Log  # noqa: E402

# In-process RMSE (m) of the paper scenario, from docs/flight-core-results.md
# ("The paper's scenario, in-process"; `cargo run --release -p quad-sim --example paper_metrics`).
EXPECTED_RMSE_M = {
    "paper": {"pid": 0.0224, "backstepping": 0.1373, "integral_backstepping": 0.0213},
}
RELATIVE_TOLERANCE = 0.10
ABSOLUTE_TOLERANCE_M = 0.001
#: Lock-step and every step seen: the plant's RMSE and ours come from the same errors.
PLANT_RMSE_TOLERANCE_M = 1e-9

FAILSAFE_PATTERNS = [
    # plant.rs: the plant's own position hold (real time only).
    ("plant_failsafe_on", re.compile(r"no valid command for [0-9.e-]+ s at t = ([0-9.]+) s")),
    ("plant_failsafe_off", re.compile(r"commands are back at t = ([0-9.]+) s")),
    # controller.rs: hover thrust when odometry stops (no simulated time in the text).
    ("controller_failsafe_on", re.compile(r"no odometry for [0-9.e-]+ s: failsafe")),
    ("controller_failsafe_off", re.compile(r"odometry is back: failsafe off")),
]


def log(message: str) -> None:
    print(f"check_flight: {message}", flush=True)


def scenario_path(name_or_path: str) -> Path:
    """A scenario file, or the name of one under config/scenarios."""
    path = Path(name_or_path)
    named = REPO / "config" / "scenarios" / f"{name_or_path}.yaml"
    return named if not path.exists() and named.exists() else path


@dataclass(frozen=True)
class Event:
    """A failsafe line a node logged to /rosout."""

    wall_s: float
    odometry_count: int  # odometry messages received before it: how far the flight was
    node: str
    kind: str
    sim_t_s: Optional[float]


@dataclass
class Received:
    """What arrived; the callbacks only append (rclpy runs them one by one)."""

    odometry: list[tuple[bytes, float]] = field(default_factory=list)  # (CDR, monotonic arrival)
    references: list[bytes] = field(default_factory=list)
    command_walls: list[float] = field(default_factory=list)  # monotonic arrivals (when they came is what counts)
    status_failsafe: list[bool] = field(default_factory=list)
    events: list[Event] = field(default_factory=list)

    def snapshot(self) -> "Received":
        """A consistent copy to compute on while the executor thread goes on
        (copying a list holds the GIL throughout)."""
        return Received(list(self.odometry), list(self.references), list(self.command_walls),
                        list(self.status_failsafe), list(self.events))


class Listener:
    """The subscriptions, filling a `Received`."""

    def __init__(self, node, dt_s: float, commands: bool):
        self.received = Received()
        self.step_ns = ff.round_half_away(dt_s * ff.NS_PER_S)
        qos = QoSProfile(depth=1000, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)
        node.create_subscription(Odometry, "odom", self.on_odom, qos, raw=True)
        node.create_subscription(TrajectoryReference, "reference", self.on_reference, qos, raw=True)
        node.create_subscription(ControllerStatus, "status", self.on_status, qos)
        rosout_qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        node.create_subscription(Log, "/rosout", self.on_rosout, rosout_qos)
        if commands:
            node.create_subscription(RotorCommand, "command", self.on_command, qos, raw=True)

    def on_odom(self, buf: bytes) -> None:
        self.received.odometry.append((buf, time.monotonic()))

    def on_reference(self, buf: bytes) -> None:
        self.received.references.append(buf)

    def on_command(self, _buf: bytes) -> None:
        self.received.command_walls.append(time.monotonic())

    def on_status(self, msg) -> None:
        self.received.status_failsafe.append(bool(msg.failsafe_active))

    def on_rosout(self, msg) -> None:
        for kind, pattern in FAILSAFE_PATTERNS:
            m = pattern.search(msg.msg)
            if m:
                sim_t = float(m.group(1)) if m.groups() else None
                self.received.events.append(
                    Event(time.monotonic(), len(self.received.odometry), msg.name, kind, sim_t))

    def odometry_step(self, index: int) -> Optional[int]:
        """The step of one received odometry (decoded on its own: cheap once in a while)."""
        odometry = self.received.odometry
        if not odometry:
            return None
        msg = deserialize_message(odometry[index][0], Odometry)
        return ff.step_of(ff.stamp_ns(msg.header), self.step_ns)


@dataclass(frozen=True)
class Decoded:
    """The received messages as rclpy objects, in arrival order."""

    odometry: list[Any]
    odometry_wall_s: list[float]
    references: list[Any]


def decode(received: Received) -> Decoded:
    return Decoded([deserialize_message(b, Odometry) for b, _ in received.odometry],
                   [w for _, w in received.odometry],
                   [deserialize_message(b, TrajectoryReference) for b in received.references])


def plant_failsafe_windows(events: list[Event]) -> list[tuple[float, Optional[float]]]:
    """(start, end or None) of every plant failsafe, in simulated seconds."""
    windows: list[tuple[float, Optional[float]]] = []
    on = None
    for e in events:
        if e.kind == "plant_failsafe_on":
            on = e.sim_t_s
        elif e.kind == "plant_failsafe_off" and on is not None:
            windows.append((on, e.sim_t_s))
            on = None
    if on is not None:
        windows.append((on, None))
    return windows


def largest_gap(walls: list[float], labels: list[int]) -> Optional[tuple[float, int]]:
    """(largest gap between consecutive arrivals, label of the one before it)."""
    gaps = [(b - a, labels[i]) for i, (a, b) in enumerate(zip(walls, walls[1:]))]
    return max(gaps) if gaps else None


def figures(received: Received, sc: ff.Scenario) -> dict[str, Any]:
    """The tracking figures, the failsafes with the error around them, and the
    largest gaps between arrivals (wall time)."""
    steps = sc.steps
    dt = sc.dt_s
    d = decode(received)
    pairing = ff.pair_by_stamp(d.odometry, d.references, dt)
    track = pairing.track(steps)
    odom_steps = [ff.step_of(ff.stamp_ns(m.header), sc.step_ns) for m in d.odometry]
    seen_so_far = list(itertools.accumulate(odom_steps, max))  # the newest step after each arrival
    out: dict[str, Any] = {
        "scenario": sc.name,
        "steps_expected": steps,
        "odometry_received": sum(1 for k in pairing.odometry if 0 <= k <= steps),
        "steps_paired": len(track),
        "odometry_conflicts": len(pairing.odometry_conflicts),
        "reference_conflicts": len(pairing.reference_conflicts),
        "last_step_seen": seen_so_far[-1] if seen_so_far else -1,
        "max_error_m": float(track.error_m.max()) if len(track) else None,
        **ff.tracking_figures(track, sc).as_dict(),
    }
    out["plant_failsafes"] = [ff.hold_window_figures(pairing, track, sc, start, end)
                              for start, end in plant_failsafe_windows(received.events)]

    def last_step_at(e: Event) -> int:
        return seen_so_far[e.odometry_count - 1] if e.odometry_count > 0 else -1

    out["controller_failsafe_events"] = [
        {"kind": e.kind, "odometry_step_then": last_step_at(e), "t_s_approx": last_step_at(e) * dt}
        for e in received.events
        # (its failsafe after the plant's last step is the end of the flight)
        if e.kind.startswith("controller") and last_step_at(e) < steps
    ]
    out["status_with_failsafe"] = sum(received.status_failsafe)
    out["status_messages"] = len(received.status_failsafe)
    if received.command_walls:
        # (by arrival only, not decoded: a failsafe command's stamp is no step's)
        walls = received.command_walls
        gap = largest_gap(walls, list(range(len(walls))))
        out["commands_received"] = len(walls)
        out["largest_command_gap_wall_s"] = gap[0] if gap else None
    # Largest gap between the first odometries of consecutive new steps (lock-step:
    # the plant waiting for a controller; the wait at step 0 is the start).
    first_wall: dict[int, float] = {}
    for k, w in zip(odom_steps, d.odometry_wall_s):
        first_wall.setdefault(k, w)
    ks = sorted(first_wall)
    walls = [first_wall[k] for k in ks]
    gap = largest_gap(walls, ks)
    if gap:
        out["largest_odometry_gap_wall_s"], k = gap
        out["largest_odometry_gap_at_s"] = k * dt
        later = largest_gap(walls[1:], ks[1:]) if ks[0] == 0 else gap
        if later:
            out["largest_odometry_gap_after_start_wall_s"], k = later
            out["largest_odometry_gap_after_start_at_s"] = k * dt
    return out


def verdict(out: dict[str, Any], sc: ff.Scenario, args: argparse.Namespace) -> list[str]:
    """The failures of this flight (empty: passed)."""
    failures = []
    if not out["flight_finished"]:
        failures.append(f"the flight did not finish: last step seen {out['last_step_seen']} of {sc.steps}")
    if out["rmse_m"] is None:
        failures.append("no odometry paired with a reference")
    expected = EXPECTED_RMSE_M.get(sc.name, {}).get(args.controller)
    if args.mode == "lockstep" and expected is not None and not args.no_threshold and out["rmse_m"] is not None:
        limit = RELATIVE_TOLERANCE * expected + ABSOLUTE_TOLERANCE_M
        out["expected_rmse_m"] = expected
        out["allowed_deviation_m"] = limit
        if abs(out["rmse_m"] - expected) > limit:
            failures.append(f"rmse {out['rmse_m']:.6f} m is not within {limit:.6f} m of {expected} m")
        # Lock-step: every step must have been seen after the transient.
        missing = out["steps_expected"] - out["steps_paired"]
        out["steps_missing"] = missing
        if missing > ff.round_half_away(sc.metrics.transient_s / sc.dt_s):
            failures.append(f"{missing} steps without a paired odometry and reference")
    if args.plant_metrics and out["flight_finished"]:
        plant = read_plant_metrics(args.plant_metrics, args.controller)
        if plant is None:
            failures.append(f"no plant metrics in {args.plant_metrics}")
        else:
            out["plant_rmse_m"] = plant.get("rmse_m")
            if out["steps_paired"] == out["steps_expected"] and out["rmse_m"] is not None:
                if abs(plant["rmse_m"] - out["rmse_m"]) > PLANT_RMSE_TOLERANCE_M:
                    failures.append(f"rmse {out['rmse_m']} differs from the plant's {plant['rmse_m']}")
    return failures


STOP: list[bool] = []


def main() -> int:
    # SIGTERM and SIGINT are taken by a watchdog thread (below, says why): block them
    # before anything starts a thread (rclpy.init, the node), so that every thread
    # inherits the mask. (Here, not at import: the unit tests import this module.)
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGTERM, signal.SIGINT})
    # `docker kill -s USR1 <harness>` prints where every thread is.
    faulthandler.register(signal.SIGUSR1, all_threads=True)
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--scenario", default="config/scenarios/paper.yaml", help="scenario YAML (or a name under config/scenarios)"
    )
    ap.add_argument("--controller", default="integral_backstepping")
    ap.add_argument("--mode", choices=["lockstep", "realtime"], default="lockstep")
    ap.add_argument("--commands", action="store_true", help="also subscribe to `command` (on in real time)")
    ap.add_argument("--timeout-s", type=float, default=300.0, help="wall-time limit for the whole flight")
    ap.add_argument("--ready-timeout-s", type=float, default=120.0)
    ap.add_argument("--json-out", help="write the figures here as JSON")
    ap.add_argument("--plant-metrics", help="the plant's metrics.json: its RMSE must equal ours")
    ap.add_argument(
        "--no-threshold",
        action="store_true",
        default=os.environ.get("QUAD_CHECK_THRESHOLD", "1") == "0",
        help="do not compare with docs/flight-core-results.md (also QUAD_CHECK_THRESHOLD=0)",
    )
    args = ap.parse_args()

    path = scenario_path(args.scenario)
    try:
        sc = ff.load_scenario(path)
    except (OSError, KeyError, ValueError, yaml.YAMLError) as e:
        log(f"cannot read scenario {path}: {e}")
        return 2
    steps = sc.steps

    # SIGTERM and SIGINT go to a watchdog thread (sigwait; blocked in every other
    # thread, see the top of the file): the main thread
    # spins rclpy's C++ events executor, which was seen stuck, never returning to
    # Python, after a plant's participant vanished; the watchdog then reports what
    # arrived. (rclpy's Python executors cost too much a message for the thousands
    # of messages a second of a lock-step flight, and a reliable reader that falls
    # behind slows the writers down.)
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("check_flight")
    listener = Listener(node, sc.dt_s, args.commands or args.mode == "realtime")
    log(f"domain {os.environ.get('ROS_DOMAIN_ID', '0')}, scenario {sc.name}, {steps} steps, {args.mode}")
    executor = EventsExecutor()
    executor.add_node(node)
    never = Future()
    start = time.monotonic()
    reporting = threading.Lock()
    state = {"ready": False, "last_step": -1}

    def finish(ready: bool) -> None:
        """Report and end the process (os._exit: rclpy's shutdown can hang too)."""
        with reporting:
            received = listener.received.snapshot()
            if not ready:
                log(f"not ready (odometry {len(received.odometry)}, references {len(received.references)})")
                sys.stdout.flush()
                os._exit(2)
            code = report(received, sc, args, time.monotonic() - start)
            sys.stdout.flush()
            os._exit(code)

    def watchdog() -> None:
        signal.sigwait({signal.SIGTERM, signal.SIGINT})
        STOP.append(True)
        time.sleep(2.0)  # the main thread reports if it is not stuck
        log("the executor did not return: reporting from the watchdog")
        finish(state["ready"])

    threading.Thread(target=watchdog, daemon=True).start()

    def spin_for(seconds: float) -> None:
        executor.spin_until_future_complete(never, timeout_sec=seconds)

    deadline = start + args.ready_timeout_s
    while time.monotonic() < deadline and not STOP:
        spin_for(0.05)
        if args.mode == "lockstep":
            ready = bool(listener.received.references) and listener.odometry_step(0) == 0
        else:
            ready = node.count_publishers("reference") > 0 and node.count_publishers("command") > 0
            if ready:
                spin_for(1.0)  # let the matching finish after discovery
        if ready:
            state["ready"] = True
            break
    if not state["ready"]:
        finish(False)
    log("ready")

    deadline = time.monotonic() + args.timeout_s
    while time.monotonic() < deadline and state["last_step"] < steps and not STOP:
        spin_for(0.05)
        latest = listener.odometry_step(-1)
        if latest is not None:
            state["last_step"] = max(state["last_step"], latest)
    if not STOP:
        spin_for(0.5)  # late references of the last steps
    log("flight over: decoding what arrived")
    finish(True)
    return 0


def report(received: Received, sc: ff.Scenario, args: argparse.Namespace, wall_s: float) -> int:
    """Prints (and writes) the figures and the verdict; returns the exit code."""
    out = figures(received, sc)
    out["controller"] = args.controller
    out["mode"] = args.mode
    out["flight_finished"] = out["last_step_seen"] >= sc.steps
    out["wall_time_s"] = wall_s
    out["failures"] = failures = verdict(out, sc, args)
    text = json.dumps(out, indent=2, sort_keys=True)
    if args.json_out:
        with open(args.json_out, "w", encoding="utf-8") as f:
            f.write(text + "\n")
    print(text, flush=True)
    log("PASS" if not failures else "FAIL: " + "; ".join(failures))
    return 0 if not failures else 1


def read_plant_metrics(path: str, controller: str, wait_s: float = 15.0) -> Optional[dict[str, Any]]:
    """The plant writes metrics.json when its run ends: wait for it a little."""
    deadline = time.monotonic() + wait_s
    while True:
        try:
            with open(path, encoding="utf-8") as f:
                data = json.load(f)
            return data["controllers"][controller]
        except (OSError, ValueError, KeyError):
            if time.monotonic() > deadline:
                return None
            time.sleep(0.2)


if __name__ == "__main__":
    sys.exit(main())
