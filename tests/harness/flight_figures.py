"""Pairing odometry with references by stamp, and the tracking figures computed
from the pairs the way the Rust core computes them.

The one Python home of these figures: the rclpy harness (quadharness.py and the
test_*.py files) and the container check (docker/check_flight.py) both use it, so
"computed in Python from the messages" means one definition, and that definition
is quad_sim's (crates/quad-sim/src/sim.rs):

- `MetricsRecorder` is a port of `quad_sim::MetricsRecorder`: the same sums, in
  the same order, with the same comparisons on the same f64 step times
  (t = k * dt), so a series with Rust's errors gives Rust's figures bit for bit.
  `error_norm` and `tilt_from_quaternion` repeat nalgebra's arithmetic for the
  same reason. The settings (`metrics.transient_s`, `recovery_band_m`,
  `steady_state_window_s`, `divergence_error_m`, the wind's onset) come from the
  scenario YAML, as quad_sim reads them (`load_scenario`).
- `pair_by_stamp` pairs the messages (anything with the fields of
  nav_msgs/Odometry and quadrotor_msgs/TrajectoryReference: rclpy's message
  objects, as `deserialize_message` returns them) on the step grid of their
  stamps; `build_track` insists on every step, `Pairing.track` takes what came.
- `read_quadsim_csv` reads the CSV time series of `quadsim` and of the plant
  (columns by name: `CSV_COLUMNS` in crates/quad-sim/src/record/samples.rs;
  both write through `quad_sim::record::CsvSink`).

No DDS and no rclpy here (tests/harness/test_flight_figures.py checks it against
hand-computed series and against `quadsim`'s metrics.json).
"""

from __future__ import annotations

import csv
import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Optional, Sequence

import numpy as np

Vec3 = tuple[float, float, float]

NS_PER_S = 1_000_000_000


# --------------------------------------------------------------------------------
# the scenario's settings
# --------------------------------------------------------------------------------


@dataclass(frozen=True)
class MetricsParams:
    """quad_sim's `MetricsParams` (crates/quad-sim/src/scenario.rs), with its defaults."""

    transient_s: float = 5.0
    recovery_band_m: float = 0.1
    steady_state_window_s: float = 5.0
    divergence_error_m: float = 10.0
    lost_track_error_m: float = 1.0
    lost_track_time_s: float = 5.0


@dataclass(frozen=True)
class Scenario:
    """What the figures need of a scenario: its step, length, the wind's onset
    (None: no disturbance with a start) and the metrics settings."""

    name: str
    dt_s: float
    duration_s: float
    onset_s: Optional[float]
    metrics: MetricsParams = MetricsParams()

    @property
    def steps(self) -> int:
        """Steps of a whole run, as `Scenario::steps` (Rust rounds half away from zero)."""
        return round_half_away(self.duration_s / self.dt_s)

    @property
    def step_ns(self) -> int:
        """One step in nanoseconds: the stamps of step k are k * step_ns."""
        return round_half_away(self.dt_s * NS_PER_S)

    def with_duration(self, duration_s: float) -> "Scenario":
        """The same scenario flown for `duration_s` (a plant's `duration_s` parameter,
        `quadsim --duration-s`): the steady-state window and the recovery's end move."""
        return dataclasses.replace(self, duration_s=duration_s)


def round_half_away(x: float) -> int:
    """Rust's `f64::round` (Python's `round` goes to even on halves)."""
    return int(math.copysign(math.floor(abs(x) + 0.5), x))


def wind_onset_s(wind: Optional[dict[str, Any]]) -> Optional[float]:
    """`WindModel::onset_s` of the wind section (crates/quad-model/src/wind.rs):
    still air has none, a constant wind starts at 0, the others at `onset_s`."""
    model = (wind or {}).get("model", "none")
    if model == "none":
        return None
    if model == "constant":
        return 0.0
    if model in ("step", "gust", "turbulence"):
        return float(wind["onset_s"])
    raise ValueError(f"unknown wind model {model!r}")


def scenario_from_dict(data: dict[str, Any]) -> Scenario:
    """A scenario from the parsed YAML of a scenario file."""
    known = {f.name for f in dataclasses.fields(MetricsParams)}
    metrics = data.get("metrics") or {}
    unknown = set(metrics) - known
    if unknown:
        raise ValueError(f"unknown metrics settings {sorted(unknown)} (quad_sim denies them too)")
    return Scenario(
        name=str(data["name"]),
        dt_s=float(data["dt_s"]),
        duration_s=float(data["duration_s"]),
        onset_s=wind_onset_s(data.get("wind")),
        metrics=MetricsParams(**{k: float(v) for k, v in metrics.items()}),
    )


def load_scenario(path: str | Path) -> Scenario:
    """The settings of a scenario file (config/scenarios/*.yaml)."""
    import yaml  # only here: the rest of the module needs no YAML

    with open(path, encoding="utf-8") as f:
        return scenario_from_dict(yaml.safe_load(f))


# --------------------------------------------------------------------------------
# stamps, and the per-step quantities as the Rust core computes them
# --------------------------------------------------------------------------------


def stamp_ns(header_or_time: Any) -> int:
    """A header's (or a builtin_interfaces/Time's) stamp in nanoseconds."""
    t = getattr(header_or_time, "stamp", header_or_time)
    return t.sec * NS_PER_S + t.nanosec


class OffGrid(ValueError):
    """A stamp that is not a whole number of steps: the nodes stamp k * dt exactly,
    so such a message did not come from the flight."""


def step_of(ns: int, step_ns: int) -> int:
    """The step index of a stamp."""
    k, rest = divmod(ns, step_ns)
    if rest:
        raise OffGrid(f"stamp {ns} ns is not on the {step_ns} ns step grid")
    return k


def error_norm(reference: Sequence[float], position: Sequence[float]) -> float:
    """|reference - position| in nalgebra's order of operations (`Vector3::norm`:
    ((x*x + y*y) + z*z).sqrt()), so the errors, and the sums of them, are Rust's."""
    dx = reference[0] - position[0]
    dy = reference[1] - position[1]
    dz = reference[2] - position[2]
    return math.sqrt(dx * dx + dy * dy + dz * dz)


def tilt_from_quaternion(x: float, y: float, z: float, w: float) -> float:
    """Angle between body z and world z, as quad_model's `tilt_rad`: the z component
    of q * (0, 0, 1), worked out as nalgebra does (v + w t + u x t, t = 2 u x v),
    clamped, acos. (w drops out: the z component of t is 0.)"""
    del z, w  # the z component of the rotated unit z depends on x and y only
    body_z_z = 0.0 + (x * (-2.0 * x) - y * (2.0 * y)) + 1.0
    return math.acos(max(-1.0, min(1.0, body_z_z)))


def tilt_from_euler(roll_rad: float, pitch_rad: float) -> float:
    """The same tilt from ZYX Euler angles (the CSV's attitude): R[2,2] = cos(roll)
    cos(pitch). Agrees with the quaternion form to rounding (1e-15), not bit for bit."""
    return math.acos(max(-1.0, min(1.0, math.cos(roll_rad) * math.cos(pitch_rad))))


# --------------------------------------------------------------------------------
# pairing
# --------------------------------------------------------------------------------


@dataclass(frozen=True)
class OdometryStep:
    """What the figures need of one odometry message."""

    position_m: Vec3
    tilt_rad: float


class PairingError(AssertionError):
    """The messages do not make a whole flight (a step missing, or two different
    messages for one step). An AssertionError: the harness reports it as a failure."""


@dataclass
class Pairing:
    """Odometry and references by step (the first message of each step is kept), and
    the steps for which a later message differed from the first."""

    odometry: dict[int, OdometryStep]
    references: dict[int, Vec3]
    odometry_conflicts: list[int]
    reference_conflicts: list[int]
    dt_s: float

    def paired_steps(self, steps: int) -> list[int]:
        """Steps 0..steps-1 that have both an odometry and a reference, in order."""
        return [k for k in sorted(self.odometry) if 0 <= k < steps and k in self.references]

    def missing(self, steps: int) -> tuple[list[int], list[int]]:
        """(steps without odometry, steps without a reference) in 0..steps-1."""
        return ([k for k in range(steps) if k not in self.odometry],
                [k for k in range(steps) if k not in self.references])

    def track(self, steps: int) -> "Track":
        """The paired steps of 0..steps-1 (gaps allowed)."""
        ks = self.paired_steps(steps)
        return Track.from_steps(
            ks, self.dt_s,
            [self.odometry[k].position_m for k in ks],
            [self.references[k] for k in ks],
            [self.odometry[k].tilt_rad for k in ks],
        )


def pair_by_stamp(odometry: Iterable[Any], references: Iterable[Any], dt_s: float) -> Pairing:
    """Pairs nav_msgs/Odometry and quadrotor_msgs/TrajectoryReference messages by the
    step of their stamps. Repeats are expected (the lock-step plant re-sends its
    odometry while it waits, the reference node re-sends its window): the first
    message of a step is kept, and a repeat that differs from it is counted."""
    step_ns = round_half_away(dt_s * NS_PER_S)
    odom: dict[int, OdometryStep] = {}
    odom_conflicts: list[int] = []
    for msg in odometry:
        k = step_of(stamp_ns(msg.header), step_ns)
        p, o = msg.pose.pose.position, msg.pose.pose.orientation
        value = OdometryStep((p.x, p.y, p.z), tilt_from_quaternion(o.x, o.y, o.z, o.w))
        if k not in odom:
            odom[k] = value
        elif odom[k] != value:
            odom_conflicts.append(k)
    refs: dict[int, Vec3] = {}
    ref_conflicts: list[int] = []
    for msg in references:
        k = step_of(stamp_ns(msg.header), step_ns)
        value = (msg.position.x, msg.position.y, msg.position.z)
        if k not in refs:
            refs[k] = value
        elif refs[k] != value:
            ref_conflicts.append(k)
    return Pairing(odom, refs, odom_conflicts, ref_conflicts, dt_s)


def build_track(odometry: Iterable[Any], references: Iterable[Any], steps: int, dt_s: float) -> "Track":
    """Every step 0..steps-1 of a flight, each with exactly one odometry and one
    reference (repeats identical): PairingError otherwise."""
    pairing = pair_by_stamp(odometry, references, dt_s)
    if pairing.odometry_conflicts or pairing.reference_conflicts:
        raise PairingError(f"two different messages for one step: odometry at steps "
                           f"{pairing.odometry_conflicts[:5]}, references at {pairing.reference_conflicts[:5]}")
    missing_odom, missing_ref = pairing.missing(steps)
    if missing_odom or missing_ref:
        raise PairingError(
            f"not every step was received: {len(missing_odom)} odometry steps missing "
            f"(first {missing_odom[:5]}), {len(missing_ref)} reference steps missing (first {missing_ref[:5]})")
    return pairing.track(steps)


# --------------------------------------------------------------------------------
# a track and its figures
# --------------------------------------------------------------------------------


#: The limit columns of quadsim's CSV (and quad_sim's `BindingLimits`), in the
#: order of the `*_fraction` keys of metrics.json.
LIMITS = ("rotor_floor", "rotor_ceiling", "tilt_limit", "thrust_boost_cap")


@dataclass(frozen=True)
class Track:
    """Position, reference and tilt at some steps (in step order), as arrays for
    the tests' masks; `saturated` only where the source has it (quadsim's CSV,
    not the messages)."""

    steps: np.ndarray  # int, (n,)
    t_s: np.ndarray  # k * dt_s, (n,)
    position_m: np.ndarray  # (n, 3)
    reference_m: np.ndarray  # (n, 3)
    tilt_rad: np.ndarray  # (n,)
    dt_s: float
    saturated: Optional[np.ndarray] = None  # bool, (n,)
    #: Which limits bound, per step: (n, 4) bool, columns LIMITS; only with `saturated`.
    limits: Optional[np.ndarray] = None

    @staticmethod
    def from_steps(steps: Sequence[int], dt_s: float, positions: Sequence[Vec3], references: Sequence[Vec3],
                   tilts: Sequence[float], saturated: Optional[Sequence[bool]] = None,
                   limits: Optional[Sequence[Sequence[bool]]] = None) -> "Track":
        ks = np.asarray(steps, dtype=np.int64)
        return Track(
            steps=ks,
            # float(k) * dt, one multiplication: the f64 `k as f64 * dt` of the Rust loop
            t_s=ks.astype(np.float64) * dt_s,
            position_m=np.asarray(positions, dtype=np.float64).reshape(-1, 3),
            reference_m=np.asarray(references, dtype=np.float64).reshape(-1, 3),
            tilt_rad=np.asarray(tilts, dtype=np.float64),
            dt_s=dt_s,
            saturated=None if saturated is None else np.asarray(saturated, dtype=bool),
            limits=None if limits is None else np.asarray(limits, dtype=bool).reshape(-1, len(LIMITS)),
        )

    def __len__(self) -> int:
        return len(self.steps)

    @property
    def error_m(self) -> np.ndarray:
        """|reference - position| per step, in `error_norm`'s order of operations
        (element-wise IEEE arithmetic: the same values as the scalar form)."""
        d = self.reference_m - self.position_m
        return np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2])

    def errors_by_step(self) -> dict[int, float]:
        return dict(zip(self.steps.tolist(), self.error_m.tolist()))


@dataclass(frozen=True)
class Metrics:
    """quad_sim's `Metrics`, under the keys of metrics.json. None where Rust has
    None, and where it has NaN (no sample in the window: metrics.json writes null)."""

    rmse_m: Optional[float]
    rmse_before_disturbance_m: Optional[float]
    rmse_after_disturbance_m: Optional[float]
    max_error_after_disturbance_m: Optional[float]
    recovery_time_s: Optional[float]
    steady_state_error_m: Optional[float]
    max_tilt_rad: float
    #: None when the series does not say which steps saturated (messages do not).
    saturation_fraction: Optional[float]
    #: The share of each limit (None as `saturation_fraction`).
    rotor_floor_fraction: Optional[float]
    rotor_ceiling_fraction: Optional[float]
    tilt_limit_fraction: Optional[float]
    thrust_boost_cap_fraction: Optional[float]
    diverged: bool
    #: The error stayed above `lost_track_error_m` for `lost_track_time_s` after the transient.
    lost_track: bool
    steps: int

    def as_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


class MetricsRecorder:
    """A port of `quad_sim::MetricsRecorder`: fed one step at a time, in order."""

    def __init__(self, scenario: Scenario):
        self.params = scenario.metrics
        self.onset_s = scenario.onset_s
        self.dt_s = scenario.dt_s
        self.duration_s = scenario.duration_s
        self.steady_from_s = scenario.duration_s - scenario.metrics.steady_state_window_s
        self.sum_sq_all = self.sum_sq_before = self.sum_sq_after = self.sum_steady = 0.0
        self.n_all = self.n_before = self.n_after = self.n_steady = 0
        self.max_after = 0.0
        self.max_tilt = 0.0
        self.last_outside_band_s: Optional[float] = None
        self.saturated_steps = 0
        self.limit_steps = [0] * len(LIMITS)
        self.steps_outside_track = 0
        self.lost_track = False

    def diverges(self, position_m: Sequence[float], tilt_rad: float, error_m: float) -> bool:
        """`MetricsRecorder::diverges` on what a message carries: non-finite position
        or attitude, tilted past 90 degrees, or farther than the divergence bound."""
        return (not all(math.isfinite(v) for v in (*position_m, tilt_rad))
                or tilt_rad > math.pi / 2
                or not error_m <= self.params.divergence_error_m)

    def record(self, t_s: float, error_m: float, tilt_rad: float, saturated: bool = False,
               limits: Sequence[bool] = (False,) * len(LIMITS)) -> None:
        e2 = error_m * error_m
        if tilt_rad > self.max_tilt:  # f64::max
            self.max_tilt = tilt_rad
        self.saturated_steps += int(saturated)
        for i, bound in enumerate(limits):
            self.limit_steps[i] += int(bound)
        if t_s >= self.steady_from_s:
            self.sum_steady += error_m
            self.n_steady += 1
        after_onset = self.onset_s is not None and t_s >= self.onset_s
        if after_onset:
            self.sum_sq_after += e2
            self.n_after += 1
            if error_m > self.max_after:
                self.max_after = error_m
            if error_m > self.params.recovery_band_m:
                self.last_outside_band_s = t_s
        if t_s >= self.params.transient_s:
            self.sum_sq_all += e2
            self.n_all += 1
            if not after_onset:
                self.sum_sq_before += e2
                self.n_before += 1
            # counted in steps, as Rust does
            if error_m > self.params.lost_track_error_m:
                self.steps_outside_track += 1
                if self.steps_outside_track * self.dt_s >= self.params.lost_track_time_s - 0.5 * self.dt_s:
                    self.lost_track = True
            else:
                self.steps_outside_track = 0

    def recovery_time_s(self, diverged: bool) -> Optional[float]:
        """From the onset until the error stays inside the band; None when it is
        still outside at the last step of the run, or without an onset."""
        if self.onset_s is None or diverged or self.n_after == 0:
            return None
        last = self.last_outside_band_s
        if last is None:
            return 0.0
        if last + self.dt_s >= self.duration_s - 0.5 * self.dt_s:
            return None
        return last + self.dt_s - self.onset_s

    def finish(self, steps: int, diverged: bool, saturation_known: bool = True) -> Metrics:
        def rms(total: float, n: int) -> Optional[float]:
            return math.sqrt(total / n) if n > 0 else None

        def fraction(n: int) -> Optional[float]:
            return (n / steps if steps > 0 else 0.0) if saturation_known else None

        return Metrics(
            rmse_m=rms(self.sum_sq_all, self.n_all),
            rmse_before_disturbance_m=rms(self.sum_sq_before, self.n_before),
            rmse_after_disturbance_m=rms(self.sum_sq_after, self.n_after),
            max_error_after_disturbance_m=self.max_after if self.n_after > 0 else None,
            recovery_time_s=self.recovery_time_s(diverged),
            steady_state_error_m=self.sum_steady / self.n_steady if self.n_steady > 0 else None,
            max_tilt_rad=self.max_tilt,
            saturation_fraction=fraction(self.saturated_steps),
            rotor_floor_fraction=fraction(self.limit_steps[0]),
            rotor_ceiling_fraction=fraction(self.limit_steps[1]),
            tilt_limit_fraction=fraction(self.limit_steps[2]),
            thrust_boost_cap_fraction=fraction(self.limit_steps[3]),
            diverged=diverged,
            lost_track=self.lost_track,
            steps=steps,
        )


def tracking_figures(track: Track, scenario: Scenario) -> Metrics:
    """The figures of a track, as quad_sim's loop records them: step by step in
    order, stopping (diverged) at the first step that diverges."""
    recorder = MetricsRecorder(scenario)
    saturated = track.saturated.tolist() if track.saturated is not None else [False] * len(track)
    limits = track.limits.tolist() if track.limits is not None else [[False] * len(LIMITS)] * len(track)
    done, diverged = 0, False
    for t, p, e, tilt, sat, bound in zip(track.t_s.tolist(), track.position_m.tolist(), track.error_m.tolist(),
                                         track.tilt_rad.tolist(), saturated, limits):
        if recorder.diverges(p, tilt, e):
            diverged = True
            break
        recorder.record(t, e, tilt, sat, bound)
        done += 1
    return recorder.finish(done, diverged, saturation_known=track.saturated is not None)


# --------------------------------------------------------------------------------
# after a failsafe (the container fault flights)
# --------------------------------------------------------------------------------

#: How long the error must stay inside the recovery band to count as back.
BACK_IN_BAND_HOLD_S = 2.0
#: The window after a hand-back whose largest error is reported.
AFTER_HANDBACK_S = 5.0


def settle_time_s(track: Track, after_s: float, band_m: float, hold_s: float = BACK_IN_BAND_HOLD_S) -> Optional[float]:
    """Seconds after `after_s` until the error is inside `band_m` and stays there for
    `hold_s` (a later disturbance, such as the wind step, is then not counted against
    this recovery); None if that never happens."""
    hold_steps = round_half_away(hold_s / track.dt_s)
    later = track.t_s > after_s
    ts, es = track.t_s[later].tolist(), track.error_m[later].tolist()
    run = 0
    for i, e in enumerate(es):
        run = run + 1 if e <= band_m else 0
        if run >= hold_steps:
            return ts[i - run + 1] - after_s
    return None


def hold_window_figures(pairing: Pairing, track: Track, scenario: Scenario, start_s: float,
                        end_s: Optional[float]) -> dict[str, Optional[float]]:
    """A plant failsafe from `start_s` to `end_s` (None: still on at the end): the
    largest error during it and in the 5 s after, the error at the hand-back, the
    time back inside the recovery band, and how far the position hold drifted from
    where it took over (from the odometry, paired or not)."""
    stop = end_s if end_s is not None else scenario.duration_s
    t, e = track.t_s, track.error_m
    during = e[(t >= start_s) & (t <= stop)]
    after = e[(t > end_s) & (t <= end_s + AFTER_HANDBACK_S)] if end_s is not None else e[:0]
    dt = scenario.dt_s
    held = pairing.odometry.get(round_half_away(start_s / dt))
    drift = [math.dist(held.position_m, o.position_m) for k, o in pairing.odometry.items()
             if held is not None and start_s <= k * dt <= stop]
    handback = None
    if end_s is not None:
        k_end = round_half_away(end_s / dt)
        at = np.nonzero(track.steps == k_end)[0]
        handback = float(e[at[0]]) if len(at) else None
    return {
        "from_s": start_s,
        "to_s": end_s,
        "length_s": None if end_s is None else end_s - start_s,
        "max_drift_from_hold_m": max(drift) if drift else None,
        "max_error_during_m": float(during.max()) if len(during) else None,
        "max_error_5s_after_m": float(after.max()) if len(after) else None,
        "error_at_handback_m": handback,
        "back_inside_band_after_s": None if end_s is None else settle_time_s(
            track, end_s, scenario.metrics.recovery_band_m),
    }


# --------------------------------------------------------------------------------
# quadsim's CSV
# --------------------------------------------------------------------------------


def read_quadsim_csv(path: str | Path, dt_s: float) -> Track:
    """A CSV time series of `quadsim` or the plant (one row per recorded step;
    columns by name: t_s, ref_{x,y,z}_m, {x,y,z}_m, roll_rad, pitch_rad, saturated,
    ... as crates/quad-sim/src/record/samples.rs `CSV_COLUMNS` documents them;
    the limit columns LIMITS read as 0 where a file has none)."""
    steps, positions, references, tilts, saturated, limits = [], [], [], [], [], []
    with open(path, newline="", encoding="utf-8") as f:
        for row in csv.DictReader(f):
            steps.append(round_half_away(float(row["t_s"]) / dt_s))
            positions.append((float(row["x_m"]), float(row["y_m"]), float(row["z_m"])))
            references.append((float(row["ref_x_m"]), float(row["ref_y_m"]), float(row["ref_z_m"])))
            tilts.append(tilt_from_euler(float(row["roll_rad"]), float(row["pitch_rad"])))
            saturated.append(row["saturated"] == "1")
            limits.append([row.get(name, "0") == "1" for name in LIMITS])
    return Track.from_steps(steps, dt_s, positions, references, tilts, saturated, limits)


def max_deviation(track: Track, other: Track, first_step: int = 0) -> float:
    """Largest distance between the positions of two tracks over the steps both
    have from `first_step` on (quadsim's CSV holds every 10th step by default)."""
    common, i, j = np.intersect1d(track.steps, other.steps, assume_unique=True, return_indices=True)
    keep = common >= first_step
    if not keep.any():
        raise ValueError("the tracks have no step in common")
    d = track.position_m[i[keep]] - other.position_m[j[keep]]
    return float(np.linalg.norm(d, axis=1).max())
