"""Unit tests (no DDS, no Docker) of docker/flight_checks.py: the verdicts of
docker/run.sh's flights on made-up flights, each check failing on its own fault."""

from __future__ import annotations

import copy
import json
import math
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "docker"))
import flight_checks as fc  # noqa: E402


def window(from_s=15.0, to_s=18.7, drift=0.127, back=7.0) -> dict:
    return {"from_s": from_s, "to_s": to_s, "length_s": None if to_s is None else to_s - from_s,
            "max_drift_from_hold_m": drift, "max_error_during_m": 2.3, "error_at_handback_m": 2.2,
            "max_error_5s_after_m": 2.3, "back_inside_band_after_s": back}


GOOD_FAULT_FLIGHT = {
    "flight_finished": True, "max_error_m": 2.4, "steps_paired": 60_000, "steps_expected": 60_000,
    "failures": [],
    # one short failsafe at the start (the controller's first command), the fault's
    "plant_failsafes": [window(0.0, 0.1, 0.0, None), window()],
    "rmse_m": 0.42, "rmse_before_disturbance_m": 0.6, "rmse_after_disturbance_m": 0.03,
    "max_error_after_disturbance_m": 0.12, "controller_failsafe_events": [], "mode": "realtime",
}
LOGS = {"plant": "plant: dropped odometry samples 517, odometry writer replacements 5\n",
        "controller": "controller: odometry is back after 1 re-connection(s)\n", "reference": "", "harness": ""}


def record(name: str, figures=None, plant_exit="0", harness_exit="0", logs=None) -> fc.FlightRecord:
    return fc.FlightRecord(name, copy.deepcopy(GOOD_FAULT_FLIGHT) if figures is None else figures,
                           dict(LOGS if logs is None else logs), plant_exit, harness_exit)


def failed(flight: fc.FlightRecord) -> list[str]:
    return [c.description for c, ok, _ in fc.run_checks(flight) if not ok]


@pytest.mark.parametrize("name", ["realtime", "restart", "partition", "kill", "lockstep", "lockstep-restart"])
def test_a_good_flight_passes_every_check(name):
    # (a lock-step flight has no outage to drift off in: its error stays small)
    figures = dict(GOOD_FAULT_FLIGHT, max_error_m=0.12) if name == "lockstep-restart" else None
    assert failed(record(name, figures)) == []


@pytest.mark.parametrize("change, which", [
    (lambda d: d["plant_failsafes"][1].update(max_drift_from_hold_m=0.26), "drifted less than 0.25 m"),
    (lambda d: d["plant_failsafes"][1].update(back_inside_band_after_s=10.0), "within 10 s"),
    (lambda d: d["plant_failsafes"][1].update(back_inside_band_after_s=None), "within 10 s"),
    (lambda d: d.update(max_error_m=5.0), "max error < 5 m"),
    (lambda d: d.update(flight_finished=False), "max error < 5 m"),
    (lambda d: d.update(plant_failsafes=[window(0.0, 0.1, 0.0, None)]), "engaged and handed back"),
])
def test_each_restart_check_fails_on_its_own_fault(change, which):
    figures = copy.deepcopy(GOOD_FAULT_FLIGHT)
    change(figures)
    assert [which in f for f in failed(record("restart", figures))].count(True) == 1, failed(record("restart", figures))


def test_a_failsafe_that_never_ends_fails_the_hand_back():
    figures = copy.deepcopy(GOOD_FAULT_FLIGHT)
    figures["plant_failsafes"] = [window(15.0, None, 0.1, None)]
    # never handed back: not one of the fault's windows (no length), so nothing handed back
    assert failed(record("restart", figures)) == ["the plant's failsafe engaged and handed back"]


def test_exit_codes_logs_and_missing_figures_fail():
    assert failed(record("realtime", plant_exit="1")) == ["the plant exited with 0"]
    assert failed(record("lockstep", harness_exit="timeout")) == ["the harness container exited with 0"]
    assert failed(record("lockstep", figures=dict(GOOD_FAULT_FLIGHT, failures=["rmse off"]))) == \
        ["harness: paper RMSE within 10 % + 1 mm of docs/flight-core-results.md, equal to the plant's"]
    assert failed(record("kill", logs=dict(LOGS, plant="plant: odometry writer replacements 0\n"))) == \
        ["the plant replaced its odometry writer (the killed reader filled it)"]
    assert failed(record("partition", logs=dict(LOGS, controller=""))) == \
        ["the controller re-created its DDS participant and got odometry again"]
    lockstep_restart = dict(GOOD_FAULT_FLIGHT, max_error_m=0.12)
    assert failed(record("lockstep-restart", figures=dict(lockstep_restart, steps_paired=59_999))) == \
        ["flight finished, every step seen, not diverged (max error < 1 m)"]
    assert failed(record("lockstep-restart", figures=dict(lockstep_restart, max_error_m=1.0))) != []
    nothing = fc.run_checks(record("restart", figures={}))
    assert [ok for _, ok, _ in nothing] == [True, False, False, False, False]  # only the exit code holds
    assert all("KeyError" in why for _, ok, why in nothing if not ok)


def test_the_command_line_exits_1_on_a_failed_check_and_reports(tmp_path, capsys):
    flight = tmp_path / "restart"
    flight.mkdir()
    (flight / "check_flight.json").write_text(json.dumps(GOOD_FAULT_FLIGHT))
    for service, text in LOGS.items():
        (flight / f"{service}.log").write_text(text)
    assert fc.main(["check", "restart", str(flight), "--plant-exit", "0", "--harness-exit", "0"]) == 0
    assert fc.main(["check", "restart", str(flight), "--plant-exit", "137", "--harness-exit", "0"]) == 1
    assert "FAIL the plant exited with 0" in capsys.readouterr().err
    assert fc.main(["check", "kill", str(tmp_path / "absent"), "--plant-exit", "0", "--harness-exit", "0"]) == 1
    fc.report(tmp_path, ["restart", "lockstep"])
    text = capsys.readouterr().out
    assert "restart           rmse 0.4200 m" in text and "plant failsafe 15.000 s -> 18.700 s" in text
    assert "1 plant failsafes shorter than 0.2 s" in text
    assert math.isclose(GOOD_FAULT_FLIGHT["plant_failsafes"][1]["length_s"], 3.7)


# --- the secured flight: judged on the plant's metrics.json against the lock-step flight's

METRICS = {"scenario": "paper", "controllers": {"integral_backstepping": {
    "rmse_m": 0.0213, "rmse_before_disturbance_m": 0.0291, "recovery_time_s": None, "diverged": False,
    "steps": 60_000, "wall_time_s": 14.2}}}
SECURED_LOGS = dict(LOGS, plant="DDS Security: enclave /plant (/keystore/enclaves/plant), Enforce: ...\n")


def secured_flight(tmp_path: Path, ours: dict, theirs: dict | None, logs=None, plant_exit="0") -> fc.FlightRecord:
    for name, metrics in (("secured", ours), ("lockstep", theirs)):
        (tmp_path / name).mkdir()
        if metrics is not None:
            (tmp_path / name / "metrics.json").write_text(json.dumps(metrics), encoding="utf-8")
    return fc.FlightRecord("secured", {}, dict(SECURED_LOGS if logs is None else logs), plant_exit, "none",
                           tmp_path / "secured")


def test_a_secured_flight_with_the_lockstep_figures_passes(tmp_path):
    ours = copy.deepcopy(METRICS)
    ours["controllers"]["integral_backstepping"]["wall_time_s"] = 31.0  # not a figure: may differ
    ours["controllers"]["integral_backstepping"]["rmse_m"] += 1e-12
    assert failed(secured_flight(tmp_path, ours, METRICS)) == []


@pytest.mark.parametrize("change", [
    lambda m: m["controllers"]["integral_backstepping"].update(rmse_m=0.0213 + 1e-6),
    lambda m: m["controllers"]["integral_backstepping"].update(diverged=True),
    lambda m: m["controllers"]["integral_backstepping"].update(recovery_time_s=3.0),
    lambda m: m["controllers"]["integral_backstepping"].pop("steps"),
    lambda m: m.update(controllers={}),
])
def test_a_secured_flight_whose_figures_differ_fails(tmp_path, change):
    ours = copy.deepcopy(METRICS)
    change(ours)
    theirs = METRICS if ours["controllers"] else dict(METRICS, controllers={})
    assert failed(secured_flight(tmp_path, ours, theirs)) == [
        "the plant's figures (metrics.json) equal the lockstep flight's to 1e-09"]


def test_a_secured_flight_without_the_lockstep_figures_or_its_enclave_fails(tmp_path):
    flight = secured_flight(tmp_path, METRICS, None, logs=LOGS, plant_exit="timeout")
    results = {c.description: (ok, why) for c, ok, why in fc.run_checks(flight)}
    assert results["the plant exited with 0"][0] is False
    assert results["the plant flew in its enclave (no unsecured fallback)"][0] is False
    ok, why = results["the plant's figures (metrics.json) equal the lockstep flight's to 1e-09"]
    assert ok is False and "FileNotFoundError" in why and "lockstep" in why
