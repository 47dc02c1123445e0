"""Tracking: the paper scenario (config/scenarios/paper.yaml, 60 s, wind step
0 -> 6 m/s at 25 s) flown in lock-step over DDS by each controller, with the
tracking error computed here, in Python, from the `odom` and `reference`
messages received (not from the nodes' own figures), by flight_figures.py: the
definitions of quad_sim's MetricsRecorder, with the settings of the scenario file.

Thresholds. The in-process figures of docs/flight-core-results.md (`quadsim
compare`, the same models without DDS) are the yardstick:

- every figure within 10 % + 1 mm (recovery time: 10 % + 50 ms) of the
  documented value. The lock-step loop is designed to compute exactly what the
  in-process loop computes (docs/nodes.md: the positions agree to 1e-15 m), so
  the margin is not for noise: it says how far a change of the transport may move
  the results before this test calls it a regression;
- the flight is the in-process trajectory run now (quadsim's 100 Hz time
  series) to 1e-9 m, which would catch a corrupted or stale message that the
  10 % figures forgive: the controller flies every step on the reference of its
  own stamp (`deterministic=True`; asserted), so nothing of the machine's load
  can move it;
- the comparisons the paper makes, in the direction the in-process figures show
  (asserted on both the in-process and the DDS figures, see
  test_the_paper_comparison_holds_over_dds).
"""

import math

import pytest

import flight_figures as ff
import quadharness as qh

CONTROLLERS = ("pid", "backstepping", "integral_backstepping")

#: docs/flight-core-results.md, "The paper's scenario, in-process" (2026-12-13).
DOCUMENTED = {
    "pid": dict(rmse_m=0.0224, rmse_before_disturbance_m=0.0127, rmse_after_disturbance_m=0.0264,
                max_error_after_disturbance_m=0.1221, recovery_time_s=1.370, steady_state_error_m=0.0137,
                max_tilt_rad=0.273),
    "backstepping": dict(rmse_m=0.1373, rmse_before_disturbance_m=0.0111, rmse_after_disturbance_m=0.1719,
                         max_error_after_disturbance_m=0.2006, recovery_time_s=None, steady_state_error_m=0.1567,
                         max_tilt_rad=0.348),
    "integral_backstepping": dict(rmse_m=0.0213, rmse_before_disturbance_m=0.0049,
                                  rmse_after_disturbance_m=0.0265, max_error_after_disturbance_m=0.1236,
                                  recovery_time_s=1.708, steady_state_error_m=0.0062, max_tilt_rad=0.355),
}

RELATIVE_MARGIN = 0.10
ABSOLUTE_MARGIN_M = 0.001
ABSOLUTE_MARGIN_RECOVERY_S = 0.05
ABSOLUTE_MARGIN_TILT_RAD = 0.01
#: Largest distance from the in-process trajectory (see the module docs; it was
#: 1e-5, a margin for the reference fallbacks of the controller's default 0.5 s
#: wait, before the flights were deterministic).
TRAJECTORY_TOLERANCE_M = 1e-9
#: The recovery band of the scenario's metrics (config/scenarios/paper.yaml).
RECOVERY_BAND_M = qh.PAPER.metrics.recovery_band_m


def close_enough(measured, documented, name: str) -> bool:
    if documented is None or measured is None:
        return documented is None and measured is None
    absolute = {"recovery_time_s": ABSOLUTE_MARGIN_RECOVERY_S,
                "max_tilt_rad": ABSOLUTE_MARGIN_TILT_RAD}.get(name, ABSOLUTE_MARGIN_M)
    return abs(measured - documented) <= RELATIVE_MARGIN * abs(documented) + absolute


def fly_paper(module_sessions, controller: str) -> dict:
    with module_sessions(controller) as (launcher, ros):
        flight = qh.start_lockstep_flight(
            ros, launcher, status=False,
            controller_args=["-p", f"controller_type:={controller}"], deterministic=True)
        report = flight.finish()
        assert report.steps == report.planned_steps == qh.PAPER.steps, report.text
        flight.assert_deterministic()
        odom, refs = flight.odom.messages(), flight.references.messages()
        track = qh.build_track(odom, refs, report.steps)
        figures = ff.tracking_figures(track, qh.PAPER).as_dict()
        return {"figures": figures, "track": track, "report": report,
                "received": {"odom": len(odom), "reference": len(refs)}}


@pytest.fixture(scope="module")
def paper_flight(module_sessions):
    """The paper flight of one controller, flown on first use (each on its own
    domain, with its own processes and rclpy context) and kept for the module."""
    done: dict[str, object] = {}

    def get(controller: str) -> dict:
        if controller not in done:
            try:
                done[controller] = fly_paper(module_sessions, controller)
            except BaseException as e:  # noqa: BLE001 - reported to every test that needs it
                done[controller] = e
                raise
        result = done[controller]
        if isinstance(result, BaseException):
            pytest.fail(f"the {controller} flight failed: {result}", pytrace=False)
        return result

    return get


def describe(controller, figures, in_process, report, received, deviation):
    rows = [f"{controller}: Python-computed vs in-process (now) vs documented; plant's own figures last"]
    for name in DOCUMENTED[controller]:
        rows.append(f"  {name:32s} {fmt(figures[name])} {fmt(in_process.get(name))} "
                    f"{fmt(DOCUMENTED[controller][name])} {fmt(report.figures.get(name))}")
    rows.append(f"  max distance from the in-process trajectory: {deviation:.3g} m")
    rows.append(f"  messages received: {received}; {report.text.splitlines()[0]}")
    return "\n".join(rows)


def fmt(v):
    return f"{'never':>10s}" if v is None else f"{v:10.6f}"


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_each_controller_tracks_the_paper_scenario_over_dds(paper_flight, in_process, controller):
    flight = paper_flight(controller)
    figures, report = flight["figures"], flight["report"]
    reference = in_process["metrics"][controller]
    deviation = ff.max_deviation(flight["track"],
                                 ff.read_quadsim_csv(in_process["dir"] / f"{controller}.csv", qh.DT_S))
    summary = describe(controller, figures, reference, report, flight["received"], deviation)
    print("\n" + summary)

    assert not report.figures["diverged"], summary
    for name, documented in DOCUMENTED[controller].items():
        assert close_enough(figures[name], documented, name), f"{name}: {figures[name]} vs {documented}\n{summary}"
        # The same margin around what the in-process loop gives today.
        assert close_enough(figures[name], reference[name], name), \
            f"{name}: {figures[name]} vs in-process {reference[name]}\n{summary}"
    assert deviation <= TRAJECTORY_TOLERANCE_M, summary


def test_the_paper_comparison_holds_over_dds(paper_flight, in_process):
    """The paper's before/after comparison, asserted in the direction the measured
    in-process figures show (docs/flight-core-results.md, "Against the paper's
    claims"): each claim must hold for the in-process figures and for the figures
    computed here from the DDS messages."""
    dds = {c: paper_flight(c)["figures"] for c in CONTROLLERS}
    inproc = in_process["metrics"]

    def claims(m):
        return {
            # The wind step hurts every controller: RMSE after 25 s above before,
            # and a peak error outside the recovery band.
            **{f"{c}: RMSE after the step > before": m[c]["rmse_after_disturbance_m"]
               > m[c]["rmse_before_disturbance_m"] for c in CONTROLLERS},
            **{f"{c}: peak error after the step > {RECOVERY_BAND_M} m": m[c]["max_error_after_disturbance_m"]
               > RECOVERY_BAND_M for c in CONTROLLERS},
            # Plain backstepping keeps a steady-state offset and never returns into the band ...
            "backstepping: steady-state error > band": m["backstepping"]["steady_state_error_m"] > RECOVERY_BAND_M,
            "backstepping: never recovers": m["backstepping"]["recovery_time_s"] is None,
            # ... which integral action removes.
            "integral_backstepping: steady-state < backstepping's":
                m["integral_backstepping"]["steady_state_error_m"] < m["backstepping"]["steady_state_error_m"],
            "pid: steady-state < backstepping's":
                m["pid"]["steady_state_error_m"] < m["backstepping"]["steady_state_error_m"],
            "integral_backstepping recovers": m["integral_backstepping"]["recovery_time_s"] is not None,
            # Not the paper's finding: our PID has integral action and recovers too.
            "pid recovers": m["pid"]["recovery_time_s"] is not None,
            # Before the wind, integral backstepping (with the reference feed-forward) is best.
            "integral_backstepping: best RMSE before the step":
                m["integral_backstepping"]["rmse_before_disturbance_m"]
                < min(m["pid"]["rmse_before_disturbance_m"], m["backstepping"]["rmse_before_disturbance_m"]),
        }

    expected, measured = claims(inproc), claims(dds)
    assert all(expected.values()), f"the in-process figures no longer show: {[k for k, v in expected.items() if not v]}"
    failed = [k for k, v in measured.items() if not v]
    assert not failed, f"over DDS: {failed}\n{dds}"
    for c in CONTROLLERS:
        assert math.isfinite(dds[c]["rmse_m"])
