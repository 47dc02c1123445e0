"""A network link with delay and loss between two network namespaces, relayed in
user space (the kernel here has no netem).

    with Link(delay_s=0.005, loss=0.05, seed=1) as link:
        launcher.start("plant", ..., netns=link.side_a)
        launcher.start("controller", ..., netns=link.side_b)

Two namespaces (`side_a`, `side_b`), each with loopback and one veth interface on
10.77.0.0/24 (multicast routed to it, so DDS discovery works as on a LAN). The
other ends of the two veth pairs stay in the caller's namespace with no address;
`Link` bridges them in user space: every Ethernet frame read from one (an
AF_PACKET socket) is written to the other `delay_s` later, and an IPv4 frame is
dropped with probability `loss` (seeded). ARP frames are delayed, never dropped.
UDP checksums are cleared on the way (see `_without_udp_checksum`).
Each direction gets the delay, so the round trip is twice `delay_s`.

Needs root (CAP_NET_ADMIN and CAP_NET_RAW) and `ip` (iproute2): `available()`
says whether it can be made here, and why not.
"""

from __future__ import annotations

import heapq
import itertools
import os
import random
import select
import socket
import subprocess
import threading
import time

ETH_P_ALL = 0x0003
ETHERTYPE_IPV4 = 0x0800
PACKET_OUTGOING = 4
SUBNET = "10.77.0"


def _ip(*args: str, netns: str | None = None) -> None:
    cmd = ["ip"] + (["netns", "exec", netns, "ip"] if netns else []) + list(args)
    subprocess.run(cmd, check=True, capture_output=True, text=True)


def available() -> tuple[bool, str]:
    """(True, "") when network namespaces and raw sockets can be made here."""
    if os.geteuid() != 0:
        return False, "needs root (network namespaces, raw sockets)"
    name = f"quad-probe-{os.getpid()}"
    try:
        _ip("netns", "add", name)
    except (OSError, subprocess.CalledProcessError) as e:
        detail = getattr(e, "stderr", "") or str(e)
        return False, f"cannot create a network namespace: {detail.strip()}"
    finally:
        subprocess.run(["ip", "netns", "del", name], capture_output=True)
    return True, ""


def _without_udp_checksum(frame: bytes) -> bytes:
    """The frame with its UDP checksum set to 0 ("none", RFC 768), for an IPv4
    UDP packet that starts a datagram. A frame read from a veth interface may
    carry only the partial checksum that the sending stack left for offload;
    written to the other interface as it is, the receiver drops it."""
    if len(frame) < 14 + 20 or frame[23] != 17:
        return frame
    if int.from_bytes(frame[20:22], "big") & 0x1FFF:  # a later fragment: no UDP header
        return frame
    at = 14 + (frame[14] & 0x0F) * 4 + 6
    if len(frame) < at + 2:
        return frame
    return frame[:at] + b"\0\0" + frame[at + 2:]


class Link:
    """Two namespaces joined by a relayed link (see the module docstring)."""

    def __init__(self, delay_s: float = 0.0, loss: float = 0.0, seed: int = 1):
        assert delay_s >= 0.0 and 0.0 <= loss < 1.0
        self.delay_s = delay_s
        self.loss = loss
        self._random = random.Random(seed)
        tag = f"{os.getpid() % 100000}"
        self.side_a = f"quad-link-a-{tag}"
        self.side_b = f"quad-link-b-{tag}"
        # Interface names are at most 15 characters.
        self._outer = (f"qla{tag}", f"qlb{tag}")
        self.forwarded = 0
        self.dropped = 0
        self.send_errors = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._sockets: list[socket.socket] = []

    # -- set-up and tear-down ---------------------------------------------------

    def __enter__(self) -> "Link":
        try:
            self._create()
            self._thread = threading.Thread(target=self._relay, name="link-relay", daemon=True)
            self._thread.start()
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _create(self) -> None:
        for host, (ns, outer) in enumerate(((self.side_a, self._outer[0]), (self.side_b, self._outer[1])), 1):
            inner = f"{outer}i"
            _ip("netns", "add", ns)
            _ip("link", "add", outer, "type", "veth", "peer", "name", inner)
            _ip("link", "set", inner, "netns", ns)
            _ip("link", "set", outer, "up", "promisc", "on")
            _ip("link", "set", "lo", "up", netns=ns)
            _ip("addr", "add", f"{SUBNET}.{host}/24", "dev", inner, netns=ns)
            _ip("link", "set", inner, "up", netns=ns)
            _ip("route", "add", "224.0.0.0/4", "dev", inner, netns=ns)
        for outer in self._outer:
            s = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.htons(ETH_P_ALL))
            s.bind((outer, 0))
            s.setblocking(False)
            self._sockets.append(s)

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(5.0)
        for s in self._sockets:
            s.close()
        self._sockets.clear()
        for outer in self._outer:
            subprocess.run(["ip", "link", "del", outer], capture_output=True)
        for ns in (self.side_a, self.side_b):
            subprocess.run(["ip", "netns", "del", ns], capture_output=True)

    # -- the relay --------------------------------------------------------------

    def _relay(self) -> None:
        a, b = self._sockets
        other = {a.fileno(): b, b.fileno(): a}
        queue: list[tuple[float, int, socket.socket, bytes]] = []
        order = itertools.count()
        while not self._stop.is_set():
            now = time.monotonic()
            while queue and queue[0][0] <= now:
                _, _, out, frame = heapq.heappop(queue)
                try:
                    out.send(frame)
                    self.forwarded += 1
                except OSError:
                    self.send_errors += 1
            timeout = 0.05 if not queue else max(0.0, min(0.05, queue[0][0] - now))
            readable, _, _ = select.select([a, b], [], [], timeout)
            for s in readable:
                while True:
                    try:
                        frame, address = s.recvfrom(65535)
                    except BlockingIOError:
                        break
                    if address[2] == PACKET_OUTGOING:
                        continue  # what this relay itself wrote on that interface
                    ethertype = int.from_bytes(frame[12:14], "big") if len(frame) >= 14 else 0
                    if ethertype == ETHERTYPE_IPV4 and self.loss and self._random.random() < self.loss:
                        self.dropped += 1
                        continue
                    if ethertype == ETHERTYPE_IPV4:
                        frame = _without_udp_checksum(frame)
                    out = other[s.fileno()]
                    if self.delay_s == 0.0:
                        try:
                            out.send(frame)
                            self.forwarded += 1
                        except OSError:
                            self.send_errors += 1
                    else:
                        heapq.heappush(queue, (time.monotonic() + self.delay_s, next(order), out, frame))

    def counts(self) -> str:
        return f"{self.forwarded} frames relayed, {self.dropped} dropped, {self.send_errors} send errors"
