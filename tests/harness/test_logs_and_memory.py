"""What the nodes write to /rosout, and what a flood of bad input costs them
(issue 13, items 5 and 6):

- each /rosout record names the node as rclcpp would (`uav9.controller` for
  /uav9/controller: two vehicles' logs stay apart) and the place in our source
  that said it (file, function, line), not the logging wrapper's;
- a flood of bad messages is logged throttled per cause (the first at once,
  then a count every period), and the controller's memory stays flat: 100,000
  bad messages, oversized ones among them, leave its resident set within 5 MB
  of what it was before the flood.
"""

import math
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
#: The warm-up before the baseline (see the test).
WARM_UP_MESSAGES = 20_000
WARM_UP_OVERSIZED = 6
#: How long after the flood the resident set is read: rustdds keeps an
#: incomplete reassembly of a fragmented sample (a 1 MB frame id whose fragments
#: a loaded socket dropped, and that the rclpy keep-last-10 writer no longer
#: has to repair) for FRAGMENT_ASSEMBLY_TIMEOUT (10 s, src/rtps/reader.rs of
#: patches/rustdds-0.15.1), and collects it at the next sample after a 2 s GC
#: interval: bounded, not growth, so the flood's last one has expired by then.
SETTLE_AFTER_FLOOD_S = 13.0
#: quad_node_core::NOTICE_PERIOD.
NOTICE_PERIOD_S = 5.0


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
    # A warm-up flood first: the readers' histories fill once (the controller's
    # `reference` reader keeps its last 2,000 samples, as its QoS asks) and the
    # allocator takes its working set; that one-time growth is not the growth
    # with the flood's length that is measured after it.
    flood(odom_pub, reference_pub, WARM_UP_MESSAGES, WARM_UP_OVERSIZED)
    time.sleep(2.0)
    before_kb = vm_rss_kb(controller.pid)
    flood_start = time.monotonic()
    flood(odom_pub, reference_pub, FLOOD_MESSAGES, OVERSIZED_MESSAGES)
    flood_s = time.monotonic() - flood_start
    # Let the controller drain its queues and rustdds expire what it holds for
    # a while (SETTLE_AFTER_FLOOD_S), then one more of each kind after a whole
    # notice period, so its log line carries the count so far.
    time.sleep(max(NOTICE_PERIOD_S + 1.0, SETTLE_AFTER_FLOOD_S))
    logged = (counted("odometry"), counted("reference"))
    odom_pub.publish(bad_odometry())
    reference_pub.publish(bad_reference())
    qh.wait_until(lambda: counted("odometry") > logged[0] and counted("reference") > logged[1], 30.0,
                  "a log line with the count of each kind after the flood",
                  context=lambda: [r.msg[:120] for r in records()[-6:]])
    after_kb = vm_rss_kb(controller.pid)
    received = counted("odometry") + counted("reference") - WARM_UP_MESSAGES
    lines = [r for r in records() if r.name == "controller" and r.msg.startswith("rejected")]
    print(f"\nflood of {FLOOD_MESSAGES} in {flood_s:.1f} s; refusals counted by the controller: {received}; "
          f"VmRSS {before_kb} kB before, {after_kb} kB after ({after_kb - before_kb:+d} kB); "
          f"{len(lines)} refusal lines on /rosout")

    # Most of the flood reached the controller (a keep-last writer may drop
    # some when the reader lags): it was tested, not skipped.
    assert received >= FLOOD_MESSAGES // 2, f"only {received} of {FLOOD_MESSAGES} refusals counted"
    assert controller.running(), controller.tail()
    assert after_kb - before_kb <= RSS_GROWTH_LIMIT_KB, \
        f"VmRSS grew by {after_kb - before_kb} kB over the flood (limit {RSS_GROWTH_LIMIT_KB} kB)"
    # Throttled: per cause, the first, then at most one per period.
    elapsed_s = time.monotonic() - test_start
    per_cause_limit = 2 + int(elapsed_s / NOTICE_PERIOD_S)
    for kind in ("odometry", "reference"):
        n = sum(1 for r in lines if r.msg.startswith(f"rejected {kind}"))
        assert 1 <= n <= per_cause_limit, f"{n} lines of rejected {kind} (limit {per_cause_limit})"
    assert all(len(r.msg) < 1_000 for r in records()), "an unbounded log line"
