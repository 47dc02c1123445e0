"""DDS Security (issue 15), from the side of an ordinary ROS 2 user: an rclpy node
from the PyPI wheels, whose Fast DDS has no security plugins, on the domain of a
secured trio (docs/security.md).

The secured nodes are the same release binaries as every other test's (DDS
Security is compiled in and switched on at run time, as rcl does), each in its own
enclave of a keystore made here by scripts/sros2-keystore.sh (the full
governance: discovery, liveliness and data encrypted, RTPS messages signed, no
unauthenticated participant).

What is checked: the unsecured node sees none of the secured topics' data and
none of their endpoints, and its commands (zero thrust, at every step's stamp,
for the whole flight) change nothing: the secured flight's figures are those of
the in-process flight to 1e-9.
"""
import json
import math
import os
import subprocess
import time
from pathlib import Path

import pytest
from nav_msgs.msg import Odometry
from quadrotor_msgs.msg import ControllerStatus, RotorCommand, TrajectoryReference
from rosgraph_msgs.msg import Clock

import quadharness as qh
from conftest import DomainAllocator

qh_release = DomainAllocator.release

FLIGHT_S = 5.0
CONTROLLER = "integral_backstepping"


@pytest.fixture
def keystore(tmp_path) -> Path:
    path = tmp_path / "keystore"
    # The harness's domains go up to 232; the tool's default (sros2's) ends at 230.
    subprocess.run(["bash", str(qh.REPO / "scripts/sros2-keystore.sh"), "create", str(path),
                    "--domains", "0-232"],
                   check=True, capture_output=True, text=True)
    return path


def security_env(keystore: Path) -> dict[str, str]:
    return {"ROS_SECURITY_ENABLE": "true", "ROS_SECURITY_STRATEGY": "Enforce",
            "ROS_SECURITY_KEYSTORE": str(keystore)}


def in_process_figures(bin_dir: Path, out: Path) -> dict:
    """`quadsim run` of the same flight, without DDS: its metrics.json figures."""
    subprocess.run([str(bin_dir / "quadsim"), "run", "--scenario", "config/scenarios/paper.yaml",
                    "--duration-s", str(FLIGHT_S), "--controller", CONTROLLER, "--out", str(out),
                    "--no-plots"], cwd=qh.REPO, check=True, capture_output=True)
    return json.loads((out / "metrics.json").read_text())["controllers"][CONTROLLER]


def test_security_an_unsecured_rclpy_node_neither_sees_the_secured_flight_nor_commands_it(
        ros, domain_id, test_log_dir, bin_dir, keystore, tmp_path):
    # (No recorder of `command` here: it would hear this node's own rogue commands.)
    recorders = {
        "odom": ros.record(Odometry, "odom"),
        "reference": ros.record(TrajectoryReference, "reference"),
        "status": ros.record(ControllerStatus, "status"),
        "/clock": ros.record(Clock, "/clock"),
    }
    rogue = ros.publisher(RotorCommand, "command")
    launcher = qh.Launcher(bin_dir, domain_id, test_log_dir, extra_env=security_env(keystore))
    try:
        launcher.start("reference", "--enclave", "/reference")
        # A long reference wait: a late reference is waited for, not replaced by
        # an older one, so that the flight stays the in-process one under load.
        launcher.start("controller", "--enclave", "/controller", "-p", f"controller_type:={CONTROLLER}",
                       "-p", "reference_wait_s:=10.0")
        plant = launcher.start("plant", "--enclave", "/plant", "-p", f"duration_s:={FLIGHT_S}")
        # Zero thrust with the stamp of every step in turn (a lock-step plant
        # takes the command that answers its odometry's stamp), for as long as
        # the plant flies.
        command = RotorCommand()
        command.header.frame_id = "base_link"
        sent = 0
        steps = int(round(FLIGHT_S / qh.DT_S))
        deadline = time.monotonic() + 180.0
        while plant.running() and not plant.has_report() and time.monotonic() < deadline:
            k = sent % (steps + 1)
            command.header.stamp.sec, command.header.stamp.nanosec = divmod(k * qh.STEP_NS, 1_000_000_000)
            rogue.publish(command)
            sent += 1
            time.sleep(0.001)
        assert plant.has_report() or not plant.running(), \
            f"the secured flight did not end in 180 s\n{launcher.tails()}"
        report = plant.report()
        graph = ros.node.get_topic_names_and_types()
    finally:
        launcher.stop_all()
    ros.check()

    assert sent > 1000, f"only {sent} rogue commands were published"
    assert report.steps == steps, report.text
    received = {topic: r.count() for topic, r in recorders.items()}
    assert all(n == 0 for n in received.values()), f"the unsecured node received {received}"
    # Discovery is encrypted too: the secured endpoints are not in its graph
    # (only its own publisher and subscriptions are).
    assert rogue.get_subscription_count() == 0, "a secured reader matched the unsecured command publisher"
    assert all(r.matched() == 0 for r in recorders.values()), "a secured writer matched an unsecured reader"
    own = {"/command", "/odom", "/reference", "/status", "/clock", "/rosout", "/parameter_events"}
    foreign = sorted(name for name, _ in graph if name not in own)
    assert not foreign, f"topics of the secured nodes in the unsecured graph: {foreign}"

    expected = in_process_figures(bin_dir, tmp_path / "in-process")
    compared = 0
    for name in ("rmse_m", "max_tilt_rad", "steady_state_error_m", "saturation_fraction"):
        got, want = report.figures.get(name), expected.get(name)
        if want is None or (isinstance(want, float) and math.isnan(want)):
            assert got is None, f"{name}: secured {got}, in-process {want}"
            continue
        assert got is not None and abs(got - want) <= 1e-9, f"{name}: secured {got}, in-process {want}"
        compared += 1
    assert compared >= 2, f"too few figures to compare: {report.figures} against {expected}"


#: The RTPS port mapping (DDSI-RTPS 2.5, 9.6.1.1, ROS 2's defaults): every port
#: of domain d, multicast and unicast, discovery and user traffic, lies in
#: PB + DG * d .. PB + DG * (d + 1) - 1.
RTPS_PORT_BASE, RTPS_DOMAIN_GAIN = 7400, 250


def domain_ports(domain_id: int) -> range:
    first = RTPS_PORT_BASE + RTPS_DOMAIN_GAIN * domain_id
    return range(first, first + RTPS_DOMAIN_GAIN)


class LoopbackCapture:
    """The RTPS datagrams sent to one domain's ports on the loopback interface
    while it runs (an AF_PACKET socket: root only), as `tcpdump -i lo udp
    portrange ...` would see them: the nodes of one host talk over lo whatever
    address they use (127.0.0.1, or the host's own). Traffic of every other
    domain (other tests, other flights on the host) is left out."""

    def __init__(self, domain_id: int):
        import socket
        import threading
        self.ports = domain_ports(domain_id)
        self._socket = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.ntohs(0x0003))
        self._socket.bind(("lo", 0))
        self._socket.settimeout(0.2)
        self.payloads: list[bytes] = []
        self._running = True
        self._thread = threading.Thread(target=self._run, name="loopback-capture", daemon=True)
        self._thread.start()

    def _run(self):
        import socket
        while self._running:
            try:
                frame = self._socket.recv(65535)
            except socket.timeout:
                continue
            # Ethernet (14 bytes, lo has a zero one), IPv4, UDP, RTPS.
            if len(frame) < 42 or frame[12:14] != b"\x08\x00" or frame[23] != 17:
                continue
            ihl = (frame[14] & 0x0F) * 4
            destination_port = int.from_bytes(frame[14 + ihl + 2:14 + ihl + 4], "big")
            payload = frame[14 + ihl + 8:]
            if destination_port in self.ports and payload.startswith(b"RTPS"):
                self.payloads.append(payload)

    def stop(self) -> list[bytes]:
        self._running = False
        self._thread.join(5)
        self._socket.close()
        return self.payloads


def fly_and_capture(launcher: qh.Launcher, *enclaves: str) -> tuple[qh.PlantReport, list[bytes]]:
    """A short lock-step flight of the trio (each in its enclave when given),
    with its domain's loopback traffic captured meanwhile."""
    capture = LoopbackCapture(launcher.domain_id)
    try:
        ref_args, ctl_args, plant_args = (["--enclave", e] for e in enclaves) if enclaves else ([], [], [])
        launcher.start("reference", *ref_args)
        launcher.start("controller", *ctl_args)
        plant = launcher.start("plant", *plant_args, "-p", "duration_s:=1.0")
        rc = plant.wait(120.0)
        assert rc == 0, launcher.tails()
    finally:
        payloads = capture.stop()
        launcher.stop_all()
    return plant.report(), payloads


#: Where discovery metadata still travels in the clear with DDS Security on, by
#: writer entity id: the authentication handshake (DCPSParticipantStatelessMessage,
#: which carries the signed permissions document, topic names included, as the
#: DDS Security specification has it). rustdds's DCPSTopic writer (000002c2), a
#: builtin topic DDS Security has no secure variant of, announced every topic's
#: name and type name in the clear until our patch stopped it for topics whose
#: discovery is protected (patches/rustdds-0.15.1/README.md).
CLEAR_METADATA_WRITERS = {bytes.fromhex("000201c3"): "handshake (permissions document)"}


def writers_carrying(datagram: bytes, marker: bytes) -> set[bytes]:
    """The writer entity ids of the DATA / DATA_FRAG submessages of an RTPS
    datagram that contain `marker` (b"?" for any other submessage that does)."""
    found = set()
    i = 20  # RTPS header
    while i + 4 <= len(datagram):
        kind, flags = datagram[i], datagram[i + 1]
        length = int.from_bytes(datagram[i + 2:i + 4], "little" if flags & 1 else "big")
        body = datagram[i + 4:i + 4 + length] if length else datagram[i + 4:]
        if marker in body:
            found.add(body[8:12] if kind in (0x15, 0x16) else b"?")
        if length == 0:
            break
        i += 4 + length
    return found


@pytest.mark.skipif(os.geteuid() != 0, reason="capturing loopback traffic needs root (AF_PACKET)")
def test_security_the_secured_flight_has_no_plaintext_on_the_wire(
        domain_id, domain_ids, test_log_dir, bin_dir, keystore):
    # The odometry's frame names travel in every Odometry sample, and topic and
    # type names in every endpoint announcement: in the clear without security
    # (which shows the capture sees the flight). With it, no sample's data, and
    # discovery metadata only where CLEAR_METADATA_WRITERS says.
    markers = [b"base_link", b"nav_msgs::msg", b"rt/odom", b"rt/command"]
    for sub in ("unsecured", "secured"):
        (test_log_dir / sub).mkdir(parents=True, exist_ok=True)
    plain = qh.Launcher(bin_dir, domain_id, test_log_dir / "unsecured")
    report, payloads = fly_and_capture(plain)
    assert report.steps == 1000, report.text
    seen = {m.decode(): sum(m in p for p in payloads) for m in markers}
    assert all(seen.values()), (
        f"the capture missed the unsecured flight's plaintext: {seen} in {len(payloads)} datagrams"
    )

    # A domain of its own: the unsecured flight's participants are gone, but a
    # secured reference node started on their domain at once was seen (once)
    # never to start publishing (docs/security.md).
    secured_domain, lock = domain_ids.claim()
    try:
        secured = qh.Launcher(bin_dir, secured_domain, test_log_dir / "secured",
                              extra_env=security_env(keystore))
        report, payloads = fly_and_capture(secured, "/reference", "/controller", "/plant")
    finally:
        qh_release(lock)
    assert report.steps == 1000, report.text
    assert len(payloads) > 1000, f"only {len(payloads)} RTPS datagrams captured during the secured flight"
    samples_in_clear = sum(b"base_link" in p for p in payloads)
    assert samples_in_clear == 0, f"Odometry data in the clear in {samples_in_clear} secured datagrams"
    for marker in markers[1:]:
        writers = set().union(*(writers_carrying(p, marker) for p in payloads if marker in p))
        unexpected = {w.hex() for w in writers if w not in CLEAR_METADATA_WRITERS}
        assert not unexpected, f"{marker!r} in the clear from writers {unexpected} of the secured flight"


def test_the_capture_keeps_exactly_its_own_domains_ports():
    # Discovery multicast and unicast (participant 0 and 119) and user traffic of
    # domain 7, against the neighbouring domains' first and last ports.
    ours = domain_ports(7)
    first = RTPS_PORT_BASE + RTPS_DOMAIN_GAIN * 7
    for port in (first, first + 1, first + 10, first + 11, first + 10 + 2 * 119, first + 11 + 2 * 119):
        assert port in ours, port
    for port in (first - 1, first + RTPS_DOMAIN_GAIN, *domain_ports(6), *domain_ports(8)):
        assert port not in ours, port
