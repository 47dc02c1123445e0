"""Real-time flights across a link with delay and loss (issue 14): the plant in
one network namespace, controller and reference node in another, joined by the
user-space relay of link_relay.py (the kernel here has no netem).

- commands that answer odometry older than `max_command_age_s` (0.02 s) are not
  flown: across a 30 ms round trip the plant holds the vehicle itself and counts
  every such step, where at da12f31 a 50 ms round trip flipped it within 0.55 s;
- an 8 ms round trip is inside that margin: the reference is flown as without
  the delay;
- a start-up with 10 % loss each way: the plant holds until commands arrive
  steadily, then hands over; at da12f31 3 % and 10 % each lost the vehicle once
  in three runs, in the first 1.1 s;
- the link carries as many frames with the delay as without: our rustdds patch
  stops the HEARTBEAT/ACKNACK exchange that a round trip longer than the sample
  interval set off (8 times the frames within 6 s, and growing).

Needs root for the namespaces (the CI machines and the harness container run as
root); elsewhere the tests are skipped and say why.
"""


import pytest

import link_relay
import quadharness as qh

FLIGHT_S = 12.0
STEPS = int(round(FLIGHT_S / qh.DT_S))
#: The plant's default `max_command_age_s`.
MAX_COMMAND_AGE_S = 0.02
#: Frames per second of flight the link may carry (measured 2026-12-20: about
#: 4,800/s with or without a 5 ms delay once the exchange is gone, 48,000/s and
#: growing with it).
FRAMES_PER_FLIGHT_S_LIMIT = 12_000

AVAILABLE, WHY_NOT = link_relay.available()
pytestmark = pytest.mark.skipif(not AVAILABLE, reason=f"no relayed link here: {WHY_NOT}")


def fly_across(launcher, link: link_relay.Link, *plant_args: str) -> qh.PlantReport:
    """A real-time flight of FLIGHT_S with the plant on side A and the
    controller and the reference node on side B; the plant's report."""
    launcher.start("reference", netns=link.side_b)
    launcher.start("controller", netns=link.side_b)
    plant = launcher.start("plant", "-p", "timing_mode:=realtime", "-p", f"duration_s:={FLIGHT_S}",
                           *plant_args, netns=link.side_a)
    status = plant.wait(FLIGHT_S + 60)
    assert status == 0, f"plant exit status {status}\n{plant.tail()}"
    report = plant.report()
    print(f"\n{link.counts()}\n{report.text}")
    assert report.steps == STEPS, report.text
    return report


def test_commands_older_than_max_command_age_are_not_flown_the_plant_holds_the_vehicle(launcher):
    with link_relay.Link(delay_s=0.015) as link:  # a 30 ms round trip
        report = fly_across(launcher, link)
    # Held by the plant, not flown on the controller's commands, nearly throughout,
    failsafe = report["failsafe_steps"]
    assert failsafe >= 0.9 * STEPS, f"only {failsafe} of {STEPS} steps held by the plant"
    # and mostly because the commands came too old. Not all of them: on a loaded
    # machine the controller, too, can go 0.5 s without odometry; its own failsafe
    # commands answer no odometry, and the steps the plant holds meanwhile are not
    # counted as stale (CI 2026-12-21, the plant at 655 steps/s, the controller's
    # failsafe on: 11,966 steps held, 10,012 of them on stale commands).
    stale = report["stale_command_steps"]
    assert stale >= 0.5 * STEPS, f"only {stale} of {STEPS} steps held on stale commands"
    figures = report.figures
    assert figures["diverged"] is False
    # Held, not flown on old commands: level and where it started.
    assert figures["max_tilt_rad"] < 0.05, figures


def test_a_round_trip_inside_the_margin_flies_the_reference(launcher):
    # An 8 ms round trip: 12 ms short of max_command_age_s, room for the
    # scheduling spikes of a 2-core machine running five processes (plant,
    # controller, reference node, relay, pytest). With a build running beside
    # it, a 10 ms round trip once had a p99 of 66 ms and 317 stale steps.
    with link_relay.Link(delay_s=0.004) as link:
        report = fly_across(launcher, link)
        frames = link.forwarded
    stale = report["stale_command_steps"]
    assert stale <= 0.03 * STEPS, f"{stale} stale-command steps inside the margin"
    figures = report.figures
    # In-process, backstepping's RMSE before the wind is 0.0111 m; measured
    # here 0.0111 m with a 10 ms round trip and without the delay, and with two
    # CPU hogs beside the harness (2026-12-24, six runs) 0.0111 to 0.0222 m
    # with 0 to 7 stale steps. At a load of 20 (three builds beside it) 0.10 m
    # was seen: this bound holds for the load CI states (docs/ci.md), not more.
    assert figures["rmse_m"] < 0.05, figures
    assert frames <= FRAMES_PER_FLIGHT_S_LIMIT * FLIGHT_S, \
        f"{frames} frames for {FLIGHT_S} s of flight: a HEARTBEAT/ACKNACK storm"


def test_a_start_under_ten_percent_loss_is_held_then_flown(launcher):
    with link_relay.Link(loss=0.10, seed=7) as link:
        report = fly_across(launcher, link)
        dropped = link.dropped
    assert dropped > 0
    figures = report.figures
    assert figures["diverged"] is False, figures
    # Upright throughout: the laws limit the tilt they ask for to 0.6 rad, and a
    # lost vehicle passes 90 degrees. (Seen on CI: 0.578 rad, after a stall of
    # 1.1 s in the repair of the command stream, the plant holding meanwhile.)
    assert figures["max_tilt_rad"] < 0.8, figures
    # Flown by the controller for most of the flight, not held throughout.
    failsafe = report["failsafe_steps"]
    assert failsafe <= 0.5 * STEPS, f"{failsafe} of {STEPS} steps on the plant's own hold"
    # Measured 2026-12-20: RMSE 0.08 to 0.20 m (0.011 m without loss; with two
    # CPU hogs beside it, 2026-12-24, six runs: 0.14 to 0.24 m): each lost
    # command stalls the reliable, ordered command stream until it is repaired,
    # the plant holds the vehicle in episodes of about 0.15 s (docs/nodes.md).
    assert figures["rmse_m"] < 0.5, figures
