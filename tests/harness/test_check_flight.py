"""Unit tests (no DDS, no Docker) of docker/check_flight.py: its figures from the
raw messages as they arrive over DDS (decoded by rclpy, paired and computed by
flight_figures), and its verdict on a lock-step flight."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest
from builtin_interfaces.msg import Time
from nav_msgs.msg import Odometry
from quadrotor_msgs.msg import TrajectoryReference
from rclpy.serialization import serialize_message

import flight_figures as ff

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "docker"))
import check_flight  # noqa: E402

#: 1 s at 10 ms steps, wind at 0.5 s, the transient to 0.2 s.
TINY = ff.Scenario("tiny", 0.01, 1.0, onset_s=0.5, metrics=ff.MetricsParams(0.2, 0.1, 0.2, 10.0))


def stamp(step: int) -> Time:
    ns = step * TINY.step_ns
    return Time(sec=ns // ff.NS_PER_S, nanosec=ns % ff.NS_PER_S)


def raw_odometry(step: int, x: float) -> bytes:
    m = Odometry()
    m.header.stamp = stamp(step)
    m.pose.pose.position.x = x
    m.pose.pose.orientation.w = 1.0
    return serialize_message(m)


def raw_reference(step: int) -> bytes:
    m = TrajectoryReference()
    m.header.stamp = stamp(step)
    return serialize_message(m)


def error_at(step: int) -> float:
    """The made-up flight: 0.05 m off, 0.5 m off from 0.3 s to 0.5 s (a plant failsafe), back after."""
    return 0.5 if 30 <= step < 50 else 0.05


def received_flight() -> check_flight.Received:
    r = check_flight.Received()
    wall = 100.0
    for _ in range(3):  # the lock-step plant re-sends step 0 while it waits
        r.odometry.append((raw_odometry(0, -error_at(0)), wall))
        wall += 0.2
    for k in range(1, TINY.steps + 1):
        if k == 70:
            wall += 2.0  # the plant waited 2 s before step 70
        r.odometry.append((raw_odometry(k, -error_at(k)), wall))
        wall += 0.001
    r.references.extend(raw_reference(k) for k in range(TINY.steps + 1))
    # commands count by arrival only: 1 ms apart, one gap of 0.5 s
    r.command_walls.extend(100.0 + k * 0.001 + (0.5 if k >= 80 else 0.0) for k in range(TINY.steps))
    r.events += [
        check_flight.Event(0.0, 31, "plant", "plant_failsafe_on", 0.3),
        check_flight.Event(0.0, 52, "plant", "plant_failsafe_off", 0.5),
        check_flight.Event(0.0, 60, "controller", "controller_failsafe_on", None),
    ]
    r.status_failsafe += [False, True, False]
    return r


def test_check_flight_figures_are_flight_figures_of_the_decoded_messages():
    out = check_flight.figures(received_flight(), TINY)
    track = ff.Track.from_steps(range(100), TINY.dt_s, [(-error_at(k), 0.0, 0.0) for k in range(100)],
                                [(0.0, 0.0, 0.0)] * 100, [0.0] * 100)
    assert {k: out[k] for k in ff.tracking_figures(track, TINY).as_dict()} == ff.tracking_figures(track, TINY).as_dict()
    assert (out["steps_expected"], out["steps_paired"], out["odometry_received"], out["last_step_seen"]) == \
        (100, 100, 101, 100)
    assert out["odometry_conflicts"] == 0 and out["max_error_m"] == 0.5
    # after the failsafe (0.3 .. 0.5 s) the error is 0.05 m: inside the band from 0.5 s on
    [window] = out["plant_failsafes"]
    assert (window["from_s"], window["to_s"], window["max_error_during_m"]) == (0.3, 0.5, 0.5)
    assert window["error_at_handback_m"] == 0.05 and window["max_drift_from_hold_m"] == pytest.approx(0.45)
    assert window["back_inside_band_after_s"] is None  # the flight ends 0.5 s later: not 2 s inside
    # the controller's failsafe came after 60 odometry messages: steps 0, 0, 0, 1 .. 57
    [event] = out["controller_failsafe_events"]
    assert event["odometry_step_then"] == 57 and event["t_s_approx"] == pytest.approx(0.57)
    assert out["largest_odometry_gap_after_start_wall_s"] == pytest.approx(2.001)
    assert out["largest_odometry_gap_after_start_at_s"] == pytest.approx(0.69)
    assert out["largest_command_gap_wall_s"] == pytest.approx(0.501)
    assert (out["status_with_failsafe"], out["status_messages"]) == (1, 3)


def verdict_of(out: dict, controller: str = "integral_backstepping", plant_metrics=None, **overrides) -> list[str]:
    sc = ff.Scenario("paper", 0.001, 60.0, 25.0)
    args = check_flight.argparse.Namespace(controller=controller, mode="lockstep", no_threshold=False,
                                           plant_metrics=plant_metrics)
    for k, v in overrides.items():
        setattr(args, k, v)
    return check_flight.verdict(out, sc, args)


def paper_out(rmse_m: float, paired: int = 60_000) -> dict:
    return {"flight_finished": True, "last_step_seen": 60_000, "rmse_m": rmse_m, "steps_expected": 60_000,
            "steps_paired": paired}


def test_check_flight_verdict_uses_the_documented_tolerance(tmp_path):
    # integral backstepping: 0.0213 m, allowed 10 % + 1 mm = 0.00313 m
    assert verdict_of(paper_out(0.0213 + 0.0031)) == []
    assert "not within" in verdict_of(paper_out(0.0213 + 0.0032))[0]
    assert verdict_of(paper_out(0.03), no_threshold=True) == []
    assert "steps without a paired" in verdict_of(paper_out(0.0213, paired=60_000 - 5001))[0]
    assert verdict_of(paper_out(0.0213, paired=60_000 - 5000)) == []
    plant = tmp_path / "metrics.json"
    plant.write_text(json.dumps({"controllers": {"integral_backstepping": {"rmse_m": 0.0213 + 2e-9}}}))
    assert "differs from the plant's" in verdict_of(paper_out(0.0213), plant_metrics=str(plant))[0]
    plant.write_text(json.dumps({"controllers": {"integral_backstepping": {"rmse_m": 0.0213 + 5e-10}}}))
    assert verdict_of(paper_out(0.0213), plant_metrics=str(plant)) == []
    unfinished = dict(paper_out(0.0213), flight_finished=False)
    assert "did not finish" in verdict_of(unfinished)[0]
