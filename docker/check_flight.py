"""Flight check from a host of its own: listens to a flight of the `plant`,
`controller` and `reference` nodes over DDS (rclpy, Fast DDS) and computes its
tracking figures from what it receives, independently of the plant.

    python check_flight.py --scenario config/scenarios/paper.yaml \
        --controller integral_backstepping [--mode lockstep|realtime] [--json-out FILE]

What it does:
1. Subscribes to `odom` (nav_msgs/Odometry), `reference`
   (quadrotor_msgs/TrajectoryReference), `status` (quadrotor_msgs/ControllerStatus),
   and `/rosout` (the nodes log their failsafes there with the simulated time);
   with --commands also to `command` (quadrotor_msgs/RotorCommand).
2. Prints `check_flight: ready` once it has matched the publishers (lock-step: once
   the plant's first odometry and a reference have arrived, which the plant re-sends
   while it waits for a controller; real time: once the controller's and the
   reference's publishers are seen, before the plant starts). A driver starts the
   rest of the flight after that line, so no sample of the flight is missed.
3. Stops when the odometry of the last step has arrived (or on --timeout-s), pairs
   each odometry with the reference of the same stamp and computes the figures the
   way quad_sim's MetricsRecorder does: RMSE from `metrics.transient_s` on, before
   and after the wind onset, the largest error after it, the mean error over the
   last `steady_state_window_s`. Also: how many of the steps were received, and
   every failsafe the nodes logged, with the largest error during each failsafe
   and in the 5 s after it ended.
4. Compares, when --mode lockstep and the scenario and controller have a figure
   below, the RMSE with the in-process figure of docs/flight-core-results.md:
   |rmse - expected| <= 10 % of expected + 1 mm (lock-step runs compute what the
   in-process loop computes, so in practice they agree to rounding). With
   --plant-metrics it also checks that its RMSE equals the one the plant wrote in
   metrics.json (to 1e-9 m) when every step was received.
Exit code: 0 when every check passed, 1 when one failed, 2 on a usage or set-up error.
"""

import argparse
import faulthandler
import json
import math
import os
import re
import signal
import struct
import sys
import threading
import time

# SIGTERM and SIGINT are taken by a watchdog thread (main() says why): block them
# before anything starts a thread, so that every thread inherits the mask.
signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGTERM, signal.SIGINT})

# Jazzy's generated classes check field types only with this set.
os.environ.setdefault("ROS_PYTHON_CHECK_FIELDS", "1")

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


def load_scenario(path: str) -> dict:
    with open(path, encoding="utf-8") as f:
        scenario = yaml.safe_load(f)
    metrics = scenario.get("metrics") or {}
    wind = scenario.get("wind") or {}
    onset = wind.get("onset_s") if wind.get("model") in ("step", "gust") else None
    return {
        "name": scenario["name"],
        "dt_s": float(scenario["dt_s"]),
        "duration_s": float(scenario["duration_s"]),
        "transient_s": float(metrics.get("transient_s", 5.0)),
        "steady_state_window_s": float(metrics.get("steady_state_window_s", 5.0)),
        "recovery_band_m": float(metrics.get("recovery_band_m", 0.1)),
        "onset_s": None if onset is None else float(onset),
    }


def stamp_seconds(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


# `odom`, `reference` and `command` are read raw: their stamp and position straight
# out of the CDR bytes (little-endian XCDR1, 4-byte encapsulation header; alignment
# counts from the end of that header). Python objects for all of them would cost
# more than the harness's share of two cores at a lock-step flight's pace. The
# first message of each topic is also deserialised by rclpy and must agree.
def _aligned(offset: int, size: int) -> int:
    body = offset - 4
    return 4 + (body + size - 1) // size * size


def _stamp_and_end_of_header(buf: bytes):
    if buf[0:2] != b"\x00\x01":
        raise ValueError(f"not little-endian CDR: encapsulation {buf[0:4]!r}")
    sec, nanosec, frame_len = struct.unpack_from("<iII", buf, 4)
    return sec, nanosec, 16 + frame_len


def parse_odometry(buf: bytes):
    sec, nanosec, offset = _stamp_and_end_of_header(buf)
    offset = _aligned(offset, 4)
    (child_len,) = struct.unpack_from("<I", buf, offset)
    offset = _aligned(offset + 4 + child_len, 8)
    return sec, nanosec, struct.unpack_from("<3d", buf, offset)


def parse_reference(buf: bytes):
    sec, nanosec, offset = _stamp_and_end_of_header(buf)
    return sec, nanosec, struct.unpack_from("<3d", buf, _aligned(offset, 8))


def parse_stamp(buf: bytes):
    sec, nanosec, _ = _stamp_and_end_of_header(buf)
    return sec, nanosec


class Listener:
    """Collects what arrives; the callbacks only store (rclpy runs them one by one)."""

    def __init__(self, node, dt_s: float, commands: bool):
        self.node = node
        self.dt_s = dt_s
        self.odom = {}  # step -> (x, y, z)
        self.reference = {}  # step -> (x, y, z)
        self.odom_wall = {}  # step -> first wall time of arrival
        self.command_steps = []  # (wall time, step answered)
        self.status_failsafe = []  # (step, failsafe_active)
        self.events = []  # (wall time, last odometry step then, node, kind, sim time or None, text)
        self.last_step = -1
        self.checked = set()
        qos = QoSProfile(depth=1000, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)
        node.create_subscription(Odometry, "odom", self.on_odom, qos, raw=True)
        node.create_subscription(TrajectoryReference, "reference", self.on_reference, qos, raw=True)
        node.create_subscription(ControllerStatus, "status", self.on_status, qos)
        node.create_subscription(Log, "/rosout", self.on_rosout, QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
        if commands:
            node.create_subscription(RotorCommand, "command", self.on_command, qos, raw=True)

    def snapshot(self):
        """A consistent copy to compute on while the executor thread goes on
        (copying a dict or a list holds the GIL throughout)."""
        copy = Listener.__new__(Listener)
        copy.dt_s = self.dt_s
        copy.odom = dict(self.odom)
        copy.reference = dict(self.reference)
        copy.odom_wall = dict(self.odom_wall)
        copy.command_steps = list(self.command_steps)
        copy.status_failsafe = list(self.status_failsafe)
        copy.events = list(self.events)
        copy.last_step = self.last_step
        return copy

    def check_parser(self, kind: str, buf: bytes, parsed) -> None:
        """The first message of each topic: the raw reading must match rclpy's."""
        self.checked.add(kind)
        msg = deserialize_message(buf, {"odom": Odometry, "reference": TrajectoryReference, "command": RotorCommand}[kind])
        stamp = (msg.header.stamp.sec, msg.header.stamp.nanosec)
        if kind == "odom":
            p = msg.pose.pose.position
            want = (stamp, (p.x, p.y, p.z))
        elif kind == "reference":
            p = msg.position
            want = (stamp, (p.x, p.y, p.z))
        else:
            want = stamp
        if want != parsed:
            raise RuntimeError(f"raw {kind} reading {parsed} disagrees with rclpy's {want}")

    def step_of_raw(self, sec: int, nanosec: int) -> int:
        return round((sec + nanosec * 1e-9) / self.dt_s)

    def step_of(self, stamp) -> int:
        return round(stamp_seconds(stamp) / self.dt_s)

    def on_odom(self, buf: bytes) -> None:
        sec, nanosec, pos = parse_odometry(buf)
        if "odom" not in self.checked:
            self.check_parser("odom", buf, ((sec, nanosec), pos))
        k = self.step_of_raw(sec, nanosec)
        if k not in self.odom:
            self.odom[k] = pos
            self.odom_wall[k] = time.monotonic()
        if k > self.last_step:
            self.last_step = k

    def on_reference(self, buf: bytes) -> None:
        sec, nanosec, pos = parse_reference(buf)
        if "reference" not in self.checked:
            self.check_parser("reference", buf, ((sec, nanosec), pos))
        self.reference[self.step_of_raw(sec, nanosec)] = pos

    def on_status(self, msg) -> None:
        self.status_failsafe.append((self.step_of(msg.header.stamp), bool(msg.failsafe_active)))

    def on_command(self, buf: bytes) -> None:
        stamp = parse_stamp(buf)
        if "command" not in self.checked:
            self.check_parser("command", buf, stamp)
        self.command_steps.append((time.monotonic(), self.step_of_raw(*stamp)))

    def on_rosout(self, msg) -> None:
        for kind, pattern in FAILSAFE_PATTERNS:
            m = pattern.search(msg.msg)
            if m:
                sim_t = float(m.group(1)) if m.groups() else None
                self.events.append((time.monotonic(), self.last_step, msg.name, kind, sim_t, msg.msg))


def rms(values):
    return math.sqrt(sum(v * v for v in values) / len(values)) if values else None


def figures(listener: Listener, sc: dict) -> dict:
    dt = sc["dt_s"]
    steps = int(round(sc["duration_s"] / dt))
    errors = {}
    for k, pos in listener.odom.items():
        if 0 <= k < steps and k in listener.reference:
            r = listener.reference[k]
            errors[k] = math.dist(r, pos)
    onset = sc["onset_s"]
    steady_from = sc["duration_s"] - sc["steady_state_window_s"]
    all_, before, after, steady = [], [], [], []
    for k in sorted(errors):
        t = k * dt
        e = errors[k]
        after_onset = onset is not None and t >= onset
        if after_onset:
            after.append(e)
        if t >= steady_from:
            steady.append(e)
        if t >= sc["transient_s"]:
            all_.append(e)
            if not after_onset:
                before.append(e)
    out = {
        "scenario": sc["name"],
        "steps_expected": steps,
        "odometry_received": sum(1 for k in listener.odom if 0 <= k <= steps),
        "steps_paired": len(errors),
        "last_step_seen": listener.last_step,
        "rmse_m": rms(all_),
        "rmse_before_disturbance_m": rms(before),
        "rmse_after_disturbance_m": rms(after),
        "max_error_after_disturbance_m": max(after) if after else None,
        "steady_state_error_m": (sum(steady) / len(steady)) if steady else None,
        "max_error_m": max(errors.values()) if errors else None,
    }
    # Failsafes the nodes logged, with the error during and after each.
    windows = []
    on = None
    for _wall, last_step, node, kind, sim_t, _text in listener.events:
        if kind == "plant_failsafe_on":
            on = sim_t
        elif kind == "plant_failsafe_off" and on is not None:
            windows.append((on, sim_t))
            on = None
    if on is not None:
        windows.append((on, None))
    out["plant_failsafes"] = []
    for start, end in windows:
        stop = end if end is not None else sc["duration_s"]
        during = [e for k, e in errors.items() if start <= k * dt <= stop]
        after5 = [(k, e) for k, e in errors.items() if end is not None and end < k * dt <= end + 5.0]
        # Time after the hand-back until the error is back inside the recovery band
        # and stays there for 2 s (a later disturbance, the wind step, is not this
        # failsafe's doing).
        settle = None
        if end is not None:
            hold_steps = round(2.0 / dt)
            after = sorted((k, e) for k, e in errors.items() if k * dt > end)
            run = 0
            for i, (k, e) in enumerate(after):
                run = run + 1 if e <= sc["recovery_band_m"] else 0
                if run >= hold_steps:
                    settle = after[i - run + 1][0] * dt - end
                    break
        # How well the plant's position hold held: drift from where it took over.
        k_on = round(start / dt)
        held = listener.odom.get(k_on)
        drift = [
            math.dist(held, p) for k, p in listener.odom.items() if held is not None and start <= k * dt <= stop
        ]
        out["plant_failsafes"].append(
            {
                "max_drift_from_hold_m": max(drift) if drift else None,
                "from_s": start,
                "to_s": end,
                "length_s": None if end is None else end - start,
                "max_error_during_m": max(during) if during else None,
                "max_error_5s_after_m": max(e for _, e in after5) if after5 else None,
                "error_at_handback_m": errors.get(round(end / dt)) if end is not None else None,
                "back_inside_band_after_s": settle,
            }
        )
    out["controller_failsafe_events"] = [
        {"kind": kind, "odometry_step_then": last_step, "t_s_approx": last_step * dt}
        for _w, last_step, _n, kind, _t, _x in listener.events
        # (its failsafe after the plant's last step is the end of the flight)
        if kind.startswith("controller") and last_step < steps
    ]
    out["status_with_failsafe"] = sum(1 for _, f in listener.status_failsafe if f)
    out["status_messages"] = len(listener.status_failsafe)
    if listener.command_steps:
        # Largest gap, in wall seconds, between two commands seen on the wire.
        walls = [w for w, _ in listener.command_steps]
        gaps = [b - a for a, b in zip(walls, walls[1:])]
        out["commands_received"] = len(walls)
        out["largest_command_gap_wall_s"] = max(gaps) if gaps else None
    # Largest gap, in wall seconds, between two odometries of consecutive new steps.
    ks = sorted(listener.odom_wall)
    owalls = [listener.odom_wall[k] for k in ks]
    ogaps = [(b - a, ks[i]) for i, (a, b) in enumerate(zip(owalls, owalls[1:]))]
    if ogaps:
        # (lock-step: the plant waiting for a controller; the wait at step 0 is the start)
        gap, k = max(ogaps)
        out["largest_odometry_gap_wall_s"] = gap
        out["largest_odometry_gap_at_s"] = k * dt
        later = [g for g in ogaps if g[1] > 0]
        if later:
            gap, k = max(later)
            out["largest_odometry_gap_after_start_wall_s"] = gap
            out["largest_odometry_gap_after_start_at_s"] = k * dt
    return out


STOP = []


def main() -> int:
    # `docker kill -s USR1 <harness>` prints where every thread is.
    faulthandler.register(signal.SIGUSR1, all_threads=True)
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="config/scenarios/paper.yaml", help="scenario YAML (or a name under config/scenarios)")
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

    path = args.scenario
    if not os.path.exists(path) and os.path.exists(f"config/scenarios/{path}.yaml"):
        path = f"config/scenarios/{path}.yaml"
    try:
        sc = load_scenario(path)
    except (OSError, KeyError, yaml.YAMLError) as e:
        log(f"cannot read scenario {path}: {e}")
        return 2
    steps = int(round(sc["duration_s"] / sc["dt_s"]))

    # SIGTERM and SIGINT go to a watchdog thread (sigwait; blocked in every other
    # thread, see the top of the file): the main thread
    # spins rclpy's C++ events executor, which was seen stuck, never returning to
    # Python, after a plant's participant vanished; the watchdog then reports what
    # arrived. (rclpy's Python executors cost too much a message for the thousands
    # of messages a second of a lock-step flight, and a reliable reader that falls
    # behind slows the writers down.)
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("check_flight")
    listener = Listener(node, sc["dt_s"], args.commands or args.mode == "realtime")
    log(f"domain {os.environ.get('ROS_DOMAIN_ID', '0')}, scenario {sc['name']}, {steps} steps, {args.mode}")
    executor = EventsExecutor()
    executor.add_node(node)
    never = Future()
    start = time.monotonic()
    reporting = threading.Lock()

    def finish(ready: bool) -> None:
        """Report and end the process (os._exit: rclpy's shutdown can hang too)."""
        with reporting:
            if not ready:
                log(f"not ready (odometry {len(listener.odom)}, references {len(listener.reference)})")
                sys.stdout.flush()
                os._exit(2)
            code = report(listener.snapshot(), sc, args, steps, time.monotonic() - start)
            sys.stdout.flush()
            os._exit(code)

    state = {"ready": False}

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
            ready = 0 in listener.odom and len(listener.reference) > 0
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
    while time.monotonic() < deadline and listener.last_step < steps and not STOP:
        spin_for(0.05)
    if not STOP:
        spin_for(0.5)  # late references of the last steps
    finish(True)
    return 0


def report(listener, sc: dict, args, steps: int, wall: float) -> int:
    """Prints (and writes) the figures and the verdict; returns the exit code."""
    finished = listener.last_step >= steps
    out = figures(listener, sc)
    out["controller"] = args.controller
    out["mode"] = args.mode
    out["flight_finished"] = finished
    out["wall_time_s"] = wall
    failures = []
    if not finished:
        failures.append(f"the flight did not finish: last step seen {listener.last_step} of {steps}")
    if out["rmse_m"] is None:
        failures.append("no odometry paired with a reference")
    expected = EXPECTED_RMSE_M.get(sc["name"], {}).get(args.controller)
    if args.mode == "lockstep" and expected is not None and not args.no_threshold and out["rmse_m"] is not None:
        limit = RELATIVE_TOLERANCE * expected + ABSOLUTE_TOLERANCE_M
        out["expected_rmse_m"] = expected
        out["allowed_deviation_m"] = limit
        if abs(out["rmse_m"] - expected) > limit:
            failures.append(f"rmse {out['rmse_m']:.6f} m is not within {limit:.6f} m of {expected} m")
        # Lock-step: every step must have been seen after the transient.
        missing = out["steps_expected"] - out["steps_paired"]
        out["steps_missing"] = missing
        if missing > int(round(sc["transient_s"] / sc["dt_s"])):
            failures.append(f"{missing} steps without a paired odometry and reference")
    if args.plant_metrics and finished:
        plant = read_plant_metrics(args.plant_metrics, args.controller)
        if plant is None:
            failures.append(f"no plant metrics in {args.plant_metrics}")
        else:
            out["plant_rmse_m"] = plant.get("rmse_m")
            if out["steps_paired"] == out["steps_expected"] and out["rmse_m"] is not None:
                if abs(plant["rmse_m"] - out["rmse_m"]) > 1e-9:
                    failures.append(f"rmse {out['rmse_m']} differs from the plant's {plant['rmse_m']}")
    out["failures"] = failures
    text = json.dumps(out, indent=2, sort_keys=True)
    if args.json_out:
        with open(args.json_out, "w", encoding="utf-8") as f:
            f.write(text + "\n")
    print(text, flush=True)
    log("PASS" if not failures else "FAIL: " + "; ".join(failures))
    return 0 if not failures else 1


def read_plant_metrics(path: str, controller: str, wait_s: float = 15.0):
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
