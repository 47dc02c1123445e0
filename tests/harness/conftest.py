"""Fixtures of the rclpy harness (tests/harness/run.sh runs it).

- `domain_id`: a ROS_DOMAIN_ID of the test's own, in 150..232 (lower ids are left to
  the other DDS tests of this project), taken from a per-session base plus a
  counter and claimed with a lock file, so two harness sessions on one machine do
  not share a domain, and a domain another session released less than a minute
  ago (its endpoints stay in the graph for about 50 s) is skipped.
- `launcher`: starts the node binaries on that domain, each in its own process
  group with stdout and stderr in the test's log directory, and stops every group
  when the test ends, also when it fails (the log tails are printed then).
- `ros`: an rclpy context and node on that domain, spun in a background thread.
- `in_process`: the in-process figures of the paper scenario (`quadsim compare`),
  the yardstick of the tracking tests.

Environment: QUAD_BIN_DIR (the release binaries; default: cargo's target
directory), QUAD_HARNESS_LOG_DIR (where the per-test logs go; default: pytest's
temporary directory), QUAD_TEST_DOMAIN_BASE (an offset that fixes the session's
first domain).
"""

from __future__ import annotations

import fcntl
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

# Jazzy's generated message classes read this when imported: without it they do
# not check field types or array lengths. run.sh exports it too.
os.environ["ROS_PYTHON_CHECK_FIELDS"] = "1"
# Keep Fast DDS discovery on this machine (rustdds ignores the variable; the nodes
# are found over loopback either way).
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
# Large UDP receive buffers for the Python side (why: see the comment in the file).
os.environ.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE", str(Path(__file__).resolve().parent / "fastdds_profile.xml"))

import pytest  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
import quadharness as qh  # noqa: E402

DOMAIN_MIN, DOMAIN_MAX = 150, 232
#: A domain released by another session this recently may still show its endpoints.
DOMAIN_QUARANTINE_S = 60.0


def pytest_configure(config):
    # rosidl_parser's lark (0.12) imports the deprecated sre_parse module: not ours to fix.
    config.addinivalue_line("filterwarnings", "ignore:module 'sre_:DeprecationWarning")


@pytest.hookimpl(hookwrapper=True, tryfirst=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    setattr(item, f"report_{report.when}", report)


def _failed(request) -> bool:
    return any(getattr(getattr(request.node, f"report_{w}", None), "failed", False) for w in ("setup", "call"))


# --------------------------------------------------------------------------------
# binaries and logs
# --------------------------------------------------------------------------------


@pytest.fixture(scope="session")
def bin_dir() -> Path:
    if os.environ.get("QUAD_BIN_DIR"):
        path = Path(os.environ["QUAD_BIN_DIR"])
    else:
        meta = subprocess.run(["cargo", "metadata", "--format-version", "1", "--no-deps"], cwd=qh.REPO,
                              check=True, capture_output=True, text=True)
        path = Path(json.loads(meta.stdout)["target_directory"]) / "release"
    for binary in ("plant", "controller", "reference", "recorder", "quadsim"):
        if not (path / binary).is_file():
            pytest.exit(f"{path / binary} is missing: build with "
                        f"`cargo build --release -p quad-nodes -p quadsim` (tests/harness/run.sh does)", 2)
    return path


@pytest.fixture(scope="session")
def log_root(tmp_path_factory) -> Path:
    if os.environ.get("QUAD_HARNESS_LOG_DIR"):
        root = Path(os.environ["QUAD_HARNESS_LOG_DIR"])
        root.mkdir(parents=True, exist_ok=True)
        return root
    return tmp_path_factory.mktemp("harness-logs")


def _log_dir_for(root: Path, nodeid: str) -> Path:
    name = re.sub(r"[^A-Za-z0-9_.-]+", "_", nodeid.split("::", 1)[-1] if "::" in nodeid else nodeid)
    module = Path(nodeid.split("::", 1)[0]).stem
    path = root / module / name
    path.mkdir(parents=True, exist_ok=True)
    return path


@pytest.fixture
def test_log_dir(request, log_root) -> Path:
    return _log_dir_for(log_root, request.node.nodeid)


# --------------------------------------------------------------------------------
# domain ids
# --------------------------------------------------------------------------------


class DomainAllocator:
    """Hands out domains DOMAIN_MIN..DOMAIN_MAX, never 0: base + counter, wrapping,
    each claimed with an exclusive lock file for as long as it is in use."""

    def __init__(self, base: int, lock_dir: Path):
        self.span = DOMAIN_MAX - DOMAIN_MIN + 1
        self.base = base % self.span
        self.counter = 0
        self.lock_dir = lock_dir
        lock_dir.mkdir(parents=True, exist_ok=True)

    def claim(self):
        # First pass: a domain nobody holds and nobody released in the last minute
        # (its endpoints would linger in the graph); second pass: any free one.
        for quarantine in (DOMAIN_QUARANTINE_S, 0.0):
            for _ in range(self.span):
                domain = DOMAIN_MIN + (self.base + self.counter) % self.span
                self.counter += 1
                f = open(self.lock_dir / f"domain-{domain}.lock", "a+")
                try:
                    fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
                except OSError:
                    f.close()
                    continue  # another session is on it right now
                f.seek(0)
                text = f.read().strip()
                released_at = float(text) if re.fullmatch(r"[0-9]+(\.[0-9]*)?", text) else 0.0
                if time.time() - released_at < quarantine:
                    fcntl.flock(f, fcntl.LOCK_UN)
                    f.close()
                    continue
                return domain, f
        raise RuntimeError(f"no free ROS_DOMAIN_ID in {DOMAIN_MIN}..{DOMAIN_MAX}")

    @staticmethod
    def release(f):
        f.seek(0)
        f.truncate()
        f.write(f"{time.time():.3f}\n")
        f.flush()
        fcntl.flock(f, fcntl.LOCK_UN)
        f.close()


@pytest.fixture(scope="session")
def domain_ids() -> DomainAllocator:
    base = int(os.environ.get("QUAD_TEST_DOMAIN_BASE", os.getpid() * 7))
    return DomainAllocator(base, Path(tempfile.gettempdir()) / "quad-harness-domains")


@pytest.fixture
def domain_id(domain_ids) -> int:
    domain, lock = domain_ids.claim()
    yield domain
    # The finalizers of launcher and ros (which depend on this fixture) ran first.
    DomainAllocator.release(lock)


# --------------------------------------------------------------------------------
# processes and the ROS side
# --------------------------------------------------------------------------------


@pytest.fixture
def launcher(request, bin_dir, domain_id, test_log_dir):
    nodes = qh.Launcher(bin_dir, domain_id, test_log_dir)
    yield nodes
    nodes.stop_all()
    if _failed(request):
        sys.stderr.write(f"\nROS_DOMAIN_ID={domain_id}, logs in {test_log_dir}\n{nodes.tails()}\n")


@pytest.fixture
def ros(domain_id):
    side = qh.RosSide(domain_id)
    yield side
    side.close()


# --------------------------------------------------------------------------------
# the in-process yardstick
# --------------------------------------------------------------------------------


@pytest.fixture(scope="session")
def in_process(bin_dir, log_root) -> dict:
    """`quadsim compare` on the paper scenario (no DDS): {'metrics': {...}, 'dir': Path}."""
    out = log_root / "in-process"
    out.mkdir(parents=True, exist_ok=True)
    subprocess.run([str(bin_dir / "quadsim"), "compare", "--scenario", "config/scenarios/paper.yaml",
                    "--out", str(out), "--no-plots"], cwd=qh.REPO, check=True, capture_output=True)
    return {"metrics": json.loads((out / "metrics.json").read_text())["controllers"], "dir": out}


@pytest.fixture(scope="module")
def module_sessions(request, bin_dir, domain_ids, log_root):
    """For module-scoped work that still gives every flight its own domain,
    processes and rclpy context: `with module_sessions(label) as (launcher, ros):`."""
    from contextlib import contextmanager

    @contextmanager
    def session(label: str):
        domain, lock = domain_ids.claim()
        log_dir = _log_dir_for(log_root, f"{request.node.nodeid}::{label}")
        nodes = qh.Launcher(bin_dir, domain, log_dir)
        side = None
        try:
            side = qh.RosSide(domain)
            yield nodes, side
        except BaseException:
            sys.stderr.write(f"\n{label}: ROS_DOMAIN_ID={domain}, logs in {log_dir}\n{nodes.tails()}\n")
            raise
        finally:
            nodes.stop_all()
            if side is not None:
                side.close()
            DomainAllocator.release(lock)

    return session
