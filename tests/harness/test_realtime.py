"""Real-time mode is paced by the wall clock: every period of the plant's 1 kHz
clock that passed during the flight was either flown as a step or counted as
missed, and no more periods passed than wall time allows. Checked on the plant's
own accounting, not on when the messages arrived here: with the default
`overrun_policy` (stretch) a loaded machine makes the loop miss periods by
design (simulated time then falls behind wall time), and this process's
reception times lag on a loaded 2-core machine. How fast and how regular the
loop is (the sim/wall rate, printed here) belongs to the benchmarks."""

import numpy as np

import quadharness as qh
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock

DURATION_S = 6.0


def test_realtime_mode_runs_simulated_time_at_wall_rate(ros, launcher):
    odom = ros.record(Odometry, "odom")
    clock = ros.record(Clock, "/clock")
    status = ros.record(qh.ControllerStatus, "status")
    launcher.start("reference")
    launcher.start("controller")
    # The real-time plant does not wait for anyone: have the controller and the
    # reference node in the graph, subscribed, before it starts.
    ros.wait_for_endpoints("controller", "/", {"sub": {"/odom": "nav_msgs/msg/Odometry"}})
    ros.wait_for_endpoints("reference", "/", {"sub": {"/clock": "rosgraph_msgs/msg/Clock"}})
    plant = launcher.start("plant", "-p", "timing_mode:=realtime", "-p", f"duration_s:={DURATION_S}")
    assert plant.wait(DURATION_S + 30) == 0, plant.tail()
    report = plant.report()
    assert report.steps == report.planned_steps, report.text
    qh.wait_while_progressing(lambda: odom.latest_stamp_ns() >= report.steps * qh.STEP_NS, odom.count, 10.0,
                              "the last odometry")

    msgs = odom.messages()
    stamps = np.array([qh.stamp_ns(m.header) for m, _ in msgs], dtype=np.int64)
    rx = np.array([r for _, r in msgs], dtype=np.int64)
    # One odometry per step, each stamp one step after the previous one (Python
    # matched the plant some steps after it started: count from the first one seen).
    assert np.all(np.diff(stamps) == qh.STEP_NS), "odometry steps missing or repeated"
    sim_s = (stamps[-1] - stamps[0]) / 1e9
    wall_s = (rx[-1] - rx[0]) / 1e9
    rate = sim_s / wall_s
    windows = []
    for start in np.arange(stamps[0], stamps[-1] - 1e9, 1e9):
        i, j = np.searchsorted(stamps, [start, start + 1e9])
        j = min(j, len(stamps) - 1)
        windows.append((stamps[j] - stamps[i]) / (rx[j] - rx[i]))
    print(f"\n{len(msgs)} odometry messages over {sim_s:.3f} s simulated, {wall_s:.3f} s wall here: rate "
          f"{rate:.4f}; 1 s windows {np.round(windows, 3).tolist()}")
    # The plant's own accounting of its clock's periods.
    late, periods, missed = report["late_periods"], report["periods"], report["missed_periods"]
    print(f"plant: {report.steps} steps, {periods} periods ({missed} missed, {late} late) in "
          f"{report.wall_time_s:.3f} s of wall time")
    # Stretch: one step per take of the clock, the periods passed meanwhile
    # counted as missed: every period is a step or a missed one, none lost.
    assert report.steps + missed == periods, report.text
    # Periods pass only as wall time does: the plant never ran ahead of it
    # (a clock firing early, or a loop not waiting for it, would). The report's
    # wall time is unrounded and starts before the plant's clock does; 1e-9 s is
    # for the product's floating point.
    assert periods * qh.DT_S <= report.wall_time_s + 1e-9, report.text
    # And the odometry carries the steps flown: the last stamp is the last step.
    assert stamps[-1] == report.steps * qh.STEP_NS
    # /clock carries the same time.
    clock_stamps = [qh.stamp_ns(m.clock) for m, _ in clock.messages()]
    assert clock_stamps == sorted(clock_stamps) and clock_stamps[-1] == stamps[-1]

    # The controller flew it (after the plant's own failsafe covered the first
    # steps, until the controller's first command arrived).
    # (Once the plant has exited, its odometry stops and the controller's failsafe
    # rightly begins, stamped with the last step: left out.)
    late = [m for m, _ in status.messages() if 2e9 <= qh.stamp_ns(m.header) < report.steps * qh.STEP_NS]
    assert late and not any(m.failsafe_active for m in late)
    assert {m.active_controller for m in late} == {"backstepping"}
