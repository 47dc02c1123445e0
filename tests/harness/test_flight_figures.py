"""Unit tests of flight_figures (no DDS): pairing, the figures of hand-made series
against values worked out by hand, and the figures of `quadsim`'s own CSV time
series against the metrics.json it wrote (the Rust recorder), to 1e-9."""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import subprocess
from pathlib import Path

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from nav_msgs.msg import Odometry
from quadrotor_msgs.msg import TrajectoryReference

import flight_figures as ff

REPO = Path(__file__).resolve().parents[2]

#: A small scenario whose figures are easy to work out: 10 steps of 0.5 s, the
#: transient to 1 s, the onset at 2.5 s, the steady state from 4 s.
SMALL = ff.Scenario(name="small", dt_s=0.5, duration_s=5.0, onset_s=2.5,
                    metrics=ff.MetricsParams(transient_s=1.0, recovery_band_m=0.1,
                                             steady_state_window_s=1.0, divergence_error_m=10.0))
#: One error per step of SMALL: t = 0, 0.5, ..., 4.5 s.
SMALL_ERRORS = [1.0, 0.5, 0.3, 0.0, 0.4, 0.6, 0.3, 0.05, 0.08, 0.0]
SMALL_TILTS = [0.0, 0.1, 0.2, 0.35, 0.1, 0.0, 0.05, 0.0, 0.0, 0.0]
REFERENCE = (1.0, -2.0, 3.0)


def track_of(errors, tilts=None, scenario=SMALL, steps=None) -> ff.Track:
    """A track whose error at each step is `errors[i]`: the position is the reference
    moved by errors[i] along the 3-4-5 direction (0.6, 0.8, 0)."""
    steps = list(range(len(errors))) if steps is None else steps
    positions = [(REFERENCE[0] - 0.6 * e, REFERENCE[1] - 0.8 * e, REFERENCE[2]) for e in errors]
    return ff.Track.from_steps(steps, scenario.dt_s, positions, [REFERENCE] * len(errors),
                               tilts if tilts is not None else [0.0] * len(errors))


# --------------------------------------------------------------------------------
# figures of hand-made series
# --------------------------------------------------------------------------------


def test_figures_of_a_small_series_are_the_hand_computed_ones():
    m = ff.tracking_figures(track_of(SMALL_ERRORS, SMALL_TILTS), SMALL)
    # after the transient (t >= 1 s): steps 2..9; before the onset (t < 2.5 s): 2..4; after: 5..9
    assert m.rmse_m == pytest.approx(math.sqrt((0.09 + 0.0 + 0.16 + 0.36 + 0.09 + 0.0025 + 0.0064 + 0.0) / 8))
    assert m.rmse_before_disturbance_m == pytest.approx(math.sqrt((0.09 + 0.0 + 0.16) / 3))
    assert m.rmse_after_disturbance_m == pytest.approx(math.sqrt((0.36 + 0.09 + 0.0025 + 0.0064 + 0.0) / 5))
    assert m.max_error_after_disturbance_m == pytest.approx(0.6)
    # last step outside the 0.1 m band after the onset: t = 3.0 s; inside from 3.5 s: 3.5 - 2.5
    assert m.recovery_time_s == pytest.approx(1.0)
    # steady state from 5 - 1 = 4 s: steps 8 and 9
    assert m.steady_state_error_m == pytest.approx((0.08 + 0.0) / 2)
    assert m.max_tilt_rad == 0.35
    assert m.saturation_fraction is None  # a track from messages does not know
    assert m.tilt_limit_fraction is None and m.rotor_floor_fraction is None
    assert (m.diverged, m.lost_track, m.steps) == (False, False, 10)


def test_the_transient_is_left_out_of_every_rmse_but_not_of_the_peak_after_onset():
    # An onset inside the transient: the step at 0.5 s counts after the onset but not in the RMSE.
    scenario = ff.Scenario("s", 0.5, 5.0, onset_s=0.5, metrics=SMALL.metrics)
    m = ff.tracking_figures(track_of([0.0, 2.0] + [0.0] * 8), scenario)
    assert m.max_error_after_disturbance_m == 2.0
    assert m.rmse_m == 0.0 and m.rmse_after_disturbance_m == pytest.approx(math.sqrt(4.0 / 9))
    assert m.rmse_before_disturbance_m is None  # no step after the transient and before the onset
    assert m.recovery_time_s == pytest.approx(0.5)  # outside at 0.5 s, inside from 1.0 s


def test_no_recovery_when_the_error_is_outside_the_band_at_the_last_step():
    m = ff.tracking_figures(track_of(SMALL_ERRORS[:-1] + [0.2]), SMALL)
    assert m.recovery_time_s is None
    # inside at every step after the onset: recovered at once
    m = ff.tracking_figures(track_of(SMALL_ERRORS[:5] + [0.01] * 5), SMALL)
    assert m.recovery_time_s == 0.0


def test_without_an_onset_everything_after_the_transient_is_before_the_disturbance():
    scenario = ff.Scenario("calm", 0.5, 5.0, onset_s=None, metrics=SMALL.metrics)
    m = ff.tracking_figures(track_of(SMALL_ERRORS), scenario)
    assert m.rmse_before_disturbance_m == m.rmse_m
    assert (m.rmse_after_disturbance_m, m.max_error_after_disturbance_m, m.recovery_time_s) == (None, None, None)


def test_a_diverging_step_ends_the_figures_there():
    errors = SMALL_ERRORS[:6] + [10.5] + SMALL_ERRORS[7:]  # past the 10 m bound at t = 3 s
    m = ff.tracking_figures(track_of(errors), SMALL)
    assert (m.diverged, m.steps, m.recovery_time_s) == (True, 6, None)
    assert m.max_error_after_disturbance_m == 0.6
    assert m.steady_state_error_m is None  # the run stopped before the window (Rust: NaN, null in JSON)
    tilted = ff.tracking_figures(track_of(SMALL_ERRORS, [0.0] * 3 + [math.pi / 2 + 0.01] + [0.0] * 6), SMALL)
    assert (tilted.diverged, tilted.steps) == (True, 3)


def test_saturation_fraction_when_the_series_has_it():
    t = track_of(SMALL_ERRORS)
    t = ff.Track.from_steps(t.steps, t.dt_s, t.position_m, t.reference_m, t.tilt_rad,
                            saturated=[True, False, True] + [False] * 7)
    assert ff.tracking_figures(t, SMALL).saturation_fraction == pytest.approx(0.2)
    t = ff.Track.from_steps(t.steps, t.dt_s, t.position_m, t.reference_m, t.tilt_rad,
                            saturated=[True, False, True] + [False] * 7,
                            limits=[[True, False, False, False], [False] * 4,
                                    [False, False, True, False]] + [[False] * 4] * 7)
    m = ff.tracking_figures(t, SMALL)
    assert (m.rotor_floor_fraction, m.rotor_ceiling_fraction) == (pytest.approx(0.1), 0.0)
    assert (m.tilt_limit_fraction, m.thrust_boost_cap_fraction) == (pytest.approx(0.1), 0.0)


def test_lost_track_needs_the_error_above_its_bound_for_the_whole_time():
    # 0.5 s steps, transient 1 s; 1.5 m for 1.5 s (3 steps) then 0: lost with a
    # 1.5 s time, not with 2 s; nor when the run of steps is broken.
    def figures(errors, time_s):
        metrics = dataclasses.replace(SMALL.metrics, lost_track_error_m=1.0, lost_track_time_s=time_s)
        return ff.tracking_figures(track_of(errors), dataclasses.replace(SMALL, metrics=metrics))

    errors = [0.0, 0.0, 1.5, 1.5, 1.5] + [0.0] * 5
    assert figures(errors, 1.5).lost_track
    assert not figures(errors, 2.0).lost_track
    assert not figures([0.0, 0.0, 1.5, 0.5, 1.5, 1.5] + [0.0] * 4, 1.5).lost_track
    # before the transient it does not count
    assert not figures([1.5, 1.5, 1.5] + [0.0] * 7, 1.5).lost_track


def test_after_a_failsafe_back_inside_the_band_counts_once_it_stays_there():
    # 0.1 s steps; a hold from 1.0 s to 2.0 s; outside the band until 2.5 s, a blip at 3.0 s.
    scenario = ff.Scenario("hold", 0.1, 10.0, onset_s=None, metrics=SMALL.metrics)
    t = np.arange(100) * 0.1
    errors = np.where(t < 2.45, 1.0, 0.05)
    errors[30] = 0.5  # back outside at 3.0 s: the 2 s run starts again at 3.1 s
    track = track_of(errors.tolist(), scenario=scenario)
    assert ff.settle_time_s(track, 2.0, 0.1) == pytest.approx(3.1 - 2.0)
    assert ff.settle_time_s(track_of([1.0] * 100, scenario=scenario), 2.0, 0.1) is None

    # the hold drifts: the odometry moves 0.02 m along x per step from 1.0 s (step 10) on
    pairing = ff.Pairing(
        odometry={k: ff.OdometryStep((0.02 * max(0, k - 10), 0.0, 0.0), 0.0) for k in range(100)},
        references={}, odometry_conflicts=[], reference_conflicts=[], dt_s=0.1)
    w = ff.hold_window_figures(pairing, track, scenario, 1.0, 2.0)
    assert w["length_s"] == 1.0 and w["to_s"] == 2.0
    assert w["max_drift_from_hold_m"] == pytest.approx(0.2)  # at 2.0 s, step 20
    assert w["max_error_during_m"] == pytest.approx(1.0) and w["error_at_handback_m"] == pytest.approx(1.0)
    assert w["max_error_5s_after_m"] == pytest.approx(1.0)  # 2.1 .. 7.0 s
    assert w["back_inside_band_after_s"] == pytest.approx(1.1)
    open_window = ff.hold_window_figures(pairing, track, scenario, 9.0, None)
    assert (open_window["to_s"], open_window["length_s"], open_window["back_inside_band_after_s"]) == (None, None, None)


# --------------------------------------------------------------------------------
# the per-step quantities
# --------------------------------------------------------------------------------


def test_error_norm_and_the_track_errors_agree_bit_for_bit():
    rng = np.random.default_rng(3)
    refs, pos = rng.normal(size=(200, 3)), rng.normal(size=(200, 3))
    track = ff.Track.from_steps(range(200), 0.001, pos.tolist(), refs.tolist(), [0.0] * 200)
    assert track.error_m.tolist() == [ff.error_norm(r, p) for r, p in zip(refs.tolist(), pos.tolist())]
    assert ff.error_norm((3.0, 4.0, 12.0), (0.0, 0.0, 0.0)) == 13.0


def test_tilt_from_a_quaternion_is_the_angle_of_body_z_from_world_z():
    rng = np.random.default_rng(7)
    for q in rng.normal(size=(100, 4)):
        x, y, z, w = q / np.linalg.norm(q)
        # body z in world coordinates: the third column of the rotation matrix
        r22 = 1.0 - 2.0 * (x * x + y * y)
        assert ff.tilt_from_quaternion(x, y, z, w) == pytest.approx(math.acos(r22), abs=1e-12)
    # 0.3 rad about x, then the same about a horizontal axis at 40 degrees, with yaw
    assert ff.tilt_from_quaternion(math.sin(0.15), 0.0, 0.0, math.cos(0.15)) == pytest.approx(0.3, abs=1e-15)
    half = 0.15
    axis = (math.cos(0.7), math.sin(0.7))
    assert ff.tilt_from_quaternion(axis[0] * math.sin(half), axis[1] * math.sin(half), 0.0,
                                   math.cos(half)) == pytest.approx(0.3, abs=1e-15)
    assert ff.tilt_from_euler(0.2, -0.1) == pytest.approx(math.acos(math.cos(0.2) * math.cos(0.1)))


def test_steps_and_stamps_are_rust_s():
    paper = ff.load_scenario(REPO / "config/scenarios/paper.yaml")
    assert (paper.steps, paper.step_ns) == (60_000, 1_000_000)
    assert ff.round_half_away(2.5) == 3 and ff.round_half_away(-2.5) == -3  # Python's round gives 2
    assert ff.step_of(25_000_000_000, paper.step_ns) == 25_000
    with pytest.raises(ff.OffGrid):
        ff.step_of(25_000_000_001, paper.step_ns)


def test_the_scenario_files_give_the_settings_quad_sim_reads():
    paper = ff.load_scenario(REPO / "config/scenarios/paper.yaml")
    assert paper == ff.Scenario("paper", 0.001, 60.0, 25.0, ff.MetricsParams(5.0, 0.1, 5.0, 10.0))
    onsets = {p.stem: ff.load_scenario(p).onset_s for p in (REPO / "config/scenarios").glob("*.yaml")}
    assert onsets == {"paper": 25.0, "hover_gust": 10.0, "turbulence": 10.0,
                      "hover_constant_wind": 0.0, "setpoint_step": None, "fast_circle": None,
                      "mass_mismatch": None, "fast_spiral": None, "yaw_turn": 0.0}
    assert ff.load_scenario(REPO / "config/scenarios/hover_gust.yaml").metrics.recovery_band_m == 0.05
    with pytest.raises(ValueError, match="unknown metrics"):
        ff.scenario_from_dict({"name": "x", "dt_s": 0.1, "duration_s": 1.0, "metrics": {"transient": 1.0}})


# --------------------------------------------------------------------------------
# pairing rclpy's messages
# --------------------------------------------------------------------------------


def odometry(step: int, x: float, tilt_rad: float = 0.0) -> Odometry:
    m = Odometry()
    m.header.stamp = Time(sec=step // 1000, nanosec=(step % 1000) * 1_000_000)
    m.pose.pose.position.x = x
    m.pose.pose.orientation.x = math.sin(tilt_rad / 2)
    m.pose.pose.orientation.w = math.cos(tilt_rad / 2)
    return m


def reference(step: int, x: float) -> TrajectoryReference:
    m = TrajectoryReference()
    m.header.stamp = Time(sec=step // 1000, nanosec=(step % 1000) * 1_000_000)
    m.position.x = x
    return m


def test_messages_pair_by_stamp_whatever_order_and_repeats_they_come_in():
    odom = [odometry(k, 0.1 * k, 0.01 * k) for k in (2, 0, 1, 0, 3)]  # step 0 re-sent, out of order
    refs = [reference(k, 0.1 * k + 0.5) for k in (0, 1, 2, 3, 3)]
    track = ff.build_track(odom, refs, 4, 0.001)
    assert track.steps.tolist() == [0, 1, 2, 3]
    assert track.t_s.tolist() == [0.0, 0.001, 0.002, 0.003]
    assert track.error_m == pytest.approx([0.5] * 4)
    # (acos near 1 resolves small angles to about 1e-16 / angle: Rust's formula too)
    assert track.tilt_rad == pytest.approx([0.0, 0.01, 0.02, 0.03], abs=1e-13)


def test_a_missing_step_or_a_different_repeat_is_an_error_for_a_whole_flight():
    refs = [reference(k, 0.0) for k in range(3)]
    with pytest.raises(ff.PairingError, match="1 odometry steps missing"):
        ff.build_track([odometry(0, 0.0), odometry(2, 0.0)], refs, 3, 0.001)
    with pytest.raises(ff.PairingError, match="two different messages"):
        ff.build_track([odometry(k, 0.0) for k in range(3)] + [odometry(1, 0.5)], refs, 3, 0.001)
    # ... and is counted, not fatal, for a partial one (the container check)
    pairing = ff.pair_by_stamp([odometry(0, 0.0), odometry(2, 0.0), odometry(2, 9.0)], refs, 0.001)
    assert pairing.paired_steps(3) == [0, 2] and pairing.odometry_conflicts == [2]
    assert pairing.missing(3) == ([1], [])
    with pytest.raises(ff.OffGrid):
        m = odometry(0, 0.0)
        m.header.stamp.nanosec = 500
        ff.pair_by_stamp([m], [], 0.001)


def test_the_figures_of_paired_messages_are_those_of_the_same_series():
    # SMALL's series at 1 ms steps, carried by messages
    errors = SMALL_ERRORS
    odom = [odometry(k, 0.0, SMALL_TILTS[k]) for k in range(10)]
    refs = [reference(k, e) for k, e in enumerate(errors)]
    track = ff.build_track(odom, refs, 10, 0.001)
    scenario = ff.Scenario("ms", 0.001, 0.010, onset_s=0.0025,
                           metrics=ff.MetricsParams(0.001, 0.1, 0.001, 10.0))
    m = ff.tracking_figures(track, scenario)
    assert m.max_error_after_disturbance_m == 0.6 and m.steady_state_error_m == 0.0
    assert m.max_tilt_rad == pytest.approx(0.35, abs=1e-15)


# --------------------------------------------------------------------------------
# against the Rust recorder: quadsim's CSV and metrics.json
# --------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def quadsim_runs(bin_dir, tmp_path_factory):
    """`quadsim compare` with every step in the CSV: {scenario: (Scenario, out dir)}."""
    runs = {}
    for name in ("paper", "hover_gust", "hover_constant_wind"):
        out = tmp_path_factory.mktemp(f"quadsim-{name}")
        path = REPO / "config/scenarios" / f"{name}.yaml"
        subprocess.run([str(bin_dir / "quadsim"), "compare", "--scenario", str(path), "--out", str(out),
                        "--no-plots", "--sample-period-s", "0.001"], cwd=REPO, check=True, capture_output=True)
        runs[name] = (ff.load_scenario(path), out)
    return runs


@pytest.mark.parametrize("controller", ["pid", "backstepping", "integral_backstepping"])
@pytest.mark.parametrize("scenario_name", ["paper", "hover_gust", "hover_constant_wind"])
def test_the_figures_of_quadsims_csv_are_its_metrics_json(quadsim_runs, scenario_name, controller):
    scenario, out = quadsim_runs[scenario_name]
    track = ff.read_quadsim_csv(out / f"{controller}.csv", scenario.dt_s)
    assert track.steps.tolist() == list(range(scenario.steps)), "the CSV should hold every step"
    with open(out / f"{controller}.csv", newline="") as f:
        rust_errors = [float(row["error_norm_m"]) for row in csv.DictReader(f)]
    assert track.error_m.tolist() == rust_errors, "error_norm should repeat nalgebra's norm bit for bit"

    python = ff.tracking_figures(track, scenario).as_dict()
    rust = json.loads((out / "metrics.json").read_text())["controllers"][controller]
    print(f"\n{scenario_name} {controller}: " + ", ".join(f"{k} {python[k]!r}" for k in python))
    assert set(python) == set(rust) - {"wall_time_s"}
    for key, value in python.items():
        if isinstance(rust[key], float) and value is not None:
            assert abs(value - rust[key]) <= 1e-9, f"{key}: Python {value!r}, Rust {rust[key]!r}"
        else:
            assert value == rust[key], f"{key}: Python {value!r}, Rust {rust[key]!r}"
    # the sums repeat Rust's order of operations: the RMSEs are bit for bit
    assert python["rmse_m"] == rust["rmse_m"]
