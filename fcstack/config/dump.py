"""A gain set back to the TOML text ``load_gains`` reads: a set changed in flight, written out exactly."""

from __future__ import annotations

from fcstack.config.table import dump_toml
from fcstack.core.params import Gains, LoopGains


def _loop(g: LoopGains) -> dict:
    return {"wn_rad_s": [float(x) for x in g.wn_rad_s], "zeta": [float(x) for x in g.zeta]}


def gains_toml(g: Gains, name: str | None = None) -> str:
    """The TOML text of ``g`` (floats by repr: ``load_gains(text=gains_toml(g))`` gives ``g`` back)."""
    return dump_toml({
        "name": g.name if name is None else name,
        "structure": g.structure,
        "position": {"outer": _loop(g.position_outer), "inner": _loop(g.position_inner)},
        "attitude": {"outer": _loop(g.attitude_outer), "inner": _loop(g.attitude_inner)},
        "differentiator": {"position_wn_rad_s": float(g.diff_position_wn), "velocity_wn_rad_s": float(g.diff_velocity_wn),
                           "quaternion_wn_rad_s": float(g.diff_quaternion_wn), "rate_wn_rad_s": float(g.diff_rate_wn),
                           "zeta": float(g.diff_zeta)},
        "options": {"heading_min_speed_m_s": float(g.heading_min_speed_m_s),
                    "analytic_reference_derivatives": g.analytic_reference_derivatives,
                    "attitude_gains_body_axes": g.attitude_gains_body_axes},
    })
