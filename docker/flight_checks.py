"""The verdicts of docker/run.sh's flights, from what a flight left in
out/docker/<flight>/: check_flight.json (the figures the harness container computed
over DDS, docker/check_flight.py), the node logs, and the exit codes.

    python3 docker/flight_checks.py check FLIGHT DIR --plant-exit N --harness-exit N
    python3 docker/flight_checks.py report OUT FLIGHT...

`check` prints one `ok`/`FAIL` line per check of FLIGHT and exits 1 when one
failed (2 on a usage error); `report` prints the figures of the flights that ran.
Each check is a function with its threshold named below, not an expression over
JSON. Plain standard-library Python: run.sh calls it with the host's python3,
which in CI runs before any harness virtual environment exists.
(tests/harness/test_flight_checks.py tests the checks on made-up flights.)
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Optional

#: Half the scenario's divergence bound (10 m): a real-time flight with a 3 s outage
#: ends metres off at worst (the hold stays put while the reference flies on at 0.63 m/s).
MAX_ERROR_REALTIME_M = 5.0
#: Lock-step with the controller restarted: the plant waits, nothing drifts.
MAX_ERROR_LOCKSTEP_RESTART_M = 1.0
#: A plant failsafe longer than this is the fault's (shorter ones are late commands
#: under load, or the start).
FAULT_FAILSAFE_MIN_S = 1.0
#: The position hold takes over at 0.63 m/s; it must stay this close to where it took over.
MAX_HOLD_DRIFT_M = 0.25
#: After the hand-back, back inside the recovery band (0.1 m, for 2 s) within this.
BACK_IN_BAND_WITHIN_S = 10.0
#: Failsafes shorter than this are listed as a count in the report.
SHORT_FAILSAFE_S = 0.2
#: The secured lock-step flight against the unsecured one: the same figures (a
#: lock-step flight does not depend on its transport; the DDS test of the secured
#: trio holds it to the same bound).
SECURED_FIGURES_TOLERANCE = 1e-9
#: Keys of metrics.json that are not figures of the flight.
NOT_FIGURES = {"wall_time_s"}

FLIGHT_ORDER = ["lockstep", "realtime", "restart", "partition", "kill", "lockstep-restart"]


@dataclass(frozen=True)
class FlightRecord:
    """What one flight left behind."""

    name: str
    figures: dict[str, Any]  # check_flight.json
    logs: dict[str, str]  # service -> its container's log
    plant_exit: str  # docker's exit code, or "timeout"
    harness_exit: str
    directory: Optional[Path] = None  # out/docker/<flight>, where the plant's metrics.json is

    @staticmethod
    def load(name: str, directory: Path, plant_exit: str, harness_exit: str) -> "FlightRecord":
        """Missing files read as empty: the checks that need them then fail."""
        try:
            figures = json.loads((directory / "check_flight.json").read_text(encoding="utf-8"))
        except (OSError, ValueError):
            figures = {}
        logs = {}
        for service in ("plant", "controller", "reference", "harness"):
            try:
                logs[service] = (directory / f"{service}.log").read_text(encoding="utf-8", errors="replace")
            except OSError:
                logs[service] = ""
        return FlightRecord(name, figures, logs, plant_exit, harness_exit, directory)

    def fault_failsafes(self) -> list[dict[str, Any]]:
        """The plant failsafes long enough to be the fault's."""
        return [w for w in self.figures["plant_failsafes"]
                if w["length_s"] is not None and w["length_s"] > FAULT_FAILSAFE_MIN_S]


Predicate = Callable[[FlightRecord], bool]


@dataclass(frozen=True)
class Check:
    description: str
    passed: Predicate


# --- the checks ----------------------------------------------------------------------


def plant_exited_cleanly() -> Check:
    return Check("the plant exited with 0", lambda f: f.plant_exit == "0")


def harness_passed() -> Check:
    return Check("the harness container exited with 0", lambda f: f.harness_exit == "0")


def figures_passed() -> Check:
    return Check("harness: paper RMSE within 10 % + 1 mm of docs/flight-core-results.md, equal to the plant's",
                 lambda f: f.figures["failures"] == [])


def finished_within(max_error_m: float, every_step: bool = False) -> Check:
    def passed(f: FlightRecord) -> bool:
        d = f.figures
        steps_ok = not every_step or d["steps_paired"] == d["steps_expected"]
        return bool(d["flight_finished"]) and steps_ok and d["max_error_m"] < max_error_m

    seen = ", every step seen" if every_step else ""
    return Check(f"flight finished{seen}, not diverged (max error < {max_error_m:g} m)", passed)


def failsafe_engaged_and_handed_back() -> Check:
    return Check("the plant's failsafe engaged and handed back",
                 lambda f: any(w["to_s"] is not None for w in f.fault_failsafes()))


def hold_drifted_less_than(limit_m: float) -> Check:
    return Check(f"the plant's position hold drifted less than {limit_m:g} m (it takes over at 0.63 m/s)",
                 lambda f: all(w["max_drift_from_hold_m"] < limit_m for w in f.fault_failsafes()))


def back_in_band_within(limit_s: float) -> Check:
    def passed(f: FlightRecord) -> bool:
        return all(w["back_inside_band_after_s"] is not None and w["back_inside_band_after_s"] < limit_s
                   for w in f.fault_failsafes())

    return Check(f"back inside 0.1 m (for 2 s) within {limit_s:g} s of the hand-back", passed)


def log_has(service: str, description: str, pattern: str) -> Check:
    regex = re.compile(pattern)
    return Check(description, lambda f: regex.search(f.logs[service]) is not None)


def plant_metrics(directory: Path) -> Any:
    """The plant's metrics.json of a flight (raises when it is missing or unreadable)."""
    return json.loads((directory / "metrics.json").read_text(encoding="utf-8"))


def figure_differences(ours: Any, theirs: Any, tolerance: float, where: str = "") -> list[str]:
    """Where two metrics.json documents differ: numbers by more than `tolerance`,
    anything else at all; keys in NOT_FIGURES are left out."""
    if isinstance(ours, dict) and isinstance(theirs, dict):
        found = []
        for key in sorted(set(ours) | set(theirs)):
            if key in NOT_FIGURES:
                continue
            if key not in ours or key not in theirs:
                found.append(f"{where}/{key}: only in one")
                continue
            found += figure_differences(ours[key], theirs[key], tolerance, f"{where}/{key}")
        return found
    numbers = (int, float)
    if isinstance(ours, numbers) and isinstance(theirs, numbers) and not isinstance(ours, bool) \
            and not isinstance(theirs, bool):
        return [] if abs(ours - theirs) <= tolerance else [f"{where}: {ours!r} against {theirs!r}"]
    return [] if ours == theirs else [f"{where}: {ours!r} against {theirs!r}"]


def plant_figures_equal_to(other_flight: str, tolerance: float) -> Check:
    def passed(f: FlightRecord) -> bool:
        if f.directory is None:
            raise ValueError("no flight directory")
        ours = plant_metrics(f.directory)
        theirs = plant_metrics(f.directory.parent / other_flight)
        differences = figure_differences(ours, theirs, tolerance)
        if differences:
            raise ValueError("; ".join(differences[:5]))
        return bool(ours.get("controllers"))

    return Check(f"the plant's figures (metrics.json) equal the {other_flight} flight's to {tolerance:g}", passed)


REALTIME_FAULT = [
    plant_exited_cleanly(),
    failsafe_engaged_and_handed_back(),
    finished_within(MAX_ERROR_REALTIME_M),
    back_in_band_within(BACK_IN_BAND_WITHIN_S),
]

CHECKS: dict[str, list[Check]] = {
    "lockstep": [plant_exited_cleanly(), harness_passed(), figures_passed()],
    "secured": [plant_exited_cleanly(),
                log_has("plant", "the plant flew in its enclave (no unsecured fallback)",
                        r"DDS Security: enclave /plant"),
                plant_figures_equal_to("lockstep", SECURED_FIGURES_TOLERANCE)],
    "realtime": [plant_exited_cleanly(), finished_within(MAX_ERROR_REALTIME_M)],
    "restart": REALTIME_FAULT + [hold_drifted_less_than(MAX_HOLD_DRIFT_M)],
    # Finding 2 of docs/docker.md: only a re-created participant hears the plant's multicast again.
    "partition": REALTIME_FAULT + [log_has(
        "controller", "the controller re-created its DDS participant and got odometry again",
        r"odometry is back after [0-9]* re-connection")],
    # Finding 1: the killed controller's reader stays matched for its lease and fills
    # the plant's writer, which is replaced, so the restarted controller tracks again.
    "kill": REALTIME_FAULT + [log_has(
        "plant", "the plant replaced its odometry writer (the killed reader filled it)",
        r"odometry writer replacements [1-9]")],
    # The restarted controller starts its integrators from zero: no RMSE threshold
    # (run.sh sets QUAD_CHECK_THRESHOLD=0), but every step and a small error.
    "lockstep-restart": [plant_exited_cleanly(), finished_within(MAX_ERROR_LOCKSTEP_RESTART_M, every_step=True)],
}


def run_checks(flight: FlightRecord) -> list[tuple[Check, bool, str]]:
    """(check, passed, why it failed) for each check of the flight; a check whose
    data is missing (no check_flight.json, a key absent) fails and says so."""
    results = []
    for check in CHECKS[flight.name]:
        try:
            results.append((check, bool(check.passed(flight)), ""))
        except (KeyError, TypeError, ValueError, OSError) as e:
            results.append((check, False, f" ({type(e).__name__}: {e})"))
    return results


# --- the report ------------------------------------------------------------------------


def fmt(value: Optional[float], places: int = 4) -> str:
    return "-" if value is None else f"{value:.{places}f}"


def describe(name: str, d: dict[str, Any]) -> list[str]:
    """The lines of one flight in the report."""
    lines = [
        f"  {name:17s} rmse {fmt(d['rmse_m'])} m, "
        f"max error after wind {fmt(d['max_error_after_disturbance_m'])} m, "
        f"steps seen {d['steps_paired']}/{d['steps_expected']}, plant rmse {fmt(d.get('plant_rmse_m'))} m",
        f"      rmse before the wind {fmt(d['rmse_before_disturbance_m'])} m, "
        f"after {fmt(d['rmse_after_disturbance_m'])} m, "
        f"largest error {fmt(d['max_error_m'])} m, flight finished: {d['flight_finished']}",
    ]
    if d.get("largest_odometry_gap_after_start_wall_s") is not None and d["mode"] == "lockstep":
        lines.append(f"      longest wait of the plant after the start: "
                     f"{d['largest_odometry_gap_after_start_wall_s']:.3f} s "
                     f"(wall) at t = {d['largest_odometry_gap_after_start_at_s']:.3f} s")
    short = [w for w in d["plant_failsafes"] if w["length_s"] is not None and w["length_s"] < SHORT_FAILSAFE_S]
    if short:
        lines.append(f"      {len(short)} plant failsafes shorter than {SHORT_FAILSAFE_S} s (commands late under load, "
                     f"or the start), {sum(w['length_s'] for w in short):.3f} s in all")
    for w in d["plant_failsafes"]:
        if w in short:
            continue
        lines.append(
            f"      plant failsafe {fmt(w['from_s'], 3)} s -> {fmt(w['to_s'], 3)} s ({fmt(w['length_s'], 3)} s): "
            f"drift from the hold point {fmt(w.get('max_drift_from_hold_m'))} m, "
            f"max error during {fmt(w['max_error_during_m'])} m, at hand-back {fmt(w['error_at_handback_m'])} m, "
            f"5 s after {fmt(w['max_error_5s_after_m'])} m, back inside 0.1 m (for 2 s) after "
            f"{fmt(w['back_inside_band_after_s'], 3)} s")
    for e in d["controller_failsafe_events"]:
        lines.append(f"      controller {e['kind']} near t = {e['t_s_approx']:.3f} s")
    if d.get("largest_command_gap_wall_s") is not None:
        lines.append(f"      largest gap between commands on the wire: {d['largest_command_gap_wall_s']:.3f} s (wall)")
    return lines


def report(out: Path, ran: list[str]) -> None:
    print("\nrun.sh: figures (RMSE after the 5 s transient; from the harness container, over DDS)")
    for name in FLIGHT_ORDER:
        path = out / name / "check_flight.json"
        if name not in ran or not path.exists():
            continue
        try:
            print("\n".join(describe(name, json.loads(path.read_text(encoding="utf-8")))))
        except (KeyError, TypeError, ValueError) as e:
            print(f"  {name:17s} (figures unreadable: {type(e).__name__}: {e})")


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="command", required=True)
    check = sub.add_parser("check", help="judge one flight")
    check.add_argument("flight", choices=sorted(CHECKS))
    check.add_argument("directory", type=Path)
    check.add_argument("--plant-exit", required=True)
    check.add_argument("--harness-exit", required=True)
    rep = sub.add_parser("report", help="print the figures of the flights that ran")
    rep.add_argument("out", type=Path)
    rep.add_argument("flights", nargs="*")
    args = ap.parse_args(argv)
    if args.command == "report":
        report(args.out, args.flights)
        return 0
    flight = FlightRecord.load(args.flight, args.directory, args.plant_exit, args.harness_exit)
    results = run_checks(flight)
    for c, passed, why in results:
        print(f"    {'ok  ' if passed else 'FAIL'} {c.description}{why}", file=sys.stderr)
    return 0 if all(passed for _, passed, _ in results) else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
