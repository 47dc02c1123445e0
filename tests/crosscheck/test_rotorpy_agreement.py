"""Cross-check of the quad-model plant against RotorPy's ``Multirotor``.

Both simulators are driven with the same zero-order-hold sequence of collective
thrust and body moments (RotorPy's ``cmd_ctbm`` control abstraction, aerodynamics
off), from the same initial state, with the paper's vehicle (Tran et al., Table 1:
mass 2 kg, inertia diag(0.0035, 0.0035, 0.005) kg m^2, arm 0.225 m, X frame), and
their trajectories are compared sample by sample.

Conventions matched (read from RotorPy 3.0.0's ``rotorpy/vehicles/multirotor.py``):

* World frame z up, gravity ``[0, 0, -m g]`` with g = 9.81 (hard-coded in RotorPy),
  the same as quad-model's ENU world with ``gravity_mps2 = 9.81``.
* Attitude quaternion ``[x, y, z, w]`` (scalar last, scipy ``Rotation`` order),
  rotating body vectors into the world: ``F_world = R @ F_body``. Body thrust
  along +z: body FLU in both.
* Rotor geometry: ``rotor_pos`` is set to quad-model's PX4 X numbering
  (``crates/quad-model/src/mixer.rs``). RotorPy's ``rotor_directions`` is the sign of
  the reaction yaw moment ``k_m w^2`` a rotor puts on the body, so it is minus
  quad-model's spin sign: -1 for the counter-clockwise rotors 1 and 2, +1 for the
  clockwise rotors 3 and 4. ``k_m / k_eta`` = quad-model's yaw moment per thrust.
* Motors: quad-model runs with ideal rotors (``--motor-tau 0``). RotorPy has no ideal
  motor (it lags rotor *speed*: ``dw/dt = (w_cmd - w) / tau_m``), so before each step
  the test sets RotorPy's rotor-speed state to the speeds RotorPy itself commands for
  that step (``Multirotor.get_cmd_motor_speeds``, what ``step`` uses): the lag term is
  then exactly zero for the whole step, which is RotorPy's ``tau_m -> 0`` limit. The
  two motor models are not the same for ``tau > 0`` (thrust lag vs speed lag, which
  differ at second order), so comparing lagged motors would test the choice of lag
  model, not the plant; see docs/plant-crosscheck.md for the measured difference.
* Integrators: quad-model uses fixed-step RK4 at ``DT_S``; RotorPy calls
  ``scipy.integrate.solve_ivp`` once per step, here with DOP853 and
  ``rtol = 1e-12``, ``atol = 1e-14``, so that its error is bounded by a stated
  tolerance. (RotorPy's default, RK45 at scipy's ``rtol = 1e-3``, happens to agree
  as well on this run, because it covers each 2 ms step in one accurate RK45 step; but
  then the accuracy is incidental, not guaranteed by the tolerance.)

The tolerances in ``TOLERANCE`` are fixed in advance from the integrators' error
budget (docs/plant-crosscheck.md gives the derivation), and
``test_integration_errors_fit_the_budget`` measures both integrators' own errors to
confirm the budget holds. ``test_comparison_is_sensitive`` shows that sign errors in
any moment, a 1 % inertia or mass error, or a 5 % yaw-coefficient error are caught.

The Rust side is ``crates/quad-model/examples/replay_wrench.rs``: set
``QUAD_REPLAY_BIN`` to a built binary (``tests/crosscheck/run.sh`` does), otherwise
the test falls back to ``cargo run --release``.
"""

from __future__ import annotations

import io
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from rotorpy.vehicles.multirotor import Multirotor

REPO = Path(__file__).resolve().parents[2]

# The paper's vehicle (quad-model's VehicleParams::default(), drag set to zero).
MASS_KG = 2.0
INERTIA_KG_M2 = (0.0035, 0.0035, 0.0050)
ARM_M = 0.225
YAW_MOMENT_PER_THRUST_M = 0.016
GRAVITY_MPS2 = 9.81
ROTOR_MAX_THRUST_N = 10.0  # quad-model's default limit; the replay refuses to saturate

# Zero-order-hold step of the command sequence and length of the run.
DT_S = 0.002
DURATION_S = 4.0

# RotorPy parametrises rotors by speed: thrust = k_eta w^2, yaw moment = k_m w^2.
# Any k_eta works (it cancels in cmd_ctbm); this one puts hover near 700 rad/s.
K_ETA = 1.0e-5
ROTORPY_INTEGRATOR = {"method": "DOP853", "rtol": 1e-12, "atol": 1e-14}
# Only to estimate the error of ROTORPY_INTEGRATOR: 10x tighter tolerances and at most
# a quarter step per internal step (at rtol 1e-12 DOP853 already takes the whole 2 ms
# step at once, so tightening the tolerances alone changes nothing).
ROTORPY_INTEGRATOR_TIGHTER = {"method": "DOP853", "rtol": 1e-13, "atol": 1e-15, "max_step": DT_S / 4}


# Largest allowed difference over the whole run (see docs/plant-crosscheck.md).
TOLERANCE = {
    "position_m": 1e-6,
    "velocity_mps": 1e-6,
    "attitude_rad": 1e-7,
    "body_rates_radps": 1e-7,
    "rotor_thrust_n": 1e-9,
}

INPUT_HEADER = "t_s,thrust_n,moment_x_nm,moment_y_nm,moment_z_nm"
OUTPUT_COLUMNS = (
    "t_s,x_m,y_m,z_m,vx_mps,vy_mps,vz_mps,qx,qy,qz,qw,p_radps,q_radps,r_radps,"
    "rotor1_n,rotor2_n,rotor3_n,rotor4_n"
).split(",")


# --------------------------------------------------------------------------- inputs


def command_sequence() -> dict:
    """A deterministic thrust / moment sequence and initial state.

    The moments are designed (ignoring coupling) to make roll follow
    ``0.25 sin(2 pi 0.5 t)``, pitch ``0.2 cos(2 pi 0.8 t)`` and the yaw rate
    ``1 + 0.8 sin(2 pi 0.3 t)`` rad/s; the yaw rate then couples roll and pitch through
    the gyroscopic term ``w x I w`` (Ixx = Iyy != Izz). Thrust varies by +-10 % about
    hover. Peak tilt stays near 23 degrees; rotor thrusts stay inside [4.2, 5.6] N.
    """
    ixx, iyy, izz = INERTIA_KG_M2
    t = np.arange(round(DURATION_S / DT_S)) * DT_S
    w_roll, w_pitch, w_yaw = 2 * np.pi * 0.5, 2 * np.pi * 0.8, 2 * np.pi * 0.3
    roll_amp, pitch_amp, yaw_rate_amp, yaw_rate_mean = 0.25, 0.2, 0.8, 1.0
    thrust = MASS_KG * GRAVITY_MPS2 * (1.0 + 0.1 * np.sin(2 * np.pi * 0.4 * t))
    moments = np.column_stack(
        [
            -ixx * roll_amp * w_roll**2 * np.sin(w_roll * t),
            -iyy * pitch_amp * w_pitch**2 * np.cos(w_pitch * t),
            izz * yaw_rate_amp * w_yaw * np.cos(w_yaw * t),
        ]
    )
    initial = {
        "x": np.array([1.0, -2.0, 10.0]),
        "v": np.array([0.5, -0.3, 0.2]),
        # yaw 0.4 rad, pitch = pitch_amp, roll 0 (ZYX): a non-trivial quaternion.
        "q": Rotation.from_euler("ZYX", [0.4, pitch_amp, 0.0]).as_quat(),
        "w": np.array([roll_amp * w_roll, 0.0, yaw_rate_mean]),
    }
    return {"t": t, "thrust": thrust, "moments": moments, "initial": initial}


def _csv_number(v) -> str:
    return repr(float(v))  # shortest round-trip form: no precision lost


def _vector_arg(v) -> str:
    return ",".join(_csv_number(x) for x in v)


# --------------------------------------------------------------------------- quad-model


def _replay_command() -> list[str]:
    binary = os.environ.get("QUAD_REPLAY_BIN")
    if binary:
        if not Path(binary).is_file():
            pytest.fail(f"QUAD_REPLAY_BIN={binary!r} is not a file")
        return [binary]
    if shutil.which("cargo") is None:
        pytest.fail("set QUAD_REPLAY_BIN to the replay_wrench binary, or put cargo on PATH")
    return ["cargo", "run", "--release", "-q", "-p", "quad-model", "--example", "replay_wrench", "--"]


def run_replay(stdin_text: str, args: list[str]) -> subprocess.CompletedProcess:
    return subprocess.run(
        _replay_command() + args,
        input=stdin_text,
        capture_output=True,
        text=True,
        cwd=REPO,
        timeout=600,
        check=False,
    )


def replay_quad_model(seq: dict, moments=None, extra_args=()) -> dict:
    """Runs replay_wrench; returns arrays of the N+1 states (initial, then after each step)."""
    moments = seq["moments"] if moments is None else moments
    lines = [INPUT_HEADER]
    for t, f, m in zip(seq["t"], seq["thrust"], moments):
        lines.append(",".join(_csv_number(v) for v in (t, f, *m)))
    ini = seq["initial"]
    args = [
        "--dt", _csv_number(DT_S),
        "--motor-tau", "0",
        "--mass", _csv_number(MASS_KG),
        "--inertia", _vector_arg(INERTIA_KG_M2),
        "--arm", _csv_number(ARM_M),
        "--yaw-coeff", _csv_number(YAW_MOMENT_PER_THRUST_M),
        "--gravity", _csv_number(GRAVITY_MPS2),
        "--rotor-max", _csv_number(ROTOR_MAX_THRUST_N),
        "--frame", "x",
        "--position", _vector_arg(ini["x"]),
        "--velocity", _vector_arg(ini["v"]),
        "--quaternion", _vector_arg(ini["q"]),
        "--rates", _vector_arg(ini["w"]),
    ]  # fmt: skip
    # Later flags override earlier ones, so extra_args can perturb the model.
    proc = run_replay("\n".join(lines) + "\n", args + list(extra_args))
    if proc.returncode != 0:
        pytest.fail(f"replay_wrench failed ({proc.returncode}):\n{proc.stderr}")
    header, _, body = proc.stdout.partition("\n")
    assert header.split(",") == OUTPUT_COLUMNS, header
    data = np.loadtxt(io.StringIO(body), delimiter=",", ndmin=2)
    assert data.shape == (len(seq["t"]) + 1, len(OUTPUT_COLUMNS)), data.shape
    return {
        "t": data[:, 0],
        "x": data[:, 1:4],
        "v": data[:, 4:7],
        "q": data[:, 7:11],
        "w": data[:, 11:14],
        "rotor_thrusts": data[:, 14:18],
    }


# --------------------------------------------------------------------------- RotorPy


def rotorpy_params(inertia=INERTIA_KG_M2, rotor_directions=(-1, -1, 1, 1)) -> dict:
    d = ARM_M / np.sqrt(2.0)
    ixx, iyy, izz = inertia
    return {
        "mass": MASS_KG,
        "Ixx": ixx, "Iyy": iyy, "Izz": izz, "Ixy": 0.0, "Ixz": 0.0, "Iyz": 0.0,
        "num_rotors": 4,
        # quad-model's PX4 X numbering (mixer.rs), body FLU.
        "rotor_pos": {
            "r1": np.array([d, -d, 0.0]),   # front right, CCW
            "r2": np.array([-d, d, 0.0]),   # rear left,   CCW
            "r3": np.array([d, d, 0.0]),    # front left,  CW
            "r4": np.array([-d, -d, 0.0]),  # rear right,  CW
        },
        # Sign of each rotor's reaction yaw moment on the body (= -spin direction).
        "rotor_directions": np.array(rotor_directions, dtype=float),
        "k_eta": K_ETA,
        "k_m": YAW_MOMENT_PER_THRUST_M * K_ETA,
        # Limits wide open: the test checks that no command comes near them.
        "rotor_speed_min": 0.0,
        "rotor_speed_max": 1.0e5,
        # Unused: the rotor-speed state is pinned to the command each step (see above).
        "tau_m": 0.02,
        "motor_noise_std": 0.0,
        # Drag and rotor aerodynamics zero (aero=False skips them anyway).
        "c_Dx": 0.0, "c_Dy": 0.0, "c_Dz": 0.0,
        "k_d": 0.0, "k_z": 0.0, "k_h": 0.0, "k_flap": 0.0,
    }  # fmt: skip


def replay_rotorpy(seq: dict, integrator=ROTORPY_INTEGRATOR, **param_overrides) -> dict:
    ini = seq["initial"]
    state = {
        "x": ini["x"].copy(),
        "v": ini["v"].copy(),
        "q": ini["q"].copy(),
        "w": ini["w"].copy(),
        "wind": np.zeros(3),
        "rotor_speeds": np.zeros(4),
    }
    vehicle = Multirotor(
        rotorpy_params(**param_overrides),
        initial_state=state,
        control_abstraction="cmd_ctbm",
        aero=False,
        enable_ground=False,
        integrator_kwargs=dict(integrator),
    )
    assert vehicle.g == GRAVITY_MPS2, "RotorPy's gravity is not the one quad-model uses"
    rows = []

    def record(s):
        rows.append((s["x"].copy(), s["v"].copy(), s["q"].copy(), s["w"].copy(), K_ETA * s["rotor_speeds"] ** 2))

    for k in range(len(seq["t"])):
        control = {"cmd_thrust": float(seq["thrust"][k]), "cmd_moment": np.array(seq["moments"][k], dtype=float)}
        speeds = vehicle.get_cmd_motor_speeds(state, control)
        # A negative rotor thrust would come back as a negative speed (RotorPy takes
        # sign * sqrt), and anything outside the limits would be clipped: neither may happen.
        assert np.all(speeds > vehicle.rotor_speed_min) and np.all(speeds < vehicle.rotor_speed_max), (k, speeds)
        # Ideal motor: the rotor-speed state equals this step's command, so
        # RotorPy's lag term (w_cmd - w) / tau_m is zero throughout the step.
        state["rotor_speeds"] = speeds
        if k == 0:
            record(state)
        state = vehicle.step(state, control, DT_S)
        record(state)
    x, v, q, w, f = (np.array(c) for c in zip(*rows))
    return {"x": x, "v": v, "q": q, "w": w, "rotor_thrusts": f}


# --------------------------------------------------------------------------- comparison


def differences(a: dict, b: dict) -> dict:
    """Largest difference over the run, per quantity (attitude: angle of the relative rotation)."""
    relative = Rotation.from_quat(a["q"]).inv() * Rotation.from_quat(b["q"])
    return {
        "position_m": float(np.max(np.abs(a["x"] - b["x"]))),
        "velocity_mps": float(np.max(np.abs(a["v"] - b["v"]))),
        "attitude_rad": float(np.max(relative.magnitude())),
        "body_rates_radps": float(np.max(np.abs(a["w"] - b["w"]))),
        "rotor_thrust_n": float(np.max(np.abs(a["rotor_thrusts"] - b["rotor_thrusts"]))),
    }


def _report(title: str, diff: dict) -> str:
    lines = [title]
    for key, value in diff.items():
        lines.append(f"  {key:<18} {value:.3e}  (tolerance {TOLERANCE[key]:.0e}, ratio {value / TOLERANCE[key]:.2e})")
    return "\n".join(lines)


@pytest.fixture(scope="module")
def seq():
    return command_sequence()


@pytest.fixture(scope="module")
def ours(seq):
    return replay_quad_model(seq)


@pytest.fixture(scope="module")
def reference(seq):
    return replay_rotorpy(seq)


def test_sequence_excites_all_axes_without_saturation(seq, ours):
    tilt_deg = np.degrees(np.arccos(np.clip(Rotation.from_quat(ours["q"]).apply([0.0, 0.0, 1.0])[:, 2], -1, 1)))
    assert 15.0 < tilt_deg.max() < 40.0, tilt_deg.max()  # far from 90 degrees
    peak_rates = np.abs(ours["w"]).max(axis=0)
    assert np.all(peak_rates > 0.5), peak_rates
    # The gyroscopic moment w x I w is a sizeable part of the roll / pitch moments.
    inertia = np.array(INERTIA_KG_M2)
    gyro = np.cross(ours["w"], ours["w"] * inertia)
    ratio = np.abs(gyro[:, :2]).max(axis=0) / np.abs(seq["moments"][:, :2]).max(axis=0)
    assert np.all(ratio > 0.1), ratio
    # Rotor thrusts stay far from 0 and from the limit.
    assert ours["rotor_thrusts"].min() > 0.3 * ROTOR_MAX_THRUST_N
    assert ours["rotor_thrusts"].max() < 0.7 * ROTOR_MAX_THRUST_N
    print(
        f"\nexcitation: peak tilt {tilt_deg.max():.1f} deg, peak |p,q,r| {np.round(peak_rates, 2)} rad/s, "
        f"peak gyroscopic / commanded moment (x, y) {np.round(ratio, 2)}, rotor thrusts "
        f"[{ours['rotor_thrusts'].min():.2f}, {ours['rotor_thrusts'].max():.2f}] N"
    )


def test_trajectories_agree(ours, reference):
    diff = differences(ours, reference)
    print("\n" + _report(f"quad-model vs RotorPy, {DURATION_S} s at dt = {DT_S} s:", diff))
    for key, tol in TOLERANCE.items():
        assert diff[key] <= tol, _report("trajectories disagree:", diff)


def test_integration_errors_fit_the_budget(seq, ours, reference):
    """Each integrator's own error, estimated, is at most a tenth of the tolerance."""
    # quad-model: RK4 is 4th order, so err(dt) ~ 16/15 |x(dt) - x(dt/2)| (Richardson).
    halved = replay_quad_model(seq, extra_args=["--substeps", "2"])
    rk4 = {k: 16.0 / 15.0 * v for k, v in differences(ours, halved).items()}
    # RotorPy: difference from a run at 10x tighter rtol / atol and quarter steps.
    tighter = replay_rotorpy(seq, integrator=ROTORPY_INTEGRATOR_TIGHTER)
    ivp = differences(reference, tighter)
    print("\n" + _report("quad-model RK4 error estimate (step halving):", rk4))
    print(_report("RotorPy solve_ivp error estimate (10x tighter, quarter steps):", ivp))
    for key, tol in TOLERANCE.items():
        assert rk4[key] <= tol / 10, (key, rk4[key])
        assert ivp[key] <= tol / 10, (key, ivp[key])


def _flip(seq, axis):
    moments = seq["moments"].copy()
    moments[:, axis] *= -1.0
    return moments


def _inertia_arg(scale):
    return _vector_arg(np.array(INERTIA_KG_M2) * np.array(scale))


TRAJECTORY = ("position_m", "velocity_mps", "attitude_rad", "body_rates_radps")
ROTORS = ("rotor_thrust_n",)

# name: (perturbed quad-model run, the quantities of which one must miss by >= 100x).
SENSITIVITY_CASES = {
    # A moment applied with the wrong sign, as a sign error in the model would.
    "roll moment sign flipped": (lambda s: replay_quad_model(s, moments=_flip(s, 0)), TRAJECTORY),
    "pitch moment sign flipped": (lambda s: replay_quad_model(s, moments=_flip(s, 1)), TRAJECTORY),
    "yaw moment sign flipped": (lambda s: replay_quad_model(s, moments=_flip(s, 2)), TRAJECTORY),
    "Ixx +1 %": (lambda s: replay_quad_model(s, extra_args=["--inertia", _inertia_arg([1.01, 1, 1])]), TRAJECTORY),
    "Izz +1 %": (lambda s: replay_quad_model(s, extra_args=["--inertia", _inertia_arg([1, 1, 1.01])]), TRAJECTORY),
    "mass +1 %": (lambda s: replay_quad_model(s, extra_args=["--mass", _csv_number(MASS_KG * 1.01)]), TRAJECTORY),
    # The wrench interface cancels the mixer (inverse, then forward map), so only the
    # rotor thrust comparison can see the yaw coefficient or the rotor layout.
    "yaw moment per thrust +5 %": (
        lambda s: replay_quad_model(s, extra_args=["--yaw-coeff", _csv_number(YAW_MOMENT_PER_THRUST_M * 1.05)]),
        ROTORS,
    ),
    "plus frame instead of X": (lambda s: replay_quad_model(s, extra_args=["--frame", "plus"]), ROTORS),
}


@pytest.mark.parametrize("case", list(SENSITIVITY_CASES))
def test_comparison_is_sensitive(seq, reference, case):
    """A plausible modelling error makes the comparison miss by 100x its tolerance."""
    run, quantities = SENSITIVITY_CASES[case]
    diff = differences(run(seq), reference)
    worst = max(quantities, key=lambda k: diff[k] / TOLERANCE[k])
    print(f"\n{case}: worst {worst} = {diff[worst]:.3e} ({diff[worst] / TOLERANCE[worst]:.1e} x tolerance)")
    assert diff[worst] > 100 * TOLERANCE[worst], _report(f"{case} went unnoticed:", diff)


def test_swapped_rotor_spin_in_reference_is_caught(seq, ours):
    """The rotor comparison also checks RotorPy's side: its opposite spin convention is seen."""
    wrong = replay_rotorpy(seq, rotor_directions=(1, 1, -1, -1))
    diff = differences(ours, wrong)
    assert diff["rotor_thrust_n"] > 100 * TOLERANCE["rotor_thrust_n"], diff


@pytest.mark.parametrize(
    ("stdin_text", "args", "message"),
    [
        ("t,f\n0,1\n", [], "expected the header"),
        (f"{INPUT_HEADER}\n0,19.62,0,0,0\n0.01,19.62,abc,0,0\n", [], "is not a finite number"),
        (f"{INPUT_HEADER}\n0,19.62,0,0,0\n0.01,19.62,0,0\n", [], "expected 5 comma-separated fields"),
        (f"{INPUT_HEADER}\n0,19.62,0,0,0\n0.01,19.62,0,0,0\n0.03,19.62,0,0,0\n", [], "evenly spaced"),
        (f"{INPUT_HEADER}\n0,45,0,0,0\n", ["--dt", "0.01"], "refuses to saturate"),
        (f"{INPUT_HEADER}\n0,19.62,0,0,0\n", [], "needs `--dt`"),
        (f"{INPUT_HEADER}\n", [], "no command rows"),
        (f"{INPUT_HEADER}\n0,19.62,0,0,0\n", ["--dt", "0.01", "--quaternion", "0,0,0,2"], "unit quaternion"),
        (f"{INPUT_HEADER}\n0,19.62,0,0,0\n", ["--dt", "0.01", "--mass", "-1"], "mass_kg"),
        (f"{INPUT_HEADER}\n0,19.62,0,0,0\n", ["--bogus", "1"], "unknown option"),
    ],
)
def test_replay_rejects_bad_input_clearly(stdin_text, args, message):
    proc = run_replay(stdin_text, args)
    assert proc.returncode in (1, 2), (proc.returncode, proc.stderr)
    assert message in proc.stderr, proc.stderr
    assert "panicked" not in proc.stderr, proc.stderr
