"""Vehicle, gains, trajectory and scenario files: TOML in, frozen dataclasses out, validated once.

Every error is a ``ConfigError`` whose message names the file and the key, so the command line can print
it on one line and exit with status 2.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any

from fcstack.config.errors import ConfigError
from fcstack.config.files import read_input_file
from fcstack.config.table import Table, dump_toml, merged, read_toml
from fcstack.core.params import (
    Gains,
    Ground,
    GroundContact,
    LoopGains,
    MotionLimits,
    NavLimits,
    Noise,
    Pulse,
    Scenario,
    Trajectory,
    Vehicle,
)

SCENARIO_NAMES = ("hover", "case-a", "case-b", "case-b-clean", "case-b-noise", "circle", "ground")
GAINS_NAMES = {"paper": "gains.toml", "tracking": "gains-tracking.toml"}  # built-in gain sets by name
TRAJECTORY_KINDS = ("hover", "spiral", "pitch-sine", "waypoints", "csv")
CSV_MAX_BYTES = 16 << 20
_CSV_COLUMNS = {"pos_ned_m": ("x_m", "y_m", "z_m"), "vel_ned_m_s": ("vx_m_s", "vy_m_s", "vz_m_s"),
                "acc_ned_m_s2": ("ax_m_s2", "ay_m_s2", "az_m_s2")}

# Physical bounds of every vehicle, delay and noise parameter, by field name (also what a campaign may
# disperse them to).
VEHICLE_BOUNDS = {"mass_kg": (1e-3, 1e4), "gravity_m_s2": (0.1, 100.0), "jxx": (1e-7, 1e4), "jyy": (1e-7, 1e4),
                  "jzz": (1e-7, 1e4), "jxz": (-1e4, 1e4), "kt": (1e-10, 1.0), "kd": (1e-12, 1.0),
                  "diagonal_m": (1e-3, 100.0), "rotor_inertia_kg_m2": (0.0, 1.0), "omega_max_rad_s": (1.0, 1e5),
                  "motor_zeta": (1e-3, 100.0), "motor_wn_rad_s": (0.1, 1e5), "cdv": (0.0, 1e3)}
DELAY_BOUNDS_S = (0.0, 60.0)
# Bounds of the motion limits (the vehicle file's [motion] table), by field name: also what a parameter set
# from a ground station is checked against.
MOTION_BOUNDS = {"vel_xy_m_s": (0.01, 100.0), "vel_z_up_m_s": (0.01, 50.0), "vel_z_down_m_s": (0.01, 50.0),
                 "acc_xy_m_s2": (0.01, 100.0), "acc_z_m_s2": (0.01, 100.0), "jerk_m_s3": (0.01, 1e4),
                 "yaw_rate_rad_s": (0.01, 20.0), "yaw_acc_rad_s2": (0.01, 200.0), "yaw_jerk_rad_s3": (0.01, 1e4)}
_MOTION_OPTIONAL = ("yaw_acc_rad_s2", "yaw_jerk_rad_s3")  # None: they scale with the horizontal limits
FRICTION_BOUNDS = (0.0, 5.0)
NOISE_BOUNDS = {"horizontal_m": (0.0, 1e4), "vertical_m": (0.0, 1e4), "velocity_m_s": (0.0, 1e3),
                "roll_pitch_rad": (0.0, 10.0), "yaw_rad": (0.0, 10.0), "rate_rad_s": (0.0, 100.0),
                "position_tau_s": (0.0, 1e6), "velocity_tau_s": (0.0, 1e6), "attitude_tau_s": (0.0, 1e6),
                "rate_tau_s": (0.0, 1e6)}


def load_vehicle(path: str | Path | None = None, *, text: str | None = None, label: str = "") -> Vehicle:
    """From ``path``, or from TOML ``text`` (e.g. a log's attachment), or the built-in file."""
    data, text, label = read_toml(path, "vehicle.toml", text, label)
    top = Table(data, "", label)
    inertia, rotor, drag = top.table("inertia_kg_m2"), top.table("rotor"), top.table("drag")
    nav, nav_d = top.table("navigation_limits", optional=True), NavLimits()
    motion, contact = _with_builtin_defaults(top, "motion"), _with_builtin_defaults(top, "ground_contact")
    v = Vehicle(
        name=top.string("name", "vehicle"),
        mass_kg=top.number("mass_kg", positive=True, within=VEHICLE_BOUNDS["mass_kg"]),
        gravity_m_s2=top.number("gravity_m_s2", positive=True, within=VEHICLE_BOUNDS["gravity_m_s2"]),
        jxx=inertia.number("jxx", positive=True, within=VEHICLE_BOUNDS["jxx"]),
        jyy=inertia.number("jyy", positive=True, within=VEHICLE_BOUNDS["jyy"]),
        jzz=inertia.number("jzz", positive=True, within=VEHICLE_BOUNDS["jzz"]),
        jxz=inertia.number("jxz", 0.0, within=VEHICLE_BOUNDS["jxz"]),
        kt=rotor.number("kt_n_s2", positive=True, within=VEHICLE_BOUNDS["kt"]),
        kd=rotor.number("kd_n_m_s2", positive=True, within=VEHICLE_BOUNDS["kd"]),
        diagonal_m=rotor.number("diagonal_m", positive=True, within=VEHICLE_BOUNDS["diagonal_m"]),
        rotor_inertia_kg_m2=rotor.number("inertia_kg_m2", nonneg=True, within=VEHICLE_BOUNDS["rotor_inertia_kg_m2"]),
        omega_max_rad_s=rotor.number("omega_max_rad_s", positive=True, within=VEHICLE_BOUNDS["omega_max_rad_s"]),
        motor_zeta=rotor.number("motor_zeta", positive=True, within=VEHICLE_BOUNDS["motor_zeta"]),
        motor_wn_rad_s=rotor.number("motor_wn_rad_s", positive=True, within=VEHICLE_BOUNDS["motor_wn_rad_s"]),
        cdv=drag.number("cdv_n_s2_m2", nonneg=True, within=VEHICLE_BOUNDS["cdv"]),
        nav_limits=NavLimits(position_m=nav.number("position_m", nav_d.position_m, positive=True, within=(1.0, 1e7)),
                             velocity_m_s=nav.number("velocity_m_s", nav_d.velocity_m_s, positive=True, within=(0.1, 1e4)),
                             rate_rad_s=nav.number("rate_rad_s", nav_d.rate_rad_s, positive=True, within=(0.1, 1e4))),
        motion=MotionLimits(**{k: motion.number(k, positive=True, within=b) for k, b in MOTION_BOUNDS.items()
                               if k in motion.data or k not in _MOTION_OPTIONAL}),
        contact=GroundContact(friction_coeff=contact.number("friction_coeff", nonneg=True, within=FRICTION_BOUNDS)),
        source_text=text,
    )
    for t in (inertia, rotor, drag, nav, motion, contact, top):
        t.done()
    if v.jxz * v.jxz >= v.jxx * v.jzz:
        raise ConfigError(f"{label}: inertia_kg_m2: jxz^2 must be < jxx jzz (positive definite)")
    if v.hover_omega_rad_s >= v.omega_max_rad_s:
        raise ConfigError(f"{label}: rotor.omega_max_rad_s: {v.omega_max_rad_s:g} cannot hover this mass")
    return v


def _with_builtin_defaults(top: Table, key: str) -> Table:
    """The file's optional table ``key`` over the built-in vehicle file's: the defaults live there, once."""
    builtin = read_toml(None, "vehicle.toml")[0][key]
    own = top.table(key, optional=True)
    return Table(merged(builtin, own.data), own.where, own.path)


def _loop(t: Table, key: str) -> LoopGains:
    sub = t.table(key)
    g = LoopGains(wn_rad_s=sub.vec3("wn_rad_s", positive=True, within=(1e-4, 1e4)),
                  zeta=sub.vec3("zeta", positive=True, within=(1e-3, 100.0)))
    sub.done()
    return g


def load_gains(path: str | Path | None = None, *, text: str | None = None, label: str = "",
               base: str | None = None) -> Gains:
    """From ``path`` (a file, or a built-in set by name: see GAINS_NAMES), or from TOML ``text`` (e.g. a
    log's attachment), or the built-in paper set. ``base``: TOML text of a complete set that the file's
    keys override (a partial file: only the gains it changes)."""
    default = "gains.toml"
    if text is None and path is not None and str(path) in GAINS_NAMES and not Path(path).exists():
        path, default = None, GAINS_NAMES[str(path)]
    data, text, label = read_toml(path, default, text, label)
    if base is not None:
        data = merged(tomllib.loads(base), data)
        text = dump_toml(data)
    top = Table(data, "", label)
    pos, att = top.table("position"), top.table("attitude")
    diff, opt = top.table("differentiator"), top.table("options", optional=True)
    g = Gains(
        structure=top.string("structure", "improved", ("improved", "traditional")),
        position_outer=_loop(pos, "outer"),
        position_inner=_loop(pos, "inner"),
        attitude_outer=_loop(att, "outer"),
        attitude_inner=_loop(att, "inner"),
        diff_position_wn=diff.number("position_wn_rad_s", positive=True, within=(1e-3, 1e5)),
        diff_velocity_wn=diff.number("velocity_wn_rad_s", positive=True, within=(1e-3, 1e5)),
        diff_quaternion_wn=diff.number("quaternion_wn_rad_s", positive=True, within=(1e-3, 1e5)),
        diff_rate_wn=diff.number("rate_wn_rad_s", positive=True, within=(1e-3, 1e5)),
        diff_zeta=diff.number("zeta", positive=True, within=(1e-3, 100.0)),
        heading_min_speed_m_s=opt.number("heading_min_speed_m_s", 0.05, nonneg=True, within=(0.0, 100.0)),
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


# Physical bounds of each trajectory parameter (the hover point inside the navigation limits' default).
_TRAJ_BOUNDS = {"pos_ned_m": (-1e4, 1e4), "yaw_rad": (-10.0, 10.0), "radius_m": (1e-3, 1e4),
                "rate_rad_s": (-10.0, 10.0), "climb_m_s": (-20.0, 20.0), "ramp_s": (1e-3, 1e4),
                "pitch_offset_rad": (-10.0, 10.0), "amplitude_rad": (0.0, 10.0), "frequency_rad_s": (0.0, 100.0),
                "thrust_n": (1e-3, 1e4)}


def parse_trajectory(t: Table, folder: Path | None = None) -> Trajectory:
    """``folder``: where a ``csv`` trajectory's relative ``file`` is found (the TOML file's folder)."""
    kind = t.string("kind", choices=TRAJECTORY_KINDS)
    if kind == "waypoints":
        return _waypoints(t)
    if kind == "csv":
        name = t.string("file")
        t.done()
        path = Path(name) if Path(name).is_absolute() or folder is None else folder / name
        return load_csv_trajectory(path)
    params: dict[str, Any] = {}
    for key, default in _TRAJ_KEYS[kind].items():
        if key == "pos_ned_m":
            params[key] = t.vec3(key, (0.0, 0.0, 0.0), within=_TRAJ_BOUNDS[key])
        else:
            params[key] = t.number(key, default, positive=key in ("radius_m", "ramp_s", "thrust_n"),
                                   within=_TRAJ_BOUNDS[key])
    t.done()
    return Trajectory(kind=kind, params=params)


def _waypoints(t: Table) -> Trajectory:
    raw = t.get("points_ned_m")
    if not isinstance(raw, list) or not 2 <= len(raw) <= 1000:
        raise t.err("points_ned_m", "expected a list of 2 to 1000 points [north, east, down]")
    points = [Table({"p": p}, t._name("points_ned_m"), t.path).vec3("p", within=_TRAJ_BOUNDS["pos_ned_m"])
              for p in raw]
    if any(points[i] == points[i + 1] for i in range(len(points) - 1)):
        raise t.err("points_ned_m", "two consecutive points are the same")
    params: dict[str, Any] = {"points_ned_m": points,
                              "speed_m_s": t.number("speed_m_s", 2.0, positive=True, within=(0.01, 50.0))}
    if "yaw_rad" in t.data:
        params["yaw_rad"] = t.number("yaw_rad", within=_TRAJ_BOUNDS["yaw_rad"])
    t.done()
    return Trajectory(kind="waypoints", params=params)


def load_csv_trajectory(path: str | Path) -> Trajectory:
    """A trajectory sampled in a CSV file: a header row naming the columns ``t_s, x_m, y_m, z_m`` (NED) and,
    optionally, ``vx_m_s, vy_m_s, vz_m_s`` and ``ax_m_s2, ay_m_s2, az_m_s2``; one row per sample, time
    strictly increasing from 0."""
    label = str(path)
    try:
        text = read_input_file(path, CSV_MAX_BYTES).decode("utf-8")
    except UnicodeDecodeError:
        raise ConfigError(f"{label}: not UTF-8 text") from None
    rows = [ln.split(",") for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    if len(rows) < 3:
        raise ConfigError(f"{label}: expected a header row and at least two samples")
    header = [h.strip() for h in rows[0]]
    if header[:4] != ["t_s", "x_m", "y_m", "z_m"]:
        raise ConfigError(f"{label}: the header must start t_s, x_m, y_m, z_m (got {', '.join(header[:4])})")
    extra = header[4:]
    wanted = [k for k, cols in _CSV_COLUMNS.items() if k != "pos_ned_m" and cols[0] in extra]
    if extra != [c for k in wanted for c in _CSV_COLUMNS[k]]:
        raise ConfigError(f"{label}: after z_m the columns must be vx_m_s, vy_m_s, vz_m_s and/or "
                          f"ax_m_s2, ay_m_s2, az_m_s2, in that order (got {', '.join(extra)})")
    limits = {"pos_ned_m": _TRAJ_BOUNDS["pos_ned_m"][1], "vel_ned_m_s": 100.0, "acc_ned_m_s2": 100.0}
    series: dict[str, list] = {"t_s": [], "pos_ned_m": [], **{k: [] for k in wanted}}
    for n, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise ConfigError(f"{label}: line {n}: {len(row)} values for {len(header)} columns")
        try:
            values = [float(v) for v in row]
        except ValueError:
            raise ConfigError(f"{label}: line {n}: not a number") from None
        if not all(math.isfinite(v) for v in values):
            raise ConfigError(f"{label}: line {n}: values must be finite")
        t_s = values[0]
        if (not series["t_s"] and t_s != 0.0) or (series["t_s"] and t_s <= series["t_s"][-1]) or t_s > 1e5:
            raise ConfigError(f"{label}: line {n}: time must start at 0 and increase (got {t_s:g})")
        series["t_s"].append(t_s)
        for i, key in enumerate(["pos_ned_m", *wanted]):
            vec = values[1 + 3 * i: 4 + 3 * i]
            if max(abs(v) for v in vec) > limits[key]:
                raise ConfigError(f"{label}: line {n}: {key} beyond {limits[key]:g}")
            series[key].append(vec)
    return Trajectory(kind="csv", params=series)


def load_trajectory(name_or_path: str) -> Trajectory:
    """A trajectory by name (``hover``, ``spiral``), a CSV file of samples, or a TOML file with a
    [trajectory] table."""
    if name_or_path in ("hover", "spiral"):
        return Trajectory(kind=name_or_path, params=dict(_default_params(name_or_path)))
    if str(name_or_path).endswith(".csv"):
        return load_csv_trajectory(name_or_path)
    data, _, label = read_toml(name_or_path, "")
    top = Table(data, "", label)
    tr = parse_trajectory(top.table("trajectory"), Path(name_or_path).parent)
    top.done()
    return tr


def _default_params(kind: str) -> dict[str, Any]:
    return {k: ((0.0, 0.0, 0.0) if v is None else v) for k, v in _TRAJ_KEYS[kind].items()}


def load_scenario(name_or_path: str | Path | None = None) -> Scenario:
    """A scenario by name (see SCENARIO_NAMES) or from a file; the default is ``hover``."""
    name_or_path = "hover" if name_or_path is None else str(name_or_path)
    if name_or_path in SCENARIO_NAMES:
        data, text, label = read_toml(None, f"scenarios/{name_or_path}.toml")
    elif name_or_path.endswith(".toml") or Path(name_or_path).exists():
        data, text, label = read_toml(name_or_path, "")
    else:
        raise ConfigError(
            f"unknown scenario {name_or_path!r}: use one of {', '.join(SCENARIO_NAMES)} or a .toml file"
        )
    top = Table(data, "", label)
    rates = top.table("rates", optional=True)
    init = top.table("initial", optional=True)
    delays = top.table("delays_s", optional=True)
    noise_t = top.table("noise", optional=True)
    ground_t = top.table("ground", optional=True) if "ground" in data else None
    origin_t = top.table("origin", optional=True) if "origin" in data else None
    control_hz = rates.integer("control_hz", 250, positive=True, within=(1, 1000))
    physics_hz = rates.integer("physics_hz", 1000, positive=True, within=(1, 100_000))
    if physics_hz % control_hz:
        raise rates.err("control_hz", f"{control_hz} Hz does not divide physics_hz {physics_hz} Hz")
    if 1000 % control_hz:
        raise rates.err("control_hz", f"{control_hz} Hz is not a whole number of milliseconds per period")
    d = Noise()
    noise = Noise(
        enabled=noise_t.boolean("enabled", False),
        seed=noise_t.integer("seed", 0, within=(0, 2**63 - 1)),
        horizontal_m=noise_t.number("horizontal_m", d.horizontal_m, nonneg=True, within=NOISE_BOUNDS["horizontal_m"]),
        vertical_m=noise_t.number("vertical_m", d.vertical_m, nonneg=True, within=NOISE_BOUNDS["vertical_m"]),
        velocity_m_s=noise_t.number("velocity_m_s", d.velocity_m_s, nonneg=True, within=NOISE_BOUNDS["velocity_m_s"]),
        roll_pitch_rad=noise_t.number("roll_pitch_rad", d.roll_pitch_rad, nonneg=True, within=NOISE_BOUNDS["roll_pitch_rad"]),
        yaw_rad=noise_t.number("yaw_rad", d.yaw_rad, nonneg=True, within=NOISE_BOUNDS["yaw_rad"]),
        rate_rad_s=noise_t.number("rate_rad_s", d.rate_rad_s, nonneg=True, within=NOISE_BOUNDS["rate_rad_s"]),
        position_tau_s=noise_t.number("position_tau_s", d.position_tau_s, nonneg=True, within=NOISE_BOUNDS["position_tau_s"]),
        velocity_tau_s=noise_t.number("velocity_tau_s", d.velocity_tau_s, nonneg=True, within=NOISE_BOUNDS["velocity_tau_s"]),
        attitude_tau_s=noise_t.number("attitude_tau_s", d.attitude_tau_s, nonneg=True, within=NOISE_BOUNDS["attitude_tau_s"]),
        rate_tau_s=noise_t.number("rate_tau_s", d.rate_tau_s, nonneg=True, within=NOISE_BOUNDS["rate_tau_s"]),
    )
    pulses_raw = top.get("pulse", [])
    if not isinstance(pulses_raw, list):
        raise top.err("pulse", "expected an array of tables [[pulse]]")
    pulses = []
    for i, p in enumerate(pulses_raw):
        pt = Table(p, f"pulse[{i}]", label)
        pulses.append(
            Pulse(
                kind=pt.string("kind", choices=("force_earth", "moment_body")),
                value=pt.vec3("value", within=(-1e4, 1e4)),
                start_s=pt.number("start_s", nonneg=True, within=(0.0, 1e6)),
                duration_s=pt.number("duration_s", positive=True, within=(1e-6, 1e6)),
            )
        )
        pt.done()
    mode = top.string("mode", "position", ("position", "attitude"))
    sc = Scenario(
        name=top.string("name", Path(label).stem),
        description=top.string("description", ""),
        duration_s=_duration(top),
        mode=mode,
        trajectory=parse_trajectory(top.table("trajectory"), None if label.startswith("<") else Path(label).parent),
        control_hz=control_hz,
        physics_hz=physics_hz,
        init_pos_ned_m=init.vec3("pos_ned_m", (0.0, 0.0, 0.0), within=(-1e4, 1e4)),
        init_vel_ned_m_s=init.vec3("vel_ned_m_s", (0.0, 0.0, 0.0), within=(-100.0, 100.0)),
        init_euler_rad=init.vec3("euler_rad", (0.0, 0.0, 0.0), within=(-10.0, 10.0)),
        init_omega_body_rad_s=init.vec3("omega_body_rad_s", (0.0, 0.0, 0.0), within=(-35.0, 35.0)),
        init_motors=init.string("motors", "hover", ("hover", "thrust", "zero")),
        delay_position_s=delays.number("position", 0.0, nonneg=True, within=DELAY_BOUNDS_S),
        delay_velocity_s=delays.number("velocity", 0.0, nonneg=True, within=DELAY_BOUNDS_S),
        delay_attitude_s=delays.number("attitude", 0.0, nonneg=True, within=DELAY_BOUNDS_S),
        delay_rate_s=delays.number("rate", 0.0, nonneg=True, within=DELAY_BOUNDS_S),
        pulses=tuple(pulses),
        noise=noise,
        structure=top.get("structure", None),
        ground=None if ground_t is None else Ground(ground_t.number("z_ned_m", 0.0, within=(-1e4, 1e4))),
        geodetic_origin=None if origin_t is None else (
            origin_t.number("lat_deg", within=(-90.0, 90.0)), origin_t.number("lon_deg", within=(-180.0, 180.0)),
            origin_t.number("alt_m", within=(-1000.0, 1e4))),
        source_text=text,
    )
    if sc.ground is not None and sc.init_pos_ned_m[2] > sc.ground.z_ned_m:
        raise init.err("pos_ned_m", f"starts below the ground (z {sc.init_pos_ned_m[2]:g} m > "
                                    f"ground.z_ned_m {sc.ground.z_ned_m:g} m)")
    if sc.endless and sc.ground is None:
        raise top.err("duration_s", "inf (no end) needs a [ground]: an airborne run without one never lands")
    if sc.structure not in (None, "improved", "traditional"):
        raise top.err("structure", "must be improved or traditional")
    if mode == "attitude" and sc.trajectory.kind != "pitch-sine":
        raise top.err("trajectory", "attitude mode needs kind = \"pitch-sine\"")
    if mode == "position" and sc.trajectory.kind == "pitch-sine":
        raise top.err("trajectory", "pitch-sine is an attitude trajectory: set mode = \"attitude\"")
    for t in (rates, init, delays, noise_t, ground_t, origin_t, top):
        if t is not None:
            t.done()
    return sc


def _duration(top: Table) -> float:
    """``duration_s``: seconds, or ``inf`` for a run that goes on until it is interrupted."""
    if top.get("duration_s", None) == math.inf:
        return math.inf
    return top.number("duration_s", positive=True, within=(1e-3, 1e6))
