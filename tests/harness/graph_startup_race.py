"""How often the rclpy graph misses a node's endpoints when the nodes start while an
rclpy participant is already up (a measurement, not a test; docs/nodes.md,
"Known issues", has the figures):

    ~/.cache/quadrotor/venv-harness/bin/python tests/harness/graph_startup_race.py [--runs 20] [--hogs 2]

Each run starts one rclpy participant, waits `--settle-s` (the harness's
PARTICIPANT_SETTLE_S), starts the reference node, the controller and a
real-time plant, and watches the graph for `--window-s`: the run is complete when
every node shows its /rosout writer and the controller shows its six parameter
services (as `ros2 node info` reads them). `--hogs N` busy-loops N processes
meanwhile (the race shows on a loaded machine). Prints one line per run and the
count of incomplete runs; exits 1 if there was one. Each run has its own
ROS_DOMAIN_ID from `--domain-base` (hand experiments: 120..149). Run from the
repository root after `cargo build --release -p quad-nodes`.
"""

import argparse
import multiprocessing
import os
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
BIN = Path(os.environ.get("QUAD_BIN_DIR", REPO / "target" / "release"))
NODES = ("reference", "controller", "plant")
PARAMETER_SERVICES = {f"/controller/{n}" for n in (
    "describe_parameters", "get_parameter_types", "get_parameters", "list_parameters", "set_parameters",
    "set_parameters_atomically")}


def watch(domain: int, settle_s: float, window_s: float, out) -> None:
    """In a child process (one rclpy context per domain): starts the nodes once its
    participant is `settle_s` old; sends {what: seconds after the start} back."""
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    import rclpy  # noqa: PLC0415 - per child, after ROS_DOMAIN_ID is set

    rclpy.init()
    node = rclpy.create_node("graph_startup_race")
    time.sleep(settle_s)
    args = {"plant": ["--ros-args", "-p", "timing_mode:=realtime", "-p", "duration_s:=600.0"]}
    procs = [subprocess.Popen([str(BIN / name), *args.get(name, [])], cwd=REPO, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL) for name in NODES]
    started = time.monotonic()
    seen: dict[str, float] = {}
    try:
        while time.monotonic() - started < window_s and len(seen) < len(NODES) + 1:
            rclpy.spin_once(node, timeout_sec=0.05)
            for name in NODES:
                try:
                    pubs = {t for t, _ in node.get_publisher_names_and_types_by_node(name, "/")}
                    if "/rosout" in pubs:
                        seen.setdefault(f"{name} /rosout", time.monotonic() - started)
                    if name == "controller":
                        services = {s for s, _ in node.get_service_names_and_types_by_node(name, "/")}
                        if PARAMETER_SERVICES <= services:
                            seen.setdefault("controller services", time.monotonic() - started)
                except Exception:  # noqa: BLE001 - not in the graph yet
                    pass
            time.sleep(0.05)
    finally:
        for p in procs:
            p.terminate()
        for p in procs:
            try:
                p.wait(5)
            except subprocess.TimeoutExpired:
                p.kill()
        node.destroy_node()
        rclpy.shutdown()
    out.put(seen)


def hog() -> None:
    while True:
        pass


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=20)
    parser.add_argument("--hogs", type=int, default=2, help="busy-looping processes during the runs")
    parser.add_argument("--settle-s", type=float, default=2.0, help="age of the rclpy participant at the nodes' start")
    parser.add_argument("--window-s", type=float, default=12.0, help="how long each run watches the graph")
    parser.add_argument("--domain-base", type=int, default=130)
    args = parser.parse_args()
    for binary in NODES:
        if not (BIN / binary).exists():
            sys.exit(f"no {BIN / binary}: run `cargo build --release -p quad-nodes` (or set QUAD_BIN_DIR)")
    want = {f"{n} /rosout" for n in NODES} | {"controller services"}
    hogs = [multiprocessing.Process(target=hog, daemon=True) for _ in range(args.hogs)]
    for h in hogs:
        h.start()
    incomplete = 0
    try:
        for i in range(args.runs):
            queue = multiprocessing.Queue()
            child = multiprocessing.Process(target=watch, args=(args.domain_base + i % 10, args.settle_s,
                                                                args.window_s, queue))
            child.start()
            seen = queue.get(timeout=args.settle_s + args.window_s + 60)
            child.join(30)
            missing = sorted(want - seen.keys())
            incomplete += bool(missing)
            last = max(seen.values(), default=float("nan"))
            print(f"run {i + 1}: {'complete' if not missing else 'missing ' + ', '.join(missing)}; "
                  f"last seen {last:.2f} s after the start", flush=True)
    finally:
        for h in hogs:
            h.terminate()
    print(f"{incomplete} of {args.runs} runs incomplete after {args.window_s} s ({args.hogs} CPU hogs, "
          f"rclpy participant {args.settle_s} s old at the start)")
    return 1 if incomplete else 0


if __name__ == "__main__":
    sys.exit(main())
