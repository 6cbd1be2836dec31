"""A control step as the loop hands it to the log writer, and its ``Step`` message packed in one call.

``StepRow`` holds the step's own objects (the navigation sample, the reference, the command), so the
loop's tap builds one tuple instead of four mappings. ``StepPacker`` writes the bytes that
``StepEncoder`` makes of ``step_parts(row)``, byte for byte, with one precompiled ``struct`` call
for the sample, the reference and the command. The struct is built once for each layout: which of the
reference's optional values are present, and whether the quaternion is kept as float32 (``proto``:
log format 4). The controller's internals, which a step carries at 50 Hz, are packed by their
``Encoder`` and spliced in. A row that does not fit its layout (a value of the wrong length or type)
goes through ``StepEncoder``, which says what is wrong.
"""

from __future__ import annotations

import struct
from typing import NamedTuple

from fcstack.logs.proto import (
    MESSAGES,
    STEP_PARTS,
    Encoder,
    StepEncoder,
    field_layout,
    float32_quaternion,
    length_delimited,
)

# (field name, the expression of its value in the generated code) per part; None: the value may be None
_NAV = (("time_boot_ms", "r[0]"), ("pos_ned_m", "n.pos_ned_m"), ("vel_ned_m_s", "n.vel_ned_m_s"),
        ("q_body_to_ned", "q"), ("omega_body_rad_s", "n.omega_body_rad_s"))
_REFERENCE = (("time_boot_ms", "r[0]"), ("t_s", "r[3]"), ("pos_ned_m", "f.pos_ned_m"), ("vel_ned_m_s", "f.vel_ned_m_s"),
              ("yaw_rad", "f.yaw_rad"), ("euler_rad", "f.euler_rad"), ("thrust_n", "f.thrust_n"),
              ("acc_ned_m_s2", "f.acc_ned_m_s2"), ("jerk_ned_m_s3", "f.jerk_ned_m_s3"),
              ("yaw_rate_rad_s", "f.yaw_rate_rad_s"))
_OPTIONAL = ("yaw_rad", "euler_rad", "acc_ned_m_s2", "jerk_ned_m_s3", "yaw_rate_rad_s")  # of the reference
_MOTOR_CMD = (("time_boot_ms", "r[0]"), ("omega_rad_s", "r[5]"), ("saturated", "r[6]"))
_PART_NUMBER = {part: number for number, (part, _) in enumerate(STEP_PARTS, start=1)}
_MESSAGE_OF = dict(STEP_PARTS)


class StepRow(NamedTuple):
    """One control step for ``/step``: what ``step_parts`` turns into the record's four parts.

    ``nav`` a ``NavSample`` (or any object with its attributes), ``ref`` a ``Reference``, ``t_s`` the
    trajectory time, ``control`` the controller's internals (a mapping, or None on most steps),
    ``omega_rad_s`` the commanded speeds, ``saturated`` whether the motors saturated.
    """

    time_boot_ms: int
    nav: object
    ref: object
    t_s: float
    control: dict | None
    omega_rad_s: tuple
    saturated: bool


def step_parts(row: StepRow) -> tuple[dict, dict, dict | None, dict]:
    """The row as ``StepEncoder`` and the scene take a step: (nav, reference, control, motor_cmd)."""
    stamp, s, ref = row.time_boot_ms, row.nav, row.ref
    nav = {"time_boot_ms": stamp, "pos_ned_m": s.pos_ned_m, "vel_ned_m_s": s.vel_ned_m_s,
           "q_body_to_ned": s.q_body_to_ned, "omega_body_rad_s": s.omega_body_rad_s}
    reference = {"time_boot_ms": stamp, "t_s": row.t_s, "pos_ned_m": ref.pos_ned_m, "vel_ned_m_s": ref.vel_ned_m_s,
                 "yaw_rad": ref.yaw_rad, "euler_rad": ref.euler_rad, "thrust_n": ref.thrust_n,
                 "acc_ned_m_s2": ref.acc_ned_m_s2, "jerk_ned_m_s3": ref.jerk_ned_m_s3,
                 "yaw_rate_rad_s": ref.yaw_rate_rad_s}
    return nav, reference, row.control, {"time_boot_ms": stamp, "omega_rad_s": row.omega_rad_s,
                                         "saturated": row.saturated}


def step_contents(step) -> tuple[int, object, object]:
    """(how many records a reader sees in it, its sample, its reference) of a ``/step`` message given as a
    ``StepRow`` or as the tuple of four parts (None: a part left out)."""
    if type(step) is StepRow:
        return (3 if step.control is None else 4), step.nav, step.ref
    return len(step) - step.count(None), step[0], step[1]


class StepPacker:
    """``encode(step)``: the ``Step`` bytes of a ``StepRow``, as ``StepEncoder().encode(step_parts(row))``;
    a tuple of four parts goes to ``StepEncoder`` itself."""

    def __init__(self) -> None:
        self._generic = StepEncoder()
        self.name = self._generic.name
        self.unknown = self._generic.unknown  # keys of the controller's internals not in the schema
        self._plans: dict[tuple, object] = {}
        self._control = Encoder(_MESSAGE_OF["control"])  # the controller's internals (part 3)
        self._control_heads: dict[int, bytes] = {}  # part 3's tag and length, by length

    def encode(self, step) -> bytes:
        if type(step) is not StepRow:
            return self._generic.encode(step)
        ref = step.ref
        q = step.nav.q_body_to_ned
        q32 = float32_quaternion(q)
        key = (q32 is not None, ref.yaw_rad is None, ref.euler_rad is None, ref.acc_ned_m_s2 is None,
               ref.jerk_ned_m_s3 is None, ref.yaw_rate_rad_s is None)
        plan = self._plans.get(key)
        if plan is None:
            plan = self._plans[key] = _compile(key)
        try:
            head, tail = plan(step, step.nav, ref, q if q32 is None else q32)
        except (struct.error, TypeError, ValueError, OverflowError):
            return self._generic.encode(step_parts(step))  # raises what is wrong, as for any step
        if step.control is None:
            return head + tail
        control = self._control.encode(step.control)
        if self._control.unknown:
            self.unknown.update(f"control.{k}" for k in self._control.unknown)
            self._control.unknown.clear()
        part = self._control_heads.get(len(control))
        if part is None:
            part = self._control_heads[len(control)] = bytes(length_delimited(_PART_NUMBER["control"], len(control)))
        return head + part + control + tail


def _part(part: str, values: tuple, absent: frozenset[str], q32: bool):
    """(struct format, argument expressions, length checks) of one part with its tag and length, its
    fields in the order ``Encoder`` packs them."""
    schema = {f.name: (number, f) for number, f in enumerate(MESSAGES[_MESSAGE_OF[part]], start=1)}
    fmt, args, lengths = [], [], []
    present = [(name, expr) for name, expr in values if name not in absent]
    if part == "nav" and q32:
        present.append(("q_normalize", "True"))
    for name, expr in present:
        number, f = schema[name]
        tag, field_fmt = field_layout(number, f.kind, f.count)
        fmt.append(field_fmt)
        args += [*map(str, tag), f"*{expr}" if f.count else expr]
        if f.count:
            lengths.append(f"len({expr}) != {f.count}")
    body = "".join(fmt)
    tag = length_delimited(_PART_NUMBER[part], struct.calcsize("<" + body))
    return f"{len(tag)}B" + body, [*map(str, tag), *args], lengths


def _compile(key: tuple):
    """``(row, nav, reference, quaternion) -> (head, tail)``: the nav and reference parts, and the
    command's part, which the controller's internals (part 3) go between."""
    q32, *missing = key
    absent = frozenset(name for name, gone in zip(_OPTIONAL, missing) if gone)
    nav_fmt, nav_args, nav_lengths = _part("nav", _NAV, frozenset(), q32)
    ref_fmt, ref_args, ref_lengths = _part("reference", _REFERENCE, absent, q32)
    cmd_fmt, cmd_args, cmd_lengths = _part("motor_cmd", _MOTOR_CMD, frozenset(), q32)
    namespace = {"head": struct.Struct("<" + nav_fmt + ref_fmt).pack, "tail": struct.Struct("<" + cmd_fmt).pack}
    # Lengths checked first: values of wrong lengths that add up would otherwise pack shifted.
    source = (f"def pack(r, n, f, q):\n    if {' or '.join(nav_lengths + ref_lengths + cmd_lengths)}:\n"
              "        raise ValueError('length')\n"
              f"    return head({', '.join(nav_args + ref_args)}), tail({', '.join(cmd_args)})\n")
    exec(compile(source, "<fcstack.Step packer>", "exec"), namespace)  # noqa: S102 (built from our own schema)
    return namespace["pack"]
