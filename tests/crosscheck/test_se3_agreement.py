"""Cross-check of quad-control's SE(3) law against RotorPy's ``SE3Control``.

The same states, references and gains go to both; the collective thrust and the
body moments they ask for must agree to 1e-9 (N and N m; both compute the same
closed form in double precision, so the differences are rounding, ~1e-14).

Frames: both are world z up (quad-control's ENU), body z along the thrust (FLU),
quaternions x, y, z, w rotating body vectors into the world (scipy's order).
RotorPy's ``SE3Control`` has scalar ``kp_att``/``kd_att``; numpy broadcasts the
per-axis arrays set here the same way quad-control uses its per-axis gains.

The cases: random states near the reference (position errors up to 0.2 m,
velocity errors up to 0.3 m/s, tilts up to about 35 degrees, any heading, body
rates up to 2 rad/s), random references (accelerations up to 1 m/s^2, any yaw,
yaw rates up to 1 rad/s) and random gains around the project's defaults. The
Rust side reports whether its tilt limit (not in RotorPy) acted: it must not.
``test_comparison_is_sensitive`` shows a sign error in a moment, a 1 % mass error
and a dropped gyroscopic term are caught.

The Rust side is ``crates/quad-control/examples/se3_command.rs``; set
``QUAD_SE3_BIN`` to a built binary (``tests/crosscheck/run.sh`` does), otherwise
the test uses ``cargo run --release``.
"""

from __future__ import annotations

import io
import os
import shutil
import subprocess

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from rotorpy.controllers.quadrotor_control import SE3Control

from test_rotorpy_agreement import GRAVITY_MPS2, MASS_KG, REPO, rotorpy_params

TOLERANCE = 1e-9
CASES = 500

HEADER = (
    "x,y,z,vx,vy,vz,qx,qy,qz,qw,p,q,r,"
    "xd,yd,zd,vxd,vyd,vzd,axd,ayd,azd,yaw_d,yaw_rate_d,"
    "kx_x,kx_y,kx_z,kv_x,kv_y,kv_z,kr_x,kr_y,kr_z,kw_x,kw_y,kw_z"
)


def cases(seed: int = 12) -> list[dict]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(CASES):
        xd = rng.uniform(-3, 3, 3)
        vd = rng.uniform(-0.5, 0.5, 3)
        tilt = rng.uniform(0, 0.6)
        axis = rng.uniform(0, 2 * np.pi)
        yaw = rng.uniform(-np.pi, np.pi)
        q = Rotation.from_euler("ZYX", [yaw, tilt * np.cos(axis), tilt * np.sin(axis)]).as_quat()
        out.append(
            {
                "x": xd + rng.uniform(-0.2, 0.2, 3),
                "v": vd + rng.uniform(-0.3, 0.3, 3),
                "q": q,
                "w": rng.uniform(-2, 2, 3),
                "xd": xd,
                "vd": vd,
                "ad": rng.uniform(-1, 1, 3),
                "yaw_d": rng.uniform(-np.pi, np.pi),
                "yaw_rate_d": rng.uniform(-1, 1),
                # Around the defaults of config/controllers/gains.yaml (se3).
                "kx": rng.uniform(4, 10, 3),
                "kv": rng.uniform(3, 6, 3),
                "kr": rng.uniform(50, 400, 3),
                "kw": rng.uniform(10, 40, 3),
            }
        )
    return out


def _command() -> list[str]:
    binary = os.environ.get("QUAD_SE3_BIN")
    if binary:
        return [binary]
    if shutil.which("cargo") is None:
        pytest.fail("set QUAD_SE3_BIN to the se3_command binary, or put cargo on PATH")
    return ["cargo", "run", "--release", "-q", "-p", "quad-control", "--example", "se3_command", "--"]


def ours(cs: list[dict]) -> np.ndarray:
    rows = [HEADER]
    for c in cs:
        values = np.concatenate(
            [c["x"], c["v"], c["q"], c["w"], c["xd"], c["vd"], c["ad"], [c["yaw_d"], c["yaw_rate_d"]],
             c["kx"], c["kv"], c["kr"], c["kw"]]
        )  # fmt: skip
        rows.append(",".join(repr(float(v)) for v in values))
    done = subprocess.run(
        _command(), input="\n".join(rows) + "\n", capture_output=True, text=True, cwd=REPO, timeout=600, check=False
    )
    assert done.returncode == 0, done.stderr
    data = np.genfromtxt(io.StringIO(done.stdout), delimiter=",", skip_header=1, dtype=str)
    assert not np.any(data[:, 4] == "true"), "the tilt limit acted on a case: the laws differ there"
    return data[:, :4].astype(float)


def reference(cs: list[dict], mass=MASS_KG, drop_gyroscopic=False) -> np.ndarray:
    params = rotorpy_params()
    params["mass"] = mass
    control = SE3Control(params)
    assert control.g == GRAVITY_MPS2
    out = []
    for c in cs:
        control.kp_pos, control.kd_pos = c["kx"], c["kv"]
        control.kp_att, control.kd_att = c["kr"], c["kw"]
        state = {"x": c["x"], "v": c["v"], "q": c["q"], "w": c["w"]}
        flat = {
            "x": c["xd"], "x_dot": c["vd"], "x_ddot": c["ad"], "x_dddot": np.zeros(3), "x_ddddot": np.zeros(3),
            "yaw": c["yaw_d"], "yaw_dot": c["yaw_rate_d"], "yaw_ddot": 0.0,
        }  # fmt: skip
        cmd = control.update(0.0, state, flat)
        moment = np.array(cmd["cmd_moment"], dtype=float)
        if drop_gyroscopic:
            moment -= np.cross(c["w"], control.inertia @ c["w"])
        out.append(np.concatenate([[cmd["cmd_thrust"]], moment]))
    return np.array(out)


@pytest.fixture(scope="module")
def the_cases():
    return cases()


@pytest.fixture(scope="module")
def rust(the_cases):
    return ours(the_cases)


def test_thrust_and_moments_agree_with_rotorpy(the_cases, rust):
    ref = reference(the_cases)
    diff = np.abs(rust - ref)
    print(f"\nSE(3) vs RotorPy over {CASES} cases: largest thrust difference {diff[:, 0].max():.3e} N, "
          f"largest moment difference {diff[:, 1:].max():.3e} N m")  # fmt: skip
    assert diff.max() <= TOLERANCE
    # The cases are not trivial: thrust and every moment vary.
    assert np.ptp(ref[:, 0]) > 5.0 and np.all(np.ptp(ref[:, 1:], axis=0) > 0.05)


@pytest.mark.parametrize(
    "name, alter",
    [
        ("moment x sign", lambda r: r * np.array([1, -1, 1, 1])),
        ("mass 1 % off", None),
        ("gyroscopic term dropped", None),
    ],
)
def test_comparison_is_sensitive(the_cases, rust, name, alter):
    if name == "mass 1 % off":
        ref = reference(the_cases, mass=1.01 * MASS_KG)
    elif name == "gyroscopic term dropped":
        ref = reference(the_cases, drop_gyroscopic=True)
    else:
        ref = alter(reference(the_cases))
    assert np.abs(rust - ref).max() > 1e3 * TOLERANCE, name
