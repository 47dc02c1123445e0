"""Live parameters of the controller, through the standard parameter services
(what `ros2 param set` uses): a mid-flight swap of `controller_type`, and values
the controller must refuse with a reason, changing nothing."""

import time

import numpy as np
from rcl_interfaces.srv import SetParameters
from rclpy.qos import qos_profile_parameters

import flight_figures as ff
import quadharness as qh

#: The swap happens in the wind (the step to 6 m/s is at 25 s), where the
#: integrators matter: both integral controllers hold the vehicle inside the
#: scenario's 0.1 m recovery band from 26.7 s on in-process
#: (docs/flight-core-results.md: recovery 1.37 s pid, 1.71 s integral backstepping).
SWAP_TO_PID_AT_S = 27.0
SWAP_BACK_AT_S = 28.5
#: Long enough for both swaps to land mid-flight even when Python sees the flight
#: late: the lock-step loop does not wait for Python and runs at 3 to 5 kHz of
#: simulated steps per wall second, so a second of lag in a loaded rclpy executor
#: is several seconds of flight (a 34 s flight once ended before the second swap
#: arrived, on CI). The paper scenario's whole 60 s.
SWAP_FLIGHT_S = 60.0
#: Bound on the error from the first swap to the end of the flight: the recovery
#: band (in-process, integral backstepping is inside it from 26.7 s and at 0.08 m
#: by 27 s, still falling).
SWAP_BOUND_M = 0.1
#: Bound on how far the vehicle may move away from where it would have flown
#: without the swap, in the 0.5 s after a swap (against the in-process flight of
#: the controller flown before the swap, which the lock-step flight equals bit for
#: bit up to the swap). Two laws fly the same state apart a little: measured
#: 10.2 mm in the 0.5 s after the swap to PID at 27.02 s, with the handover. A swap
#: without the handover (integrators from zero) raises the tracking error by
#: 0.12 m in that time, which moves the vehicle at least that far from the
#: un-swapped flight (whose error is falling there). 30 mm tells the two apart.
#: (Measured against the trajectory, not as the rise of the tracking error: the
#: swap lands wherever Python sees the flight, 27 s on a quiet machine, 31 s on a
#: loaded one, where the error may be rising anyway.)
SWAP_KICK_BOUND_M = 0.03


def status_changes(status_msgs):
    """[(stamp ns, controller)] each time `active_controller` changes, in stamp order."""
    changes = []
    for msg, _rx in sorted(status_msgs, key=lambda m: qh.stamp_ns(m[0].header)):
        if not changes or changes[-1][1] != msg.active_controller:
            changes.append((qh.stamp_ns(msg.header), msg.active_controller))
    return changes


def in_process_positions(in_process, controller: str) -> tuple[np.ndarray, np.ndarray]:
    """(t_s, positions (n, 3) in m) of the in-process paper flight of `controller`
    (quadsim's CSV, every 10 ms)."""
    track = ff.read_quadsim_csv(in_process["dir"] / f"{controller}.csv", qh.DT_S)
    return track.t_s, track.position_m


def test_controller_type_swaps_live_mid_flight_and_status_follows(ros, launcher, in_process):
    flight = qh.start_lockstep_flight(
        ros, launcher,
        plant_args=["-p", f"duration_s:={SWAP_FLIGHT_S}"],
        controller_args=["-p", "controller_type:=integral_backstepping"], deterministic=True)
    params = qh.ParameterClient(ros, "/controller")
    params.wait()
    assert params.get("controller_type") == {"controller_type": "integral_backstepping"}

    swaps = []
    for at_s, kind in ((SWAP_TO_PID_AT_S, "pid"), (SWAP_BACK_AT_S, "integral_backstepping")):
        flight.wait_sim_time(at_s)
        result = params.set("controller_type", kind)
        assert result.successful, f"swap to {kind} refused: {result.reason}"
        assert params.get("controller_type") == {"controller_type": kind}
        # `status` reports the new controller (it is applied between two steps).
        # Python may be seconds behind the flight on a loaded machine: wait as
        # long as status messages still arrive.
        qh.wait_while_progressing(
            lambda: any(m.active_controller == kind and qh.stamp_ns(m.header) > at_s * 1e9
                        for m, _ in flight.status.messages()),
            flight.status.count, 10.0, f"a status message reporting {kind}")
        swaps.append(kind)

    report = flight.finish()
    assert report.steps == report.planned_steps, report.text
    # Every step flown on its own stamped reference: the flight before the swap
    # is the in-process one, bit for bit (asserted below).
    flight.assert_deterministic()
    track = qh.build_track(flight.odom.messages(), flight.references.messages(), report.steps)
    changes = status_changes(flight.status.messages())
    assert [c for _, c in changes] == ["integral_backstepping", "pid", "integral_backstepping"], changes
    assert changes[-1][0] / 1e9 <= SWAP_FLIGHT_S - 1.0, f"the last swap came too late to be judged: {changes}"

    error = track.error_m
    t = track.t_s
    first_swap_s = changes[1][0] / 1e9
    window = t >= SWAP_TO_PID_AT_S
    peak = float(error[window].max())
    print(f"\nswaps at {[c[0] / 1e9 for c in changes[1:]]} s; max error from "
          f"{SWAP_TO_PID_AT_S} s to the end: {peak:.4f} m")
    assert first_swap_s >= SWAP_TO_PID_AT_S
    assert peak <= SWAP_BOUND_M, f"max error {peak:.4f} m after the swaps"
    # Where the vehicle would have been without the swaps, at the in-process
    # samples (every 10 ms, on the step grid).
    t_ip, p_ip = in_process_positions(in_process, "integral_backstepping")
    keep = t_ip <= t[-1]
    t_ip, p_ip = t_ip[keep], p_ip[keep]
    steps_ip = np.rint(t_ip / qh.DT_S).astype(int)
    deviation = np.linalg.norm(track.position_m[steps_ip] - p_ip, axis=1)
    before_swap = t_ip < first_swap_s - 0.02
    assert deviation[before_swap].max() <= 1e-9, \
        f"the flight differs from in-process by {deviation[before_swap].max():.3g} m before any swap"
    for stamp, kind in changes[1:]:
        # The status with the new name answers the first odometry after the swap,
        # at most one status period (0.02 s) after the swap itself.
        at = np.searchsorted(t_ip, stamp / 1e9 - 0.02)
        after = (t_ip >= t_ip[at]) & (t_ip <= t_ip[at] + 0.5)
        kick = float(deviation[after].max() - deviation[at])
        print(f"swap to {kind} near {t_ip[at]:.3f} s: {deviation[at] * 1e3:.3f} mm from the un-swapped "
              f"flight, {kick * 1e3:.3f} mm further in the next 0.5 s")
        assert kick <= SWAP_KICK_BOUND_M, f"the swap to {kind} kicked the vehicle by {kick:.4f} m"


def test_invalid_values_are_refused_with_a_reason_and_change_nothing(ros, launcher, in_process):
    duration_s = 6.0
    flight = qh.start_lockstep_flight(ros, launcher, plant_args=["-p", f"duration_s:={duration_s}"],
                                      deterministic=True)
    params = qh.ParameterClient(ros, "/controller")
    params.wait()
    watched = ("controller_type", "gains.backstepping.position", "gains.pid.position_kp")
    before = params.get(*watched)
    assert before == {"controller_type": "backstepping", "gains.backstepping.position": [2.5, 2.5, 3.0],
                      "gains.pid.position_kp": [9.25, 9.25, 13.0]}

    flight.wait_sim_time(2.0)
    attempts = [
        ("controller_type", "lqr"),                          # not a controller
        ("controller_type", 3),                              # wrong type
        ("gains.backstepping.position", "fast"),             # wrong type for a gain of the active law
        ("gains.backstepping.position", 2.5),                # a double where an array of 3 is declared
        ("gains.backstepping.position", [2.5, 2.5]),         # wrong length
        ("gains.backstepping.position", [-1.0, 2.5, 3.0]),   # fails the gains' validation
        ("gains.pid.position_kp", [float("nan"), 9.25, 13.0]),
    ]
    refused = {}
    for name, value in attempts:
        result = params.set(name, value)
        assert not result.successful, f"{name} = {value!r} was accepted"
        assert result.reason.strip(), f"{name} = {value!r} refused without a reason"
        refused[f"{name} = {value!r}"] = result.reason
    print("\n" + "\n".join(f"refused {k}: {v}" for k, v in refused.items()))
    assert params.get(*watched) == before

    report = flight.finish()
    assert report.steps == report.planned_steps, report.text
    assert {m.active_controller for m, _ in flight.status.messages()} == {"backstepping"}
    # Nothing changed: the flight is the in-process backstepping flight, step for
    # step. Deterministic (every step on its own stamped reference), so to 1e-9
    # (it was 10 um, a margin for the reference fallbacks a loaded machine caused).
    flight.assert_deterministic()
    track = qh.build_track(flight.odom.messages(), flight.references.messages(), report.steps)
    deviation = ff.max_deviation(track, ff.read_quadsim_csv(in_process["dir"] / "backstepping.csv", qh.DT_S))
    print(f"max distance from the in-process backstepping flight: {deviation:.3g} m")
    assert deviation <= 1e-9


#: The issue's parameter flood: requests sent at once on one client, none awaited
#: before the last is sent.
PIPELINED_REQUESTS = 1000
#: ros2_edge::session::PENDING_PARAMETER_CHANGES is the bound a refusal names.
BUSY_REASON = "busy:"


def test_a_thousand_pipelined_requests_are_all_answered_and_no_op_sets_leave_the_flight_alone(
        ros, launcher, in_process):
    """1,000 `set_parameters` sent at once, mid-flight, on one client with the
    parameter services' own QoS (rclpy's AsyncParameterClient uses it: keep last
    1000): each is answered, accepted or refused as busy, and as each sets a gain
    to the value it has, the lock-step flight stays the in-process flight, bit for bit."""
    duration_s = 12.0
    # Deterministic: the flood loads the single-threaded controller, which made a
    # 0.5 s reference wait (the default) run out more often, not less.
    flight = qh.start_lockstep_flight(ros, launcher, plant_args=["-p", f"duration_s:={duration_s}"],
                                      deterministic=True)
    params = qh.ParameterClient(ros, "/controller")
    params.wait()
    name = "gains.backstepping.position"
    current = params.get(name)[name]
    client = ros.node.create_client(SetParameters, "/controller/set_parameters", qos_profile=qos_profile_parameters)
    assert client.wait_for_service(timeout_sec=qh.SERVICE_WAIT_S)
    # One request first, so that the client's reader is matched before the flood.
    first = params._call(client, SetParameters.Request(parameters=[qh.parameter(name, current)]))
    assert first.results[0].successful, first.results[0].reason

    flight.wait_sim_time(2.0)
    request = SetParameters.Request(parameters=[qh.parameter(name, current)])
    sent = time.monotonic()
    futures = [client.call_async(request) for _ in range(PIPELINED_REQUESTS)]
    # As long as answers still come in (beside two CPU hogs on a loaded 2-core
    # machine, 1,000 took longer than a fixed 120 s wait).
    qh.wait_while_progressing(lambda: all(f.done() for f in futures), lambda: sum(f.done() for f in futures), 30.0,
                              f"answers to {PIPELINED_REQUESTS} pipelined requests", limit=900.0, poll=0.1,
                              context=lambda: f"{sum(f.done() for f in futures)} answered")
    answered_s = time.monotonic() - sent
    results = [f.result().results for f in futures]
    assert all(len(r) == 1 for r in results)
    accepted = sum(r[0].successful for r in results)
    refusals = [r[0].reason for r in results if not r[0].successful]
    print(f"\n{PIPELINED_REQUESTS} pipelined set_parameters answered in {answered_s:.2f} s: "
          f"{accepted} accepted, {len(refusals)} refused")
    assert all(reason.startswith(BUSY_REASON) for reason in refusals), sorted(set(refusals))[:3]
    assert accepted >= 1
    assert params.get(name) == {name: current}

    report = flight.finish()
    assert report.steps == report.planned_steps, report.text
    flight.assert_deterministic()
    track = qh.build_track(flight.odom.messages(), flight.references.messages(), report.steps)
    t_ip, p_ip = in_process_positions(in_process, "backstepping")
    keep = t_ip <= track.t_s[-1]
    steps_ip = np.rint(t_ip[keep] / qh.DT_S).astype(int)
    deviation = np.linalg.norm(track.position_m[steps_ip] - p_ip[keep], axis=1)
    assert deviation.max() <= 1e-9, \
        f"no-op parameter sets moved the flight by {deviation.max():.3g} m from the in-process one"
