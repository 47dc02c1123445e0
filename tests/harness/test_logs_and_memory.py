"""What the nodes write to /rosout, and what a flood of bad input costs them
(issue 13, items 5 and 6):

- each /rosout record names the node as rclcpp would (`uav9.controller` for
  /uav9/controller: two vehicles' logs stay apart) and the place in our source
  that said it (file, function, line), not the logging wrapper's;
- a flood of bad messages is logged throttled per cause (the first at once,
  then a count every period), and the controller's memory stays flat: after a
  warm-up flood, a further flood of 100,000 bad messages, oversized ones among
  them, identical to it, leaves its resident set within 5 MB of what the one
  before left (a leak grows with every flood; a high-water mark does not).
"""

import math
import os
import re
import threading
import time

from rcl_interfaces.msg import Log
from nav_msgs.msg import Odometry
from quadrotor_msgs.msg import TrajectoryReference
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

import quadharness as qh

#: The flood of the issue's target, and its allowed growth of the resident set.
FLOOD_MESSAGES = 100_000
RSS_GROWTH_LIMIT_KB = 5 * 1024
#: Bad messages with a 1 MB frame id, among the flood (the issue's finding had 35).
OVERSIZED_MESSAGES = 35
OVERSIZED_FRAME_BYTES = 1_000_000
#: Identical floods in a row: a warm-up, then the two whose resident sets are
#: compared (see the test).
FLOODS = 3
#: How long after the flood the resident set is read: rustdds keeps an
#: incomplete reassembly of a fragmented sample (a 1 MB frame id whose fragments
#: a loaded socket dropped, and that the rclpy keep-last-10 writer no longer
#: has to repair) for FRAGMENT_ASSEMBLY_TIMEOUT (10 s, src/rtps/reader.rs of
#: patches/rustdds-0.15.1), and collects it at the next sample after a 2 s GC
#: interval: bounded, not growth, so the flood's last one has expired by then.
SETTLE_AFTER_FLOOD_S = 13.0
#: quad_node_core::NOTICE_PERIOD.
NOTICE_PERIOD_S = 5.0
#: The controller has worked through a flood when, over IDLE_WINDOW_S of wall
#: time, it used less than IDLE_CPU_FRACTION of a core (idle, it only ticks
#: every 10 ms; working through a backlog, it takes all the CPU it is given,
#: about 2/3 of a core beside two CPU hogs on 2 cores), twice in a row.
IDLE_WINDOW_S = 1.0
IDLE_CPU_FRACTION = 0.2


def rosout_recorder(ros):
    """Every /rosout record (reliable, volatile: matches any reliable writer)."""
    records = []
    lock = threading.Lock()

    def keep(msg):
        with lock:
            records.append(msg)

    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10_000,
                     reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
    ros.node.create_subscription(Log, "/rosout", keep, qos)

    def snapshot():
        with lock:
            return list(records)

    return snapshot


def vm_rss_kb(pid: int) -> int:
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    raise AssertionError(f"no VmRSS for pid {pid}")


def cpu_seconds(pid: int) -> float:
    """User plus system CPU time of the process (all its threads), s."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")  # utime, stime


def wait_until_idle(pid: int, limit: float = 120.0) -> float:
    """Waits until the process has stopped working (see IDLE_CPU_FRACTION); returns
    how long that took. A progress wait, not a sleep: it ends when the backlog is
    gone, however long the loaded machine takes over it, and fails after `limit`."""
    start = time.monotonic()
    quiet = 0
    last = cpu_seconds(pid)
    while quiet < 2:
        if time.monotonic() - start > limit:
            raise qh.WaitTimeout(f"the controller was still busy after {limit:.0f} s")
        time.sleep(IDLE_WINDOW_S)
        now = cpu_seconds(pid)
        quiet = quiet + 1 if now - last < IDLE_CPU_FRACTION * IDLE_WINDOW_S else 0
        last = now
    return time.monotonic() - start


def source_line(file: str, line: int) -> str:
    return (qh.REPO / file).read_text().splitlines()[line - 1]


def bad_odometry(frame_id: str = "odom") -> Odometry:
    m = Odometry()
    m.header.frame_id = frame_id
    m.child_frame_id = "base_link"
    m.pose.pose.position.x = math.nan
    m.pose.pose.orientation.w = 1.0
    return m


def bad_reference(frame_id: str = "odom") -> TrajectoryReference:
    m = TrajectoryReference()
    m.header.frame_id = frame_id
    m.position.y = math.nan
    return m


def flood(odom_pub, reference_pub, messages: int, oversized: int):
    """`messages` bad messages, half odometry, half references, each one a
    refusal; `oversized` of them, spread through, with a 1 MB frame id, odometry and
    references in turn (so that a warm-up goes through both readers' paths)."""
    oversized_every = messages // oversized if oversized else messages + 1
    huge = "x" * OVERSIZED_FRAME_BYTES
    small_odometry, small_reference = bad_odometry(), bad_reference()
    big_odometry, big_reference = bad_odometry(huge), bad_reference(huge)
    bigs_sent = 0
    for k in range(messages):
        if k % oversized_every == oversized_every // 2:
            if bigs_sent % 2:
                odom_pub.publish(big_odometry)
            else:
                reference_pub.publish(big_reference)
            bigs_sent += 1
        elif k % 2:
            odom_pub.publish(small_odometry)
        else:
            reference_pub.publish(small_reference)


def test_rosout_names_the_namespaced_node_and_the_site_that_logged(ros, launcher):
    records = rosout_recorder(ros)
    launcher.start("controller", "-r", "__ns:=/uav9")
    launcher.start("reference", "-r", "__ns:=/uav9", "-p", "lookahead_steps:=10")
    ros.wait_for_nodes(["controller", "reference"], namespace="/uav9")
    odom_pub = ros.publisher(Odometry, "/uav9/odom")
    ros.wait_matched(odom_pub, "controller")
    # Sent until the controller has logged a refusal (the first is logged at once).
    qh.wait_until(lambda: odom_pub.publish(bad_odometry()) or any(
        "rejected odometry" in r.msg for r in records()), 30.0, "a logged refusal",
        context=lambda: [(r.name, r.msg[:80]) for r in records()])

    by_name = {}
    for r in records():
        by_name.setdefault(r.name, []).append(r)
    assert "uav9.controller" in by_name and "uav9.reference" in by_name, sorted(by_name)
    assert not {"controller", "reference"} & set(by_name), "a record without the namespace"

    # The refusal: said by the controller core's odometry handler, where it stands.
    refusal = next(r for r in by_name["uav9.controller"] if "rejected odometry" in r.msg)
    assert refusal.level == Log.WARN
    assert refusal.function == "quad_node_core::controller::ControllerCore::on_odometry", refusal.function
    assert refusal.file.endswith("crates/quad-node-core/src/controller.rs"), refusal.file
    assert "notice!(" in source_line(refusal.file, refusal.line), (refusal.file, refusal.line)

    # A record of the binary itself (the reference node's start-up line).
    for r in by_name["uav9.reference"] + by_name["uav9.controller"]:
        assert r.function and r.function != "<unknown_func>", (r.name, r.msg, r.function)
        assert not r.file.endswith("ros2-edge/src/lib.rs"), f"the wrapper's location: {r.file}:{r.line}"
        text = source_line(r.file, r.line)
        assert "log!(" in text or "notice!(" in text, f"{r.file}:{r.line} is `{text.strip()}`"


def test_a_flood_of_bad_input_is_logged_throttled_and_leaves_memory_flat(ros, launcher):
    records = rosout_recorder(ros)
    controller = launcher.start("controller")
    ros.wait_for_nodes(["controller"])
    odom_pub = ros.publisher(Odometry, "odom")
    reference_pub = ros.publisher(TrajectoryReference, "reference")
    ros.wait_matched(odom_pub, "controller")
    ros.wait_matched(reference_pub, "controller")
    test_start = time.monotonic()

    def counted(kind: str) -> int:
        """The controller's count of refusals of `kind`, from its newest log line."""
        numbers = [int(m.group(1)) for r in records()
                   for m in [re.match(rf"rejected {kind} #(\d+)", r.msg)] if m]
        return max(numbers, default=0)

    # A first refusal of each kind.
    qh.wait_until(lambda: odom_pub.publish(bad_odometry()) or reference_pub.publish(bad_reference())
                  or (counted("odometry") and counted("reference")), 30.0, "the first refusals")

    def flood_and_settle():
        """One flood; then, once the controller has worked through it and rustdds
        has expired what it holds for a while, its resident set and its count of
        refusals (from a log line written after all of it)."""
        start = time.monotonic()
        flood(odom_pub, reference_pub, FLOOD_MESSAGES, OVERSIZED_MESSAGES)
        flood_s = time.monotonic() - start
        busy_s = wait_until_idle(controller.pid)
        # rustdds keeps an incomplete reassembly for FRAGMENT_ASSEMBLY_TIMEOUT and
        # collects it at its next GC (SETTLE_AFTER_FLOOD_S says why): a timer of
        # rustdds's, waited out the same way after every flood. It is also longer
        # than a notice period, so the next refusal of each kind is logged at once.
        time.sleep(max(NOTICE_PERIOD_S + 1.0, SETTLE_AFTER_FLOOD_S))
        logged = (counted("odometry"), counted("reference"))
        odom_pub.publish(bad_odometry())
        reference_pub.publish(bad_reference())
        qh.wait_until(lambda: counted("odometry") > logged[0] and counted("reference") > logged[1], 30.0,
                      "a log line with the count of each kind after the flood",
                      context=lambda: [r.msg[:120] for r in records()[-6:]])
        return vm_rss_kb(controller.pid), counted("odometry") + counted("reference"), flood_s, busy_s

    # Identical floods: the first is a warm-up (the readers' histories fill once,
    # the controller's `reference` reader keeps its last 2,000 samples as its QoS
    # asks, and the allocator takes its working set: a high-water mark that
    # depends on how far the reader fell behind, so on the machine's load; a
    # 20,000-message warm-up left +5.9 MB for the 100,000 after it on a loaded
    # machine). The measured growth is between the floods after it: a leak grows
    # with each flood, a high-water mark reached by an identical flood does not.
    rss_kb, total, flood_s, busy_s = [], [], [], []
    for _ in range(FLOODS):
        rss, count, took, busy = flood_and_settle()
        rss_kb.append(rss)
        total.append(count)
        flood_s.append(took)
        busy_s.append(busy)
        assert controller.running(), controller.tail()
    # Refusals counted per flood (less the one of each kind sent after it).
    received = [b - a - 2 for a, b in zip(total, total[1:])]
    growth_kb = [b - a for a, b in zip(rss_kb, rss_kb[1:])]
    lines = [r for r in records() if r.name == "controller" and r.msg.startswith("rejected")]
    print(f"\n{FLOODS} floods of {FLOOD_MESSAGES} in {[round(t, 1) for t in flood_s]} s, worked through "
          f"{[round(t, 1) for t in busy_s]} s later; refusals counted after the warm-up: {received}; "
          f"VmRSS after each {rss_kb} kB (growth {growth_kb} kB); {len(lines)} refusal lines on /rosout")

    # Most of each measured flood reached the controller (its keep-last readers
    # drop the oldest when it lags): it was tested, not skipped.
    assert all(n >= FLOOD_MESSAGES // 2 for n in received), f"refusals counted per flood: {received}"
    # No growth with the flood: the last flood left the resident set within the
    # limit of what the identical flood before it left.
    assert growth_kb[-1] <= RSS_GROWTH_LIMIT_KB, \
        f"VmRSS grew by {growth_kb[-1]} kB over a flood identical to the one before (limit " \
        f"{RSS_GROWTH_LIMIT_KB} kB; after each flood: {rss_kb} kB)"
    # Throttled: per cause, the first, then at most one per period.
    elapsed_s = time.monotonic() - test_start
    per_cause_limit = 2 + int(elapsed_s / NOTICE_PERIOD_S)
    for kind in ("odometry", "reference"):
        n = sum(1 for r in lines if r.msg.startswith(f"rejected {kind}"))
        assert 1 <= n <= per_cause_limit, f"{n} lines of rejected {kind} (limit {per_cause_limit})"
    assert all(len(r.msg) < 1_000 for r in records()), "an unbounded log line"
