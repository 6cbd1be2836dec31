"""Campaign files: TOML in, a frozen ``CampaignSpec`` out, validated once; draw i from (seed, i) only.

A campaign names a base scenario (trajectory, rates, delays, pulses), the nominal vehicle (the
controller's model, and the centre of the plant's dispersion) and gains, the number of draws and the
seed, the dispersions, the disturbances and the pass/fail criteria. See ``fcstack/data/campaigns/``.

Every value that varies is a *parameter* with a dotted name (``vehicle.mass_kg``, ``delay.attitude``,
``noise.horizontal_m``, ``pulse0.size``, ``gust.peak_n``, ``wind.speed_m_s``) and one draw per flight;
each becomes a column of the results table.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from importlib import resources
from pathlib import Path

import numpy as np

from fcstack.campaign.metrics import Criteria
from fcstack.config import ConfigError, load_gains, load_scenario, load_vehicle, parse_trajectory
from fcstack.config.load import DELAY_BOUNDS_S, NOISE_BOUNDS, VEHICLE_BOUNDS
from fcstack.config.table import Table, read_toml
from fcstack.core.errors import InputError
from fcstack.core.params import Gains, Pulse, Scenario, Vehicle

DISTRIBUTIONS = ("uniform", "normal", "lognormal", "choice")
DIRECTIONS = ("sphere", "horizontal")
_WN = VEHICLE_BOUNDS["motor_wn_rad_s"]
# Physical bounds of every parameter a campaign may disperse, in its own units: the loaders' bounds, so
# every dispersed vehicle and scenario is one the parameter files could hold.
_BOUNDS = {**{f"vehicle.{k}": b for k, b in VEHICLE_BOUNDS.items()},
           "vehicle.motor_time_constant_s": (1.0 / _WN[1], 1.0 / _WN[0]),
           **{f"delay.{k}": DELAY_BOUNDS_S for k in ("position", "velocity", "attitude", "rate")},
           **{f"noise.{k}": b for k, b in NOISE_BOUNDS.items()}}
_VEHICLE_KEYS = (*VEHICLE_BOUNDS, "motor_time_constant_s")
_DELAY_KEYS = ("position", "velocity", "attitude", "rate")
_NOISE_KEYS = tuple(NOISE_BOUNDS)
SIZE_BOUNDS = (0.0, 1e4)  # a pulse's or gust's size (N or N m), as a scenario pulse's components
START_BOUNDS_S = (0.0, 1e6)
DURATION_BOUNDS_S = (1e-6, 1e6)
WIND_BOUNDS_M_S = (0.0, 100.0)
SIGMA_LOG_BOUNDS = (0.0, 5.0)  # a log-normal's sigma (of the log): 5 spans a factor of e^10 at 2 sigma
WEIGHT_BOUNDS = (0.0, 1e9)
DRAWS_BOUNDS = (1, 10_000_000)
BATCH_BOUNDS = (1, 65_536)
CRITERIA_BOUNDS = {"max_position_error_m": (0.0, 1e6), "max_attitude_error_xi": (0.0, 2.0),
                   "max_saturated_fraction": (0.0, 1.0), "divergence_xi": (0.0, 2.0),
                   "divergence_position_error_m": (0.0, 1e6), "final_window_s": (0.0, 1e6),
                   "final_position_error_m": (0.0, 1e6)}  # xi of eq. 67 lies in [0, 2]
_ZERO_OK = ("jxz", "rotor_inertia_kg_m2", "cdv")
BUILT_IN = ("robustness", "case-b-spread")


@dataclass(frozen=True, slots=True)
class Dist:
    """A number (``kind`` "const") or a distribution; ``relative``: the draw multiplies the nominal value."""

    kind: str
    a: float = 0.0  # const value, uniform low, normal mean, lognormal median
    b: float = 0.0  # uniform high, normal std, lognormal sigma (of the log)
    low: float = -math.inf  # normal: clipped to [low, high]
    high: float = math.inf
    values: tuple[float, ...] = ()
    weights: tuple[float, ...] = ()
    relative: bool = False

    @property
    def random(self) -> bool:
        return self.kind != "const"

    def draw(self, rng: np.random.Generator) -> float:
        if self.kind == "const":
            return self.a
        if self.kind == "uniform":
            return float(rng.uniform(self.a, self.b))
        if self.kind == "normal":
            return float(min(max(rng.normal(self.a, self.b), self.low), self.high))
        if self.kind == "lognormal":
            return float(self.a * math.exp(self.b * rng.standard_normal()))
        p = np.array(self.weights) / sum(self.weights) if self.weights else None
        return float(self.values[int(rng.choice(len(self.values), p=p))])

    def support(self) -> tuple[float, float]:
        if self.kind == "const":
            return self.a, self.a
        if self.kind == "uniform":
            return self.a, self.b
        if self.kind == "normal":
            return self.low, self.high
        if self.kind == "lognormal":
            return math.nextafter(0.0, 1.0), math.inf  # median > 0: strictly positive
        return min(self.values), max(self.values)


@dataclass(frozen=True, slots=True)
class PulseSpec:
    """A disturbance pulse (``force_earth`` N or ``moment_body`` N m) of random size, direction and time."""

    kind: str
    size: Dist
    direction: str | tuple[float, float, float]
    start_s: Dist
    duration_s: Dist


@dataclass(frozen=True, slots=True)
class GustSpec:
    """A discrete 1-cosine gust: earth-frame force peak_n (1 - cos(2 pi u)) / 2 over its duration, held in
    ``steps`` equal steps (each a force pulse)."""

    peak_n: Dist
    direction: str | tuple[float, float, float]
    start_s: Dist
    duration_s: Dist
    steps: int


@dataclass(frozen=True, slots=True)
class WindSpec:
    """Steady wind: the drag it exerts on the vehicle, C_Dv |w| w, as a constant earth-frame force."""

    speed_m_s: Dist
    direction: str | tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class CampaignSpec:
    name: str
    description: str
    label: str
    text: str
    scenario: Scenario
    vehicle: Vehicle
    gains: Gains
    structure: str
    duration_s: float
    draws: int
    seed: int
    batch_size: int
    criteria: Criteria
    dispersions: tuple[tuple[str, Dist], ...]
    pulses: tuple[PulseSpec, ...] | None  # None: the scenario's own pulses
    gust: GustSpec | None
    wind: WindSpec | None
    noise: bool

    @property
    def parameter_names(self) -> list[str]:
        """The dispersed parameters, in drawing order (the columns of the results table)."""
        return [name for name, _ in self._parameters() if _.random]

    def _parameters(self):
        out = list(self.dispersions)
        for i, p in enumerate(self.pulses or ()):
            out += [(f"pulse{i}.size", p.size), *_direction_params(f"pulse{i}", p.direction),
                    (f"pulse{i}.start_s", p.start_s), (f"pulse{i}.duration_s", p.duration_s)]
        if self.gust is not None:
            g = self.gust
            out += [("gust.peak_n", g.peak_n), *_direction_params("gust", g.direction), ("gust.start_s", g.start_s),
                    ("gust.duration_s", g.duration_s)]
        if self.wind is not None:
            out += [("wind.speed_m_s", self.wind.speed_m_s), *_direction_params("wind", self.wind.direction)]
        return out

    def draw(self, index: int) -> Draw:
        """Draw ``index``: its parameters depend only on (seed, index)."""
        if not 0 <= index < self.draws:
            raise CampaignError(f"draw {index} is outside this campaign (0..{self.draws - 1})")
        param_seq, noise_seq = np.random.SeedSequence(self.seed, spawn_key=(index,)).spawn(2)
        rng = np.random.Generator(np.random.PCG64(param_seq))
        values = {}
        for name, dist in self._parameters():
            v = dist.draw(rng)
            if name.endswith(".elevation_rad") and dist.random:
                v = math.asin(v)  # drawn as sin(elevation), uniform on [-1, 1]: uniform on the sphere
            values[name] = v
        return _build_draw(self, index, values, noise_seq)


class CampaignError(InputError):
    """Bad input that is not a campaign file (a draw index, an output folder, an option)."""


@dataclass(frozen=True, slots=True)
class Draw:
    index: int
    params: dict[str, float]  # the dispersed parameters only, in physical units (relative ones applied)
    vehicle: Vehicle  # the plant's
    scenario: Scenario
    noise_seed: np.random.SeedSequence


def _direction_params(prefix: str, direction) -> list[tuple[str, Dist]]:
    if direction == "sphere":
        return [(f"{prefix}.azimuth_rad", Dist("uniform", 0.0, 2.0 * math.pi)),
                (f"{prefix}.elevation_rad", Dist("uniform", -1.0, 1.0))]
    if direction == "horizontal":
        return [(f"{prefix}.azimuth_rad", Dist("uniform", 0.0, 2.0 * math.pi))]
    return []


def _unit(values: dict, prefix: str, direction) -> tuple[float, float, float]:
    if isinstance(direction, tuple):
        n = math.sqrt(sum(x * x for x in direction))
        return (direction[0] / n, direction[1] / n, direction[2] / n)
    az = values[f"{prefix}.azimuth_rad"]
    el = values.get(f"{prefix}.elevation_rad", 0.0)
    return (math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el))


def _build_draw(spec: CampaignSpec, index: int, values: dict, noise_seq) -> Draw:
    v0, s0 = spec.vehicle, spec.scenario
    vk, sk, nk = {}, {}, {}
    values = dict(values)
    for name, dist in spec.dispersions:
        group, key = name.split(".", 1)
        x = values[name]
        if dist.relative:
            values[name] = x = _nominal(v0, s0, group, key) * x
        if group == "vehicle":
            if key == "motor_time_constant_s":
                key, x = "motor_wn_rad_s", 1.0 / x
            vk[key] = x
        elif group == "delay":
            sk[f"delay_{key}_s"] = x
        else:
            nk[key] = x
    vehicle = replace(v0, **vk) if vk else v0
    pulses = s0.pulses
    if spec.pulses is not None:
        pulses = []
        for i, p in enumerate(spec.pulses):
            u, size = _unit(values, f"pulse{i}", p.direction), values[f"pulse{i}.size"]
            pulses.append(Pulse(p.kind, (size * u[0], size * u[1], size * u[2]), values[f"pulse{i}.start_s"],
                                values[f"pulse{i}.duration_s"]))
        pulses = tuple(pulses)
    if spec.gust is not None:
        g = spec.gust
        u, peak = _unit(values, "gust", g.direction), values["gust.peak_n"]
        t0, dur = values["gust.start_s"], values["gust.duration_s"]
        step = dur / g.steps
        for j in range(g.steps):
            f = peak * 0.5 * (1.0 - math.cos(2.0 * math.pi * (j + 0.5) / g.steps))
            pulses += (Pulse("force_earth", (f * u[0], f * u[1], f * u[2]), t0 + j * step, step),)
    if spec.wind is not None:
        u, w = _unit(values, "wind", spec.wind.direction), values["wind.speed_m_s"]
        f = vehicle.cdv * w * abs(w)
        pulses += (Pulse("force_earth", (f * u[0], f * u[1], f * u[2]), 0.0, spec.duration_s + 1.0),)
    noise = replace(s0.noise, enabled=spec.noise, seed=index, **nk)
    scenario = replace(s0, name=f"{spec.name}-{index}", pulses=pulses, noise=noise, duration_s=spec.duration_s, **sk)
    params = {name: values[name] for name in spec.parameter_names}
    return Draw(index, params, vehicle, scenario, noise_seq)


# --- reading -----------------------------------------------------------------------------------------


def _dist(t: Table, key: str, bounds: tuple[float, float], positive: bool = False, nonneg: bool = False,
          nominal: float | None = None) -> Dist:
    """A number or a distribution table for ``key``, every number inside its physical ``bounds``; with
    ``nominal`` given, ``relative = true`` makes the numbers factors of it."""
    raw = t.get(key)
    if isinstance(raw, bool) or not isinstance(raw, int | float | dict):
        raise t.err(key, f"expected a number or a distribution table {{dist = ...}}, got {raw!r}")
    if not isinstance(raw, dict):
        d = Dist("const", t.number(key, within=bounds))
    else:
        s = t.table(key)
        kind = s.string("dist", choices=DISTRIBUTIONS)
        relative = s.boolean("relative", False) if nominal is not None else False
        within = bounds
        if relative:
            if nominal == 0.0:
                raise s.err("relative", "the nominal value is 0: give the values themselves")
            within = tuple(sorted((bounds[0] / nominal, bounds[1] / nominal)))
        spread = (0.0, within[1] - within[0])
        if kind == "uniform":
            d = Dist(kind, s.number("low", within=within), s.number("high", within=within), relative=relative)
            if d.b < d.a:
                raise s.err("high", f"must be >= low ({d.a:g})")
        elif kind == "normal":
            d = Dist(kind, s.number("mean", within=within), s.number("std", nonneg=True, within=spread),
                     s.number("low", within=within) if "low" in s.data else -math.inf,
                     s.number("high", within=within) if "high" in s.data else math.inf, relative=relative)
        elif kind == "lognormal":
            d = Dist(kind, s.number("median", positive=True, within=within),
                     s.number("sigma", nonneg=True, within=SIGMA_LOG_BOUNDS), relative=relative)
        else:
            vals = s.get("values")
            if not isinstance(vals, list) or not vals or any(
                    isinstance(x, bool) or not isinstance(x, int | float) for x in vals):
                raise s.err("values", f"expected a non-empty list of numbers, got {vals!r}")
            if any(not within[0] <= x <= within[1] for x in vals):
                raise s.err("values", f"every value must be within [{within[0]:g}, {within[1]:g}], got {vals!r}")
            w = s.get("weights", [])
            if not isinstance(w, list) or (w and (len(w) != len(vals) or any(
                    isinstance(x, bool) or not isinstance(x, int | float) or not WEIGHT_BOUNDS[0] <= x <= WEIGHT_BOUNDS[1]
                    for x in w) or sum(w) <= 0)):
                raise s.err("weights", "expected one weight >= 0 per value, not all 0")
            d = Dist(kind, values=tuple(float(x) for x in vals), weights=tuple(float(x) for x in w),
                     relative=relative)
        s.done()
    lo, hi = d.support()
    if positive and not lo > 0.0:
        raise t.err(key, "must stay > 0 (for a normal distribution give a positive low clip)")
    if nonneg and not lo >= 0.0:
        raise t.err(key, "must stay >= 0 (for a normal distribution give low = 0 or more)")
    return d


def _direction(t: Table, key: str):
    v = t.get(key, "sphere")
    if isinstance(v, str):
        if v not in DIRECTIONS:
            raise t.err(key, f"must be one of {', '.join(DIRECTIONS)} or a list of 3 numbers; got {v!r}")
        return v
    vec = t.vec3(key, within=(-1e6, 1e6))
    if sum(x * x for x in vec) == 0.0:
        raise t.err(key, "must not be the zero vector")
    return vec


def _resolve(path_or_name: str, base: Path | None) -> str:
    p = Path(path_or_name)
    if base is not None and not p.is_absolute() and (p.suffix == ".toml" or len(p.parts) > 1):
        return str(base / p)
    return path_or_name


def campaign_source(name_or_path: str) -> tuple[str, str, Path | None]:
    """(text, label, folder) of a built-in campaign by name or of a file."""
    if name_or_path in BUILT_IN:
        name = f"campaigns/{name_or_path}.toml"
        return resources.files("fcstack.data").joinpath(name).read_text(), f"<built-in {name}>", None
    _, text, label = read_toml(name_or_path, "")
    return text, label, Path(name_or_path).parent


def load_campaign(name_or_path: str | None = None, *, text: str | None = None, label: str = "",
                  base: Path | None = None, scenario_path=None, vehicle_path=None, gains_path=None) -> CampaignSpec:
    """A campaign by built-in name (``robustness``, ``case-b-spread``) or from a file, or from ``text``.

    ``scenario_path`` / ``vehicle_path`` / ``gains_path`` override the files the campaign names (a
    campaign's output folder keeps copies of them).
    """
    if text is None:
        text, label, base = campaign_source(name_or_path or "robustness")
    data, text, label = read_toml(None, "", text, label)
    top = Table(data, "", label)
    name = top.string("name", Path(label).stem)
    sc, veh, gn = top.string("scenario", "case-b"), top.string("vehicle", ""), top.string("gains", "")
    scenario = load_scenario(scenario_path or _resolve(sc, base))
    vehicle = load_vehicle(vehicle_path or (_resolve(veh, base) if veh else None))
    gains = load_gains(gains_path or (_resolve(gn, base) if gn else None))
    traj = top.table("trajectory", optional=True)
    if traj.data:
        scenario = replace(scenario, trajectory=parse_trajectory(traj))
    if scenario.mode != "position":
        raise top.err("scenario", "campaigns fly position-mode scenarios (not attitude mode)")
    structure = top.string("structure", scenario.structure or gains.structure, ("improved", "traditional"))
    duration = top.number("duration_s", scenario.duration_s, positive=True, within=(1e-3, 1e6))
    draws = top.integer("draws", positive=True, within=DRAWS_BOUNDS)
    seed = top.integer("seed", 0, within=(0, 2**63 - 1))
    batch = top.integer("batch_size", 64, positive=True, within=BATCH_BOUNDS)
    c = top.table("criteria", optional=True)
    d0 = Criteria()
    criteria = Criteria(**{f.name: c.number(f.name, getattr(d0, f.name), positive=True, within=CRITERIA_BOUNDS[f.name])
                           for f in fields(Criteria)})
    disp_t = top.table("dispersions", optional=True)
    dispersions = []
    for key in disp_t.data:
        group, _, field = key.partition(".")
        known = {"vehicle": _VEHICLE_KEYS, "delay": _DELAY_KEYS, "noise": _NOISE_KEYS}.get(group, ())
        if field not in known:
            raise ConfigError(f"{label}: dispersions.{key}: unknown parameter (vehicle.<{'|'.join(_VEHICLE_KEYS)}>, "
                              f"delay.<{'|'.join(_DELAY_KEYS)}>, noise.<{'|'.join(_NOISE_KEYS)}>)")
        # noise channels must keep their sigma > 0 (or 0) in every draw: a batch shares the noisy channels
        positive = (group == "vehicle" and field not in _ZERO_OK) or (
            group == "noise" and getattr(scenario.noise, field) > 0)
        dispersions.append((key, _dist(disp_t, key, _BOUNDS[key], positive=positive, nonneg=not positive and key != "vehicle.jxz",
                                       nominal=_nominal(vehicle, scenario, group, field))))
    noise_t = top.table("noise", optional=True)
    noise_on = noise_t.boolean("enabled", scenario.noise.enabled)
    pulses = None
    if "pulse" in top.data:
        raw = top.get("pulse")
        if not isinstance(raw, list):
            raise top.err("pulse", "expected an array of tables [[pulse]]")
        pulses = []
        for i, p in enumerate(raw):
            if not isinstance(p, dict):
                raise top.err(f"pulse[{i}]", "expected a table")
            pt = Table(p, f"pulse[{i}]", label)
            pulses.append(PulseSpec(pt.string("kind", choices=("force_earth", "moment_body")),
                                    _dist(pt, "size", SIZE_BOUNDS, nonneg=True), _direction(pt, "direction"),
                                    _dist(pt, "start_s", START_BOUNDS_S, nonneg=True),
                                    _dist(pt, "duration_s", DURATION_BOUNDS_S, positive=True)))
            pt.done()
        pulses = tuple(pulses)
    gust = None
    if "gust" in top.data:
        gt = top.table("gust")
        gust = GustSpec(_dist(gt, "peak_n", SIZE_BOUNDS, nonneg=True), _direction(gt, "direction"),
                        _dist(gt, "start_s", START_BOUNDS_S, nonneg=True),
                        _dist(gt, "duration_s", DURATION_BOUNDS_S, positive=True),
                        gt.integer("steps", 10, positive=True, within=(1, 1000)))
        gt.done()
    wind = None
    if "wind" in top.data:
        wt = top.table("wind")
        wind = WindSpec(_dist(wt, "speed_m_s", WIND_BOUNDS_M_S, nonneg=True), _direction(wt, "direction"))
        wt.done()
    spec = CampaignSpec(
        name=name, description=top.string("description", ""), label=label, text=text, scenario=scenario,
        vehicle=vehicle, gains=gains, structure=structure, duration_s=duration, draws=draws, seed=seed,
        batch_size=batch, criteria=criteria, dispersions=tuple(dispersions), pulses=pulses, gust=gust, wind=wind,
        noise=noise_on)
    for t in (traj, c, disp_t, noise_t, top):
        t.done()
    _check_extremes(spec)
    return spec


def _nominal(vehicle: Vehicle, scenario: Scenario, group: str, key: str) -> float:
    """The value a relative dispersion multiplies."""
    if group == "vehicle":
        return 1.0 / vehicle.motor_wn_rad_s if key == "motor_time_constant_s" else getattr(vehicle, key)
    if group == "delay":
        return getattr(scenario, f"delay_{key}_s")
    return getattr(scenario.noise, key)


def _check_extremes(spec: CampaignSpec) -> None:
    """Every vehicle the dispersions can produce must be a valid vehicle (as ``load_vehicle`` checks)."""
    lo = {}
    for name, d in spec.dispersions:
        if name.startswith("vehicle."):
            lo[name] = d.support()
    v = spec.vehicle
    m_hi = lo.get("vehicle.mass_kg", (0, v.mass_kg))[1] * (v.mass_kg if _rel(spec, "vehicle.mass_kg") else 1.0)
    kt_lo = lo.get("vehicle.kt", (v.kt, 0))[0] * (v.kt if _rel(spec, "vehicle.kt") else 1.0)
    om_lo = lo.get("vehicle.omega_max_rad_s", (v.omega_max_rad_s, 0))[0] * (
        v.omega_max_rad_s if _rel(spec, "vehicle.omega_max_rad_s") else 1.0)
    if math.isfinite(m_hi) and math.sqrt(m_hi * v.gravity_m_s2 / (4.0 * kt_lo)) >= om_lo:
        raise ConfigError(f"{spec.label}: dispersions: the heaviest vehicle ({m_hi:g} kg) cannot hover with the "
                          f"weakest rotors (kt {kt_lo:g}, omega_max {om_lo:g} rad/s)")


def _rel(spec: CampaignSpec, name: str) -> bool:
    return any(n == name and d.relative for n, d in spec.dispersions)
