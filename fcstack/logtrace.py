"""A flight log as a ``Trace`` (the shape the figures take), plus the measured rotor speeds."""

from __future__ import annotations

import math

from fcstack.core.quat import attitude_error_xi
from fcstack.logs import LogError, read_log
from fcstack.sim.trace import Trace


def trace_from_log(path) -> tuple[Trace, tuple | None, dict]:
    """See ``_trace_from_log``; a damaged or incomplete record is a one-line LogError."""
    try:
        return _trace_from_log(path)
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise LogError(f"{path}: a record is damaged or incomplete ({type(exc).__name__}: {exc})") from None


def _trace_from_log(path) -> tuple[Trace, tuple | None, dict]:
    """(trace, measured_rpm as (t, [4 lists of rad/s]) or None, the log's run metadata).

    A flight log gives the navigation samples it received (``/nav``) with its references and
    commands; a SITL log, which has none of those, gives the plant's true state (``/truth``). The
    controller's internals (``/control``, 50 Hz since log format 4) are interpolated linearly to the
    steps between their records, as a plot's line would join them.
    """
    log = read_log(path, topics=("/nav", "/reference", "/control", "/motor_cmd", "/motor_rpm", "/truth"))
    if not log.topic("/nav") and log.topic("/truth"):
        return _truth_trace(log)
    refs = {r.data["time_boot_ms"]: r.data for r in log.topic("/reference")}
    ctl = {r.data["time_boot_ms"]: r.data for r in log.topic("/control")}
    cmds = {r.data["time_boot_ms"]: r.data["omega_rad_s"] for r in log.topic("/motor_cmd")}
    tr = Trace()
    t0_ns = None
    for rec in log.topic("/nav"):
        d = rec.data
        stamp = d["time_boot_ms"]
        ref, c = refs.get(stamp, {}), ctl.get(stamp, {})
        if t0_ns is None:
            t0_ns = rec.log_time_ns
        tr.t.append(ref.get("t_s", (rec.log_time_ns - t0_ns) / 1e9))
        tr.pos.append(tuple(d["pos_ned_m"]))
        tr.vel.append(tuple(d["vel_ned_m_s"]))
        q = tuple(d["q_body_to_ned"])
        tr.q.append(q)
        tr.omega.append(tuple(d["omega_body_rad_s"]))
        tr.ref_pos.append(tuple(ref["pos_ned_m"]) if ref.get("euler_rad") is None and ref else None)
        tr.ref_vel.append(tuple(ref["vel_ned_m_s"]) if ref.get("euler_rad") is None and ref else None)
        tr.euler_com.append(tuple(ref["euler_rad"]) if ref.get("euler_rad") is not None else None)
        tr.q_com.append(tuple(c["q_com"]) if "q_com" in c else None)
        tr.omega_com.append(tuple(c["omega_com_rad_s"]) if "omega_com_rad_s" in c else None)
        tr.moment_com.append(tuple(c["moment_com_n_m"]) if "moment_com_n_m" in c else None)
        tr.force_com.append(tuple(c["force_com_n"]) if "force_com_n" in c else None)
        tr.cmd.append(tuple(cmds[stamp]) if stamp in cmds else None)
    for column in (tr.q_com, tr.omega_com, tr.moment_com, tr.force_com):
        _interpolate(tr.t, column, unit=column is tr.q_com)
    tr.xi.extend(attitude_error_xi(q, qc) if qc else math.nan for q, qc in zip(tr.q, tr.q_com))
    rpm = log.topic("/motor_rpm")
    measured = None
    if rpm and t0_ns is not None:
        ts, cols = [], [[], [], [], []]
        last = [None, None, None, None]
        for r in rpm:
            last[r.data["index"]] = r.data["omega_rad_s"]
            if r.data["index"] == 3:
                ts.append((r.log_time_ns - t0_ns) / 1e9)
                for i in range(4):
                    cols[i].append(last[i])
        measured = (ts, cols)
    return tr, measured, log.metadata.get("run", {})


def _interpolate(t: list[float], rows: list, unit: bool = False) -> None:
    """Fill the None rows between two known ones of ``rows`` by linear interpolation in ``t``, in place;
    ``unit``: quaternions (the later one taken in the earlier one's hemisphere, the result normalised)."""
    known = [i for i, row in enumerate(rows) if row is not None]
    for a, b in zip(known, known[1:]):
        if b - a < 2 or t[b] <= t[a]:
            continue
        ra, rb = rows[a], rows[b]
        if unit and sum(x * y for x, y in zip(ra, rb)) < 0.0:
            rb = tuple(-x for x in rb)
        for i in range(a + 1, b):
            w = (t[i] - t[a]) / (t[b] - t[a])
            row = tuple(x + w * (y - x) for x, y in zip(ra, rb))
            if unit:
                norm = math.sqrt(sum(x * x for x in row))
                row = tuple(x / norm for x in row)
            rows[i] = row


def _truth_trace(log) -> tuple[Trace, None, dict]:
    tr = Trace()
    for rec in log.topic("/truth"):
        d = rec.data
        tr.t.append(d["t_s"])
        tr.pos.append(tuple(d["pos_ned_m"]))
        tr.vel.append(tuple(d["vel_ned_m_s"]))
        tr.q.append(tuple(d["q_body_to_ned"]))
        tr.omega.append(tuple(d["omega_body_rad_s"]))
        for column in (tr.ref_pos, tr.ref_vel, tr.euler_com, tr.q_com, tr.omega_com, tr.moment_com, tr.force_com,
                       tr.cmd):
            column.append(None)
        tr.xi.append(math.nan)
        tr.rotor.append(tuple(d["rotor_rad_s"]))
    return tr, None, log.metadata.get("run", {})


def true_attitude_error_max(board_log, flight_log) -> float | None:
    """Largest xi (eq. 67) of the true attitude (the board's /truth) against the controller's commanded
    attitude (the companion's /control q_com), matched by sample stamp; None without common stamps."""
    truth = {r.data["time_boot_ms"]: r.data["q_body_to_ned"] for r in read_log(board_log, ("/truth",)).topic("/truth")}
    worst = None
    for r in read_log(flight_log, ("/control",)).topic("/control"):
        q = truth.get(r.data["time_boot_ms"])
        qc = r.data.get("q_com")
        if q is not None and qc is not None:
            xi = attitude_error_xi(tuple(q), tuple(qc))
            worst = xi if worst is None else max(worst, xi)
    return worst
