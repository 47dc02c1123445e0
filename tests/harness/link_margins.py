"""The latency and loss margins of each controller, across the relayed link of
link_relay.py (a measurement, not a test; docs/nodes.md has the figures):

    sudo ~/.cache/quadrotor/venv-harness/bin/python tests/harness/link_margins.py [--flight-s 30]

Each real-time flight of the paper scenario (plant on one side, controller and
reference node on the other) is flown with the plant's `max_command_age_s`
raised to 1 s, so that the controller's own margin shows, not the plant's
stale-command hold; prints one line per flight: controller, one-way delay,
loss, RMSE, max tilt, diverged. Run from the repository root after
`cargo build --release -p quad-nodes`.
"""

import argparse
import json
import os
import re
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import link_relay  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
BIN = Path(os.environ.get("QUAD_BIN_DIR", REPO / "target" / "release"))
FIGURES_RE = re.compile(r"^plant: tracking figures: (\{.*\})$", re.M)


def fly(controller: str, delay_s: float, loss: float, flight_s: float, domain: int) -> dict:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    with link_relay.Link(delay_s=delay_s, loss=loss, seed=11) as link:
        side_b = []
        for argv in ([str(BIN / "reference")], [str(BIN / "controller"), "--ros-args", "-p",
                                                  f"controller_type:={controller}"]):
            side_b.append(subprocess.Popen(["ip", "netns", "exec", link.side_b, *argv], env=env, cwd=REPO,
                                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        plant = subprocess.run(
            ["ip", "netns", "exec", link.side_a, str(BIN / "plant"), "--ros-args", "-p", "timing_mode:=realtime",
             "-p", f"duration_s:={flight_s}", "-p", "max_command_age_s:=1.0", "-p", "linger_s:=0"],
            env=env, cwd=REPO, capture_output=True, text=True, timeout=flight_s + 120)
        for p in side_b:
            p.terminate()
            p.wait(10)
    m = FIGURES_RE.search(plant.stdout)
    return json.loads(m.group(1)) if m else {"error": plant.stdout[-500:] + plant.stderr[-500:]}


def number(x, digits: int) -> str:
    """A figure, or `-` where the flight defines none (a diverged flight has no RMSE)."""
    return "-" if x is None else f"{x:.{digits}f}"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--flight-s", type=float, default=30.0, help="flight length, s (the wind step is at 25 s)")
    ap.add_argument("--controllers", default="pid,backstepping,integral_backstepping")
    ap.add_argument("--delays-ms", default="0,5,10,20,40", help="one-way delays, ms (round trip: twice)")
    ap.add_argument("--losses", default="0", help="loss fractions each way, e.g. 0,0.05,0.2")
    ap.add_argument("--domain", type=int, default=140, help="ROS_DOMAIN_ID (the namespaces isolate anyway)")
    args = ap.parse_args()
    ok, why = link_relay.available()
    if not ok:
        print(f"link_margins.py: {why}", file=sys.stderr)
        return 1
    print("controller, one-way delay ms, loss, rmse_m, max_tilt_rad, diverged")
    for controller in args.controllers.split(","):
        for delay_ms in (float(d) for d in args.delays_ms.split(",")):
            for loss in (float(x) for x in args.losses.split(",")):
                f = fly(controller, delay_ms / 1000.0, loss, args.flight_s, args.domain)
                if "error" in f:
                    print(f"{controller}, {delay_ms:g}, {loss:g}, no report: {f['error']!r}")
                    continue
                print(f"{controller}, {delay_ms:g}, {loss:g}, {number(f['rmse_m'], 4)}, "
                      f"{number(f['max_tilt_rad'], 3)}, {f['diverged']}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
