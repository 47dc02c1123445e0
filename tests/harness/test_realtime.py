"""Real-time mode holds its rate: simulated time (the odometry stamps) against
wall time (when the messages arrived here). A behaviour check with a loose bound;
how fast and how regular the loop is belongs to the benchmarks."""

import numpy as np

import quadharness as qh
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock

DURATION_S = 6.0
#: Simulated seconds per wall second, over the whole run and over each 1 s window.
#: The plant steps on a 1 kHz wall-clock tick that catches up after a late tick, so
#: the rate over seconds is 1; the bounds leave room for a loaded 2-core machine.
RATE_BOUNDS = (0.9, 1.1)
WINDOW_RATE_BOUNDS = (0.7, 1.3)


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
    report = qh.parse_plant_report(plant.stdout())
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
    print(f"\n{len(msgs)} odometry messages over {sim_s:.3f} s simulated, {wall_s:.3f} s wall: rate {rate:.4f}; "
          f"1 s windows {np.round(windows, 3).tolist()}")
    assert RATE_BOUNDS[0] <= rate <= RATE_BOUNDS[1]
    assert all(WINDOW_RATE_BOUNDS[0] <= w <= WINDOW_RATE_BOUNDS[1] for w in windows), windows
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
