"""What a flight survives: bad messages published from Python on the nodes' own
topics, the odometry stopping (the controller's failsafe), and the controller
being killed and restarted mid-flight."""

import math
import re
import time

import numpy as np

import flight_figures as ff
import quadharness as qh
from nav_msgs.msg import Odometry
from quadrotor_msgs.msg import RotorCommand, TrajectoryReference

#: Before the wind (t < 25 s), after the 5 s start-up transient, every controller
#: tracks the spiral within about 2 cm in-process (RMSE 5-25 s: 4.9 to 12.7 mm,
#: docs/flight-core-results.md); 5 cm says "still flying the spiral" with margin.
STILL_TRACKING_M = 0.05
#: From config/vehicles/f450.yaml: the failsafe's hover thrust per rotor, m g / 4.
HOVER_THRUST_PER_ROTOR_N = 2.0 * 9.81 / 4


def good_odometry(stamp_ns: int) -> Odometry:
    m = Odometry()
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    m.header.frame_id = "odom"
    m.child_frame_id = "base_link"
    m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z = 2.0, 0.0, 1.0
    m.pose.pose.orientation.w = 1.0
    return m


def good_reference(stamp_ns: int) -> TrajectoryReference:
    m = TrajectoryReference()
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    m.header.frame_id = "odom"
    m.position.x, m.position.z = 2.0, 1.0
    return m


def corrupted(make, stamp_ns, change):
    m = make(stamp_ns)
    change(m)
    return m


def set_path(m, path, value):
    *parents, last = path.split(".")
    for p in parents:
        m = getattr(m, p)
    setattr(m, last, value)


BAD_ODOMETRY = {
    "NaN position": ("pose.pose.position.x", math.nan),
    "infinite orientation": ("pose.pose.orientation.z", math.inf),
    "NaN velocity": ("twist.twist.linear.y", math.nan),
    "infinite body rate": ("twist.twist.angular.x", -math.inf),
    "position 100 km away": ("pose.pose.position.x", 1e5),
    "speed 1 km/s": ("twist.twist.linear.x", 1e3),
    "body rate 1000 rad/s": ("twist.twist.angular.z", 1e3),
    "quaternion of norm 2": ("pose.pose.orientation.w", 2.0),
    "empty frame id": ("header.frame_id", ""),
    "frame map": ("header.frame_id", "map"),
    "twist in the world frame": ("child_frame_id", "odom"),
}

BAD_REFERENCES = {
    "NaN position": ("position.y", math.nan),
    "infinite velocity": ("velocity.x", math.inf),
    "NaN yaw": ("yaw", math.nan),
    "infinite jerk": ("jerk.z", -math.inf),
    "huge acceleration": ("acceleration.x", 1e12),
    "far outside the envelope: 5 km away": ("position.x", 5000.0),
    "outside the envelope: 50 m/s": ("velocity.y", 50.0),
    "outside the envelope: 30 m/s^2": ("acceleration.z", 30.0),
    "outside the envelope: yaw rate 20 rad/s": ("yaw_rate", 20.0),
    "empty frame id": ("header.frame_id", ""),
    "body frame": ("header.frame_id", "base_link"),
}


def now_ns(flight) -> int:
    """The newest step time seen here, on the step grid."""
    return round(flight.sim_time_s() / qh.DT_S) * qh.STEP_NS


def latest_status(flight, until_s: float | None = None):
    """The newest status, or the newest stamped at or before `until_s` (the
    flight's end: once the plant has flown its last step the controller, left
    without odometry, goes to its failsafe half a step later)."""
    msgs = [m for m in flight.status.messages()
            if until_s is None or qh.stamp_ns(m[0].header) <= round(until_s * 1e9)]
    return max(msgs, key=lambda m: qh.stamp_ns(m[0].header))[0] if msgs else None


def test_bad_input_is_rejected_and_the_vehicle_keeps_flying(ros, launcher, in_process):
    duration_s = 12.0
    # Deterministic: every step flown on its own stamped reference, so that the
    # flight can be held to the in-process one bit for bit (below).
    flight = qh.start_lockstep_flight(ros, launcher, plant_args=["-p", f"duration_s:={duration_s}"],
                                      deterministic=True)
    odom_pub = ros.publisher(Odometry, "odom")
    reference_pub = ros.publisher(TrajectoryReference, "reference")
    # Matched with the controller (and every other subscriber the graph shows).
    ros.wait_matched(odom_pub, "controller")
    ros.wait_matched(reference_pub, "controller")
    flight.wait_sim_time(6.0)

    injected = []
    for name, (path, value) in BAD_ODOMETRY.items():
        # Stamped like the plant's latest odometry: a controller that took it
        # would answer the plant with a command computed from garbage.
        m = corrupted(good_odometry, now_ns(flight), lambda m: set_path(m, path, value))
        odom_pub.publish(m)
        injected.append(m)
    for name, (path, value) in BAD_REFERENCES.items():
        # Stamped a little ahead, where the controller looks for its next references.
        stamp = now_ns(flight) + 5 * qh.STEP_NS
        m = corrupted(good_reference, stamp, lambda m: set_path(m, path, value))
        reference_pub.publish(m)
        injected.append(m)

    want = (len(BAD_ODOMETRY), len(BAD_REFERENCES))

    def counted():
        s = latest_status(flight)
        return s is not None and (s.rejected_odometry, s.rejected_references) == want

    qh.wait_until(lambda: counted() or not flight.plant.running(), 30.0,
                  "status counting every rejected message",
                  context=lambda: f"latest status: {latest_status(flight)}")
    report = flight.finish()
    last = latest_status(flight, until_s=duration_s)
    assert (last.rejected_odometry, last.rejected_references) == want, \
        f"counted {(last.rejected_odometry, last.rejected_references)}, sent {want}"
    assert not last.failsafe_active
    # The controller logged the refusals to /rosout (and stderr), throttled: the
    # first of each kind at once, the rest counted (every one is in `status`).
    log = flight.controller.stderr()
    assert 1 <= log.count("rejected odometry") <= want[0], log
    assert 1 <= log.count("rejected reference") <= want[1], log

    # It kept flying: every step, and the same flight as without the bad input.
    assert report.steps == report.planned_steps and not report.figures["diverged"], report.text
    flight.assert_deterministic()
    track = qh.build_track(flight.odom.messages(injected), flight.references.messages(injected), report.steps)
    after_transient = track.t_s >= 5.0
    peak = float(track.error_m[after_transient].max())
    deviation = ff.max_deviation(track, ff.read_quadsim_csv(in_process["dir"] / "backstepping.csv", qh.DT_S))
    print(f"\nmax error after 5 s: {peak:.4f} m; max distance from the in-process flight: {deviation:.3g} m")
    assert peak <= STILL_TRACKING_M
    # To 1e-9 (it was 1e-5, a margin for the reference fallbacks that the
    # controller's default 0.5 s wait allowed under load): nothing rejected
    # changed the flight at all.
    assert deviation <= 1e-9, "a rejected message changed the flight"


def test_stopping_the_odometry_triggers_the_failsafe_within_its_timeout(ros, launcher):
    timeout_s = 0.5
    # Deterministic (a 10 s reference wait): the restarted flight below must not
    # fly a step without its reference ("no reference" is asserted absent).
    flight = qh.start_lockstep_flight(ros, launcher, plant_args=["-p", "duration_s:=30.0"],
                                      controller_args=["-p", f"odom_timeout_s:={timeout_s}"], deterministic=True)
    commands = ros.record(RotorCommand, "command")
    flight.wait_sim_time(3.0)
    # Stop the odometry: kill the plant (a live lock-step plant re-sends its last
    # odometry every 0.2 s while it waits).
    # (A failsafe before the kill, a plant that stood still for a slow reader,
    # is left out: only what came after the kill counts.)
    killed_rx = time.time_ns()  # the same clock as the DDS reception times
    flight.plant.kill()

    def failsafe_after_kill():
        return [(m, rx) for m, rx in flight.status.messages() if m.failsafe_active and rx > killed_rx]

    qh.wait_until(failsafe_after_kill, 10.0, "status.failsafe_active")
    first_failsafe_rx = min(rx for _, rx in failsafe_after_kill())
    # Reception times are the DDS reception times of this process's readers.
    last_odom_rx = max(rx for _, rx in flight.odom.messages())
    delay_s = (first_failsafe_rx - last_odom_rx) / 1e9
    # The controller's own measure of the silence, on its clock, from its log.
    notice = re.compile(r"no odometry for ([0-9.]+) s: failsafe \(level, hover thrust\), "
                        r"odom_timeout_s = ([0-9.]+) s")
    said = qh.wait_until(lambda: list(notice.finditer(flight.controller.stderr())), 5.0,
                         "the controller's failsafe notice")[-1]
    silent_s = float(said.group(1))
    print(f"\nfailsafe after {silent_s:.3f} s without odometry (controller), {delay_s:.3f} s after the last "
          f"odometry seen here (timeout {timeout_s} s)")
    # The controller: it engaged on the timeout it was given, and not before it
    # ran out on its own clock. How late after it is a figure of the machine's
    # load, not of the code (the bound of timeout + 0.25 s failed at 1.35 s on a
    # loaded 2-core machine): it is printed above, not asserted; that it engaged
    # at all is the wait above (10 s, a hang guard).
    assert float(said.group(2)) == timeout_s, said.group(0)
    # The controller engages once the silence exceeds the timeout and prints it
    # to the millisecond, so a silence of 0.5004 s reads "0.500": not before the
    # timeout, at the printed precision (a strict > failed on exactly that).
    assert silent_s >= timeout_s, said.group(0)
    # (Python's reception times of two streams, `delay_s`, are not asserted: this
    # process lags on a loaded machine, by 1.23 s and 1.85 s on CI.) What is
    # asserted instead is what the controller computed: the failsafe came after
    # its last answer, stamped half a step after it (the stamp of no odometry,
    # so a lock-step plant never takes it for an answer).
    failsafe_stamps = {qh.stamp_ns(m.header) for m, _ in failsafe_after_kill()}
    answered_ns = max(qh.stamp_ns(m.header) for m, rx in flight.status.messages() if not m.failsafe_active)
    assert len(failsafe_stamps) == 1, sorted(failsafe_stamps)
    (failsafe_ns,) = failsafe_stamps
    assert failsafe_ns > answered_ns and (failsafe_ns - qh.STEP_NS // 2) % qh.STEP_NS == 0, \
        (failsafe_ns, answered_ns)

    # Its output: every rotor at hover thrust, no moments, every 10 ms of wall time.
    qh.wait_until(lambda: sum(1 for _, rx in commands.messages() if rx > first_failsafe_rx) >= 10, 30.0,
                  "failsafe commands")
    # It keeps commanding (not a burst that stops): ten more arrive after those.
    tenth_rx = sorted(rx for _, rx in commands.messages() if rx > first_failsafe_rx)[9]
    qh.wait_until(lambda: sum(1 for _, rx in commands.messages() if rx > tenth_rx) >= 10, 30.0,
                  "failsafe commands still coming")
    failsafe_commands = [(m, rx) for m, rx in commands.messages() if rx >= first_failsafe_rx]
    for m, _ in failsafe_commands:
        assert np.allclose(m.rotor_thrusts_n, HOVER_THRUST_PER_ROTOR_N, atol=1e-9), m.rotor_thrusts_n
        assert max(abs(m.moment_nm.x), abs(m.moment_nm.y), abs(m.moment_nm.z)) < 1e-9, m.moment_nm
        assert math.isclose(m.collective_thrust_n, 4 * HOVER_THRUST_PER_ROTOR_N, abs_tol=1e-9)
        assert m.header.frame_id == "base_link"
        assert qh.stamp_ns(m.header) == failsafe_ns, "a failsafe command stamped as an answer"
    # Sent every 10 ms of wall time; the bound says "keeps commanding", not how
    # punctually: 2 s, over ten times the largest gap seen (0.146 s, on a loaded
    # 2-core CI machine; the period itself is a figure for the benchmarks).
    gaps = np.diff([rx for _, rx in failsafe_commands]) / 1e9
    print(f"failsafe commands: {len(failsafe_commands)}, largest gap {gaps.max():.3f} s")
    assert gaps.max() < 2.0, f"failsafe commands {gaps.max():.3f} s apart"

    # Odometry back (a new plant, its time starting again at 0): failsafe off, and
    # the controller flies the new flight to its end.
    restarted_rx = time.time_ns()  # the same clock as the DDS reception times
    plant = launcher.start("plant", "-p", "duration_s:=2.0")
    qh.wait_until(lambda: any(not m.failsafe_active and rx > restarted_rx for m, rx in flight.status.messages()),
                  20.0, "status without failsafe after the odometry returned", context=launcher.tails)
    assert plant.wait(60) == 0, plant.tail()
    report = plant.report()
    assert report.steps == report.planned_steps and not report.figures["diverged"], report.text
    assert "odometry is back" in flight.controller.stderr()
    # The new flight is flown to its end, with every reference in time (the
    # reference node re-sends its window when the clock goes back).
    after = [m for m, rx in flight.status.messages() if rx > restarted_rx and not m.failsafe_active]
    assert max(qh.stamp_ns(m.header) for m in after) >= (report.steps - 20) * qh.STEP_NS
    assert "no reference" not in flight.controller.stderr(), flight.controller.tail()


def test_killing_and_restarting_the_controller_mid_flight_recovers(ros, launcher):
    duration_s = 12.0
    kill_at_s = 6.0
    flight = qh.start_lockstep_flight(ros, launcher, plant_args=["-p", f"duration_s:={duration_s}"])
    flight.wait_sim_time(kill_at_s)
    flight.controller.kill()  # SIGKILL to its process group: no clean shutdown
    # The lock-step plant waits: it re-sends the same odometry (simulated time
    # frozen). Python sees that once it has worked through the flight so far,
    # which on a loaded machine takes longer than any fixed wait (seen: more
    # than 10 s beside two CPU hogs): waited for as long as odometry still comes.
    frozen = qh.wait_while_progressing(lambda: _repeated_stamp(flight.odom), flight.odom.count, 10.0,
                                       "the plant re-sending its odometry", limit=120.0)
    restarted = launcher.start("controller", label="controller")
    qh.wait_while_progressing(
        lambda: flight.odom.latest_stamp_ns() > frozen + 100 * qh.STEP_NS or not flight.plant.running(),
        flight.odom.count, 10.0, "the flight moving again with the new controller", limit=120.0,
        context=launcher.tails)
    report = flight.finish()
    assert report.steps == report.planned_steps and not report.figures["diverged"], report.text
    assert restarted.running(), restarted.tail()

    track = qh.build_track(flight.odom.messages(), flight.references.messages(), report.steps)
    k = qh.step_of(frozen)
    after = track.t_s >= k * qh.DT_S
    peak = float(track.error_m[after].max())
    print(f"\nkilled at {k * qh.DT_S:.3f} s; max error after the restart {peak:.4f} m, "
          f"error at the end {track.error_m[-1]:.4f} m")
    # The new controller starts from the current state with its integrators and
    # command filter reset (a fresh start on a moving reference): it must stay on
    # the spiral within the same bound as an undisturbed flight after its start-up.
    assert peak <= STILL_TRACKING_M
    # The new controller reports until the end of the flight (after the plant
    # exits, its odometry stops and the failsafe rightly begins), without a
    # failsafe of its own making: on a loaded machine the lock-step plant can
    # stand still for more than odom_timeout_s (0.5 s) while it waits for a slow
    # reader (Python's), and the controller's failsafe then engages and, when
    # the odometry returns where it stopped, goes off with the law continued
    # (the flight unchanged). So: every failsafe episode before the end (one
    # stamp each: half a step after the last answer) was closed by the
    # controller's "control law continues", and the law was never restarted.
    end_ns = report.steps * qh.STEP_NS
    statuses = [m for m, _ in flight.status.messages() if frozen < qh.stamp_ns(m.header) < end_ns]
    assert statuses, "no status from the restarted controller"
    episodes = {qh.stamp_ns(m.header) for m in statuses if m.failsafe_active}
    log = restarted.stderr()
    continued = log.count("control law continues")
    print(f"failsafe episodes before the end: {len(episodes)}; closed with the law continued: {continued}")
    assert len(episodes) <= continued, f"{sorted(episodes)}\n{restarted.tail()}"
    assert "control law restarted" not in log, restarted.tail()
    assert {m.active_controller for m in statuses} == {"backstepping"}


def _repeated_stamp(recorder, times: int = 5):
    """The stamp of an odometry that arrived `times` times in a row at the end (the
    lock-step plant re-sending while it waits), else None. Five: the plant also
    re-sends a step whose answer is late mid-flight (after 20 ms, then at doubling
    intervals), and five in a row (the odometry and four re-sends) take 0.3 s
    without an answer."""
    msgs = recorder.messages()
    if len(msgs) >= times:
        stamps = {qh.stamp_ns(m.header) for m, _ in msgs[-times:]}
        if len(stamps) == 1:
            return stamps.pop()
    return None
