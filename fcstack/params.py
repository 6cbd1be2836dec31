"""Vehicle, gains and scenario files: TOML in, frozen dataclasses out, validated once.

Every error is a ``ConfigError`` whose message names the file and the key, so the CLI can print it on
one line and exit with status 2.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from fcstack.types import Vec3

SCENARIO_NAMES = ("hover", "case-a", "case-b", "case-b-clean", "case-b-noise", "circle")
GAINS_NAMES = {"paper": "gains.toml", "tracking": "gains-tracking.toml"}  # built-in gain sets by name
TRAJECTORY_KINDS = ("hover", "spiral", "pitch-sine")


class ConfigError(ValueError):
    """A parameter file is missing, unreadable or holds a bad value."""


@dataclass(frozen=True, slots=True)
class Vehicle:
    name: str
    mass_kg: float
    gravity_m_s2: float
    jxx: float
    jyy: float
    jzz: float
    jxz: float
    kt: float  # N/(rad/s)^2
    kd: float  # N m/(rad/s)^2
    diagonal_m: float
    rotor_inertia_kg_m2: float
    omega_max_rad_s: float
    motor_zeta: float
    motor_wn_rad_s: float
    cdv: float  # N s^2/m^2
    source_text: str = field(default="", repr=False, compare=False)

    @property
    def hover_omega_rad_s(self) -> float:
        return math.sqrt(self.mass_kg * self.gravity_m_s2 / (4.0 * self.kt))


@dataclass(frozen=True, slots=True)
class LoopGains:
    """Bandwidth and damping per channel of one sub-loop (eq. 34)."""

    wn_rad_s: Vec3
    zeta: Vec3

    @property
    def alpha1(self) -> Vec3:
        w = self.wn_rad_s
        return (w[0] * w[0], w[1] * w[1], w[2] * w[2])

    @property
    def alpha2(self) -> Vec3:
        w, z = self.wn_rad_s, self.zeta
        return (2.0 * z[0] * w[0], 2.0 * z[1] * w[1], 2.0 * z[2] * w[2])


@dataclass(frozen=True, slots=True)
class Gains:
    structure: str  # "improved" | "traditional"
    position_outer: LoopGains
    position_inner: LoopGains
    attitude_outer: LoopGains
    attitude_inner: LoopGains
    diff_position_wn: float
    diff_velocity_wn: float
    diff_quaternion_wn: float
    diff_rate_wn: float
    diff_zeta: float
    heading_min_speed_m_s: float
    analytic_reference_derivatives: bool
    attitude_gains_body_axes: bool = True
    name: str = "gains"
    source_text: str = field(default="", repr=False, compare=False)


@dataclass(frozen=True, slots=True)
class Pulse:
    kind: str  # "force_earth" (N, NED) | "moment_body" (N m, FRD)
    value: Vec3
    start_s: float
    duration_s: float


@dataclass(frozen=True, slots=True)
class Noise:
    """First-order Gauss-Markov navigation errors; sigmas default to the paper's section 4.2 accuracies."""

    enabled: bool = False
    seed: int = 0
    horizontal_m: float = 2.0
    vertical_m: float = 0.8
    velocity_m_s: float = 0.1
    roll_pitch_rad: float = math.radians(0.5)
    yaw_rad: float = math.radians(1.0)
    rate_rad_s: float = 0.005
    position_tau_s: float = 30.0
    velocity_tau_s: float = 2.0
    attitude_tau_s: float = 10.0
    rate_tau_s: float = 0.0  # 0: white


@dataclass(frozen=True, slots=True)
class Trajectory:
    kind: str
    params: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True, slots=True)
class Scenario:
    name: str
    description: str
    duration_s: float
    mode: str  # "position" | "attitude"
    trajectory: Trajectory
    control_hz: int
    physics_hz: int
    init_pos_ned_m: Vec3
    init_vel_ned_m_s: Vec3
    init_euler_rad: Vec3
    init_omega_body_rad_s: Vec3
    init_motors: str  # "hover" | "thrust" | "zero"
    delay_position_s: float
    delay_velocity_s: float
    delay_attitude_s: float
    delay_rate_s: float
    pulses: tuple[Pulse, ...]
    noise: Noise
    structure: str | None
    source_text: str = field(default="", repr=False, compare=False)

    @property
    def control_period_s(self) -> float:
        return 1.0 / self.control_hz

    @property
    def substeps(self) -> int:
        return self.physics_hz // self.control_hz


# --- reading -----------------------------------------------------------------------------------------


class _Table:
    """A TOML table that remembers which keys were read, so unknown ones can be reported."""

    def __init__(self, data: dict[str, Any], where: str, path: str):
        self.data, self.where, self.path, self.used = data, where, path, set()

    def _name(self, key: str) -> str:
        return f"{self.where}.{key}" if self.where else key

    def err(self, key: str, msg: str) -> ConfigError:
        return ConfigError(f"{self.path}: {self._name(key)}: {msg}")

    def get(self, key: str, default: Any = ...) -> Any:
        self.used.add(key)
        if key not in self.data:
            if default is ...:
                raise ConfigError(f"{self.path}: missing key {self._name(key)}")
            return default
        return self.data[key]

    def number(self, key: str, default: Any = ..., positive=False, nonneg=False) -> float:
        v = self.get(key, default)
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise self.err(key, f"expected a number, got {v!r}")
        v = float(v)
        if not math.isfinite(v):
            raise self.err(key, "must be finite")
        if positive and v <= 0.0:
            raise self.err(key, f"must be > 0, got {v:g}")
        if nonneg and v < 0.0:
            raise self.err(key, f"must be >= 0, got {v:g}")
        return v

    def integer(self, key: str, default: Any = ..., positive=False) -> int:
        v = self.get(key, default)
        if isinstance(v, bool) or not isinstance(v, int):
            raise self.err(key, f"expected a whole number, got {v!r}")
        if positive and v <= 0:
            raise self.err(key, f"must be > 0, got {v}")
        return v

    def string(self, key: str, default: Any = ..., choices: tuple[str, ...] | None = None) -> str:
        v = self.get(key, default)
        if not isinstance(v, str):
            raise self.err(key, f"expected a string, got {v!r}")
        if choices is not None and v not in choices:
            raise self.err(key, f"must be one of {', '.join(choices)}; got {v!r}")
        return v

    def boolean(self, key: str, default: Any = ...) -> bool:
        v = self.get(key, default)
        if not isinstance(v, bool):
            raise self.err(key, f"expected true or false, got {v!r}")
        return v

    def vec3(self, key: str, default: Any = ..., positive=False) -> Vec3:
        v = self.get(key, default)
        if not isinstance(v, list | tuple) or len(v) != 3:
            raise self.err(key, f"expected a list of 3 numbers, got {v!r}")
        out = []
        for x in v:
            if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
                raise self.err(key, f"expected a list of 3 finite numbers, got {v!r}")
            if positive and x <= 0:
                raise self.err(key, f"every entry must be > 0, got {v!r}")
            out.append(float(x))
        return (out[0], out[1], out[2])

    def table(self, key: str, optional=False) -> _Table:
        v = self.get(key, {} if optional else ...)
        if not isinstance(v, dict):
            raise self.err(key, "expected a table")
        return _Table(v, self._name(key), self.path)

    def done(self) -> None:
        extra = sorted(set(self.data) - self.used)
        if extra:
            raise ConfigError(f"{self.path}: unknown key {self._name(extra[0])}")


def _read(path: str | Path | None, default_name: str, text: str | None = None,
          label: str = "") -> tuple[dict[str, Any], str, str]:
    if text is not None:
        label = label or "<text>"
    elif path is None:
        text = resources.files("fcstack.data").joinpath(default_name).read_text()
        label = f"<built-in {default_name}>"
    else:
        p = Path(path)
        try:
            text = p.read_text()
        except FileNotFoundError:
            raise ConfigError(f"{p}: no such file") from None
        except (OSError, UnicodeDecodeError) as e:
            raise ConfigError(f"{p}: cannot read: {e}") from None
        label = str(p)
    try:
        return tomllib.loads(text), text, label
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{label}: not valid TOML: {e}") from None


def load_vehicle(path: str | Path | None = None, *, text: str | None = None, label: str = "") -> Vehicle:
    """From ``path``, or from TOML ``text`` (e.g. a log's attachment), or the built-in file."""
    data, text, label = _read(path, "vehicle.toml", text, label)
    top = _Table(data, "", label)
    inertia, rotor, drag = top.table("inertia_kg_m2"), top.table("rotor"), top.table("drag")
    v = Vehicle(
        name=top.string("name", "vehicle"),
        mass_kg=top.number("mass_kg", positive=True),
        gravity_m_s2=top.number("gravity_m_s2", positive=True),
        jxx=inertia.number("jxx", positive=True),
        jyy=inertia.number("jyy", positive=True),
        jzz=inertia.number("jzz", positive=True),
        jxz=inertia.number("jxz", 0.0),
        kt=rotor.number("kt_n_s2", positive=True),
        kd=rotor.number("kd_n_m_s2", positive=True),
        diagonal_m=rotor.number("diagonal_m", positive=True),
        rotor_inertia_kg_m2=rotor.number("inertia_kg_m2", nonneg=True),
        omega_max_rad_s=rotor.number("omega_max_rad_s", positive=True),
        motor_zeta=rotor.number("motor_zeta", positive=True),
        motor_wn_rad_s=rotor.number("motor_wn_rad_s", positive=True),
        cdv=drag.number("cdv_n_s2_m2", nonneg=True),
        source_text=text,
    )
    for t in (inertia, rotor, drag, top):
        t.done()
    if v.jxz * v.jxz >= v.jxx * v.jzz:
        raise ConfigError(f"{label}: inertia_kg_m2: jxz^2 must be < jxx jzz (positive definite)")
    if v.hover_omega_rad_s >= v.omega_max_rad_s:
        raise ConfigError(f"{label}: rotor.omega_max_rad_s: {v.omega_max_rad_s:g} cannot hover this mass")
    return v


def _loop(t: _Table, key: str) -> LoopGains:
    sub = t.table(key)
    g = LoopGains(wn_rad_s=sub.vec3("wn_rad_s", positive=True), zeta=sub.vec3("zeta", positive=True))
    sub.done()
    return g


def load_gains(path: str | Path | None = None, *, text: str | None = None, label: str = "") -> Gains:
    """From ``path`` (a file, or a built-in set by name: see GAINS_NAMES), or from TOML ``text`` (e.g. a
    log's attachment), or the built-in paper set."""
    default = "gains.toml"
    if text is None and path is not None and str(path) in GAINS_NAMES and not Path(path).exists():
        path, default = None, GAINS_NAMES[str(path)]
    data, text, label = _read(path, default, text, label)
    top = _Table(data, "", label)
    pos, att = top.table("position"), top.table("attitude")
    diff, opt = top.table("differentiator"), top.table("options", optional=True)
    g = Gains(
        structure=top.string("structure", "improved", ("improved", "traditional")),
        position_outer=_loop(pos, "outer"),
        position_inner=_loop(pos, "inner"),
        attitude_outer=_loop(att, "outer"),
        attitude_inner=_loop(att, "inner"),
        diff_position_wn=diff.number("position_wn_rad_s", positive=True),
        diff_velocity_wn=diff.number("velocity_wn_rad_s", positive=True),
        diff_quaternion_wn=diff.number("quaternion_wn_rad_s", positive=True),
        diff_rate_wn=diff.number("rate_wn_rad_s", positive=True),
        diff_zeta=diff.number("zeta", positive=True),
        heading_min_speed_m_s=opt.number("heading_min_speed_m_s", 0.05, nonneg=True),
        analytic_reference_derivatives=opt.boolean("analytic_reference_derivatives", False),
        attitude_gains_body_axes=opt.boolean("attitude_gains_body_axes", True),
        name=top.string("name", "gains"),
        source_text=text,
    )
    for t in (pos, att, diff, opt, top):
        t.done()
    return g


_TRAJ_KEYS = {
    "hover": {"pos_ned_m": None, "yaw_rad": 0.0},
    "spiral": {"radius_m": 10.6, "rate_rad_s": 0.25, "climb_m_s": 0.2, "ramp_s": 10.0},
    "pitch-sine": {
        "pitch_offset_rad": math.pi / 2,
        "amplitude_rad": 0.2,
        "frequency_rad_s": 0.8,
        "thrust_n": 28.0,
    },
}


def parse_trajectory(t: _Table) -> Trajectory:
    kind = t.string("kind", choices=TRAJECTORY_KINDS)
    params: dict[str, Any] = {}
    for key, default in _TRAJ_KEYS[kind].items():
        if key == "pos_ned_m":
            params[key] = t.vec3(key, (0.0, 0.0, 0.0))
        else:
            params[key] = t.number(key, default, positive=key in ("radius_m", "ramp_s", "thrust_n"))
    t.done()
    return Trajectory(kind=kind, params=params)


def load_trajectory(name_or_path: str) -> Trajectory:
    """A trajectory by name (``hover``, ``spiral``) or from a TOML file with a [trajectory] table."""
    if name_or_path in ("hover", "spiral"):
        return Trajectory(kind=name_or_path, params=dict(_default_params(name_or_path)))
    data, _, label = _read(name_or_path, "")
    top = _Table(data, "", label)
    tr = parse_trajectory(top.table("trajectory"))
    top.done()
    return tr


def _default_params(kind: str) -> dict[str, Any]:
    return {k: ((0.0, 0.0, 0.0) if v is None else v) for k, v in _TRAJ_KEYS[kind].items()}


def load_scenario(name_or_path: str | Path | None = None) -> Scenario:
    """A scenario by name (see SCENARIO_NAMES) or from a file; the default is ``hover``."""
    name_or_path = "hover" if name_or_path is None else str(name_or_path)
    if name_or_path in SCENARIO_NAMES:
        data, text, label = _read(None, f"scenarios/{name_or_path}.toml")
    elif name_or_path.endswith(".toml") or Path(name_or_path).exists():
        data, text, label = _read(name_or_path, "")
    else:
        raise ConfigError(
            f"unknown scenario {name_or_path!r}: use one of {', '.join(SCENARIO_NAMES)} or a .toml file"
        )
    top = _Table(data, "", label)
    rates = top.table("rates", optional=True)
    init = top.table("initial", optional=True)
    delays = top.table("delays_s", optional=True)
    noise_t = top.table("noise", optional=True)
    control_hz = rates.integer("control_hz", 250, positive=True)
    physics_hz = rates.integer("physics_hz", 1000, positive=True)
    if physics_hz % control_hz:
        raise rates.err("control_hz", f"{control_hz} Hz does not divide physics_hz {physics_hz} Hz")
    if 1000 % control_hz:
        raise rates.err("control_hz", f"{control_hz} Hz is not a whole number of milliseconds per period")
    d = Noise()
    noise = Noise(
        enabled=noise_t.boolean("enabled", False),
        seed=noise_t.integer("seed", 0),
        horizontal_m=noise_t.number("horizontal_m", d.horizontal_m, nonneg=True),
        vertical_m=noise_t.number("vertical_m", d.vertical_m, nonneg=True),
        velocity_m_s=noise_t.number("velocity_m_s", d.velocity_m_s, nonneg=True),
        roll_pitch_rad=noise_t.number("roll_pitch_rad", d.roll_pitch_rad, nonneg=True),
        yaw_rad=noise_t.number("yaw_rad", d.yaw_rad, nonneg=True),
        rate_rad_s=noise_t.number("rate_rad_s", d.rate_rad_s, nonneg=True),
        position_tau_s=noise_t.number("position_tau_s", d.position_tau_s, nonneg=True),
        velocity_tau_s=noise_t.number("velocity_tau_s", d.velocity_tau_s, nonneg=True),
        attitude_tau_s=noise_t.number("attitude_tau_s", d.attitude_tau_s, nonneg=True),
        rate_tau_s=noise_t.number("rate_tau_s", d.rate_tau_s, nonneg=True),
    )
    pulses_raw = top.get("pulse", [])
    if not isinstance(pulses_raw, list):
        raise top.err("pulse", "expected an array of tables [[pulse]]")
    pulses = []
    for i, p in enumerate(pulses_raw):
        pt = _Table(p, f"pulse[{i}]", label)
        pulses.append(
            Pulse(
                kind=pt.string("kind", choices=("force_earth", "moment_body")),
                value=pt.vec3("value"),
                start_s=pt.number("start_s", nonneg=True),
                duration_s=pt.number("duration_s", positive=True),
            )
        )
        pt.done()
    mode = top.string("mode", "position", ("position", "attitude"))
    sc = Scenario(
        name=top.string("name", Path(label).stem),
        description=top.string("description", ""),
        duration_s=top.number("duration_s", positive=True),
        mode=mode,
        trajectory=parse_trajectory(top.table("trajectory")),
        control_hz=control_hz,
        physics_hz=physics_hz,
        init_pos_ned_m=init.vec3("pos_ned_m", (0.0, 0.0, 0.0)),
        init_vel_ned_m_s=init.vec3("vel_ned_m_s", (0.0, 0.0, 0.0)),
        init_euler_rad=init.vec3("euler_rad", (0.0, 0.0, 0.0)),
        init_omega_body_rad_s=init.vec3("omega_body_rad_s", (0.0, 0.0, 0.0)),
        init_motors=init.string("motors", "hover", ("hover", "thrust", "zero")),
        delay_position_s=delays.number("position", 0.0, nonneg=True),
        delay_velocity_s=delays.number("velocity", 0.0, nonneg=True),
        delay_attitude_s=delays.number("attitude", 0.0, nonneg=True),
        delay_rate_s=delays.number("rate", 0.0, nonneg=True),
        pulses=tuple(pulses),
        noise=noise,
        structure=top.get("structure", None),
        source_text=text,
    )
    if sc.structure not in (None, "improved", "traditional"):
        raise top.err("structure", "must be improved or traditional")
    if mode == "attitude" and sc.trajectory.kind != "pitch-sine":
        raise top.err("trajectory", "attitude mode needs kind = \"pitch-sine\"")
    if mode == "position" and sc.trajectory.kind == "pitch-sine":
        raise top.err("trajectory", "pitch-sine is an attitude trajectory: set mode = \"attitude\"")
    for t in (rates, init, delays, noise_t, top):
        t.done()
    return sc
