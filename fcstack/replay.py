"""Replay a flight log through the controller: the same code, the logged inputs, the logged commands.

With the logged configuration (vehicle and gains attached to the log, the controller settings in
its ``run`` metadata) the same version of the code reproduces every logged command exactly, gain
changes made in flight included (``/gains``: each applied before the step it took effect at). With other
gains or another structure it reports how the commands would have differed (what-if), and can write
the replayed flight to a new MCAP.
"""

from __future__ import annotations

import math

from fcstack.config import load_gains, load_vehicle
from fcstack.control.tlc import TlcController
from fcstack.core.types import NavSample, Reference
from fcstack.logs import LogError, flown_on, read_log, this_platform
from fcstack.logs.validate import attachment_text
from fcstack.runtime.record import Recorder, open_log


def _tuple(v):
    return tuple(float(x) for x in v)


def nav_from_record(d: dict) -> NavSample:
    return NavSample(int(d["time_boot_ms"]), _tuple(d["pos_ned_m"]), _tuple(d["vel_ned_m_s"]),
                     _tuple(d["q_body_to_ned"]), _tuple(d["omega_body_rad_s"]))


def reference_from_record(d: dict) -> Reference:
    euler = d.get("euler_rad")
    yaw = d.get("yaw_rad")
    acc, jerk, yaw_rate = d.get("acc_ned_m_s2"), d.get("jerk_ned_m_s3"), d.get("yaw_rate_rad_s")
    return Reference(pos_ned_m=_tuple(d["pos_ned_m"]), vel_ned_m_s=_tuple(d["vel_ned_m_s"]),
                     yaw_rad=None if yaw is None else float(yaw),
                     euler_rad=None if euler is None else _tuple(euler), thrust_n=float(d.get("thrust_n") or 0.0),
                     acc_ned_m_s2=None if acc is None else _tuple(acc),
                     jerk_ned_m_s3=None if jerk is None else _tuple(jerk),
                     yaw_rate_rad_s=None if yaw_rate is None else float(yaw_rate))


def _damaged(path, topic: str, log_time_ns: int, exc: Exception) -> LogError:
    return LogError(f"{path}: a {topic} message at log time {log_time_ns} ns is damaged or incomplete "
                    f"({type(exc).__name__}: {exc})")


def _by_stamp(log, topic: str) -> dict:
    out = {}
    for r in log.topic(topic):
        d = r.data
        if not isinstance(d, dict) or "time_boot_ms" not in d or (topic == "/motor_cmd" and "omega_rad_s" not in d):
            raise _damaged(log.path, topic, r.log_time_ns, KeyError("time_boot_ms"))
        out[d["time_boot_ms"]] = d
    return out


def controller_from_log(log, gains_path=None, structure=None) -> TlcController:
    run = log.metadata.get("run")
    if not run or "control_hz" not in run:
        raise LogError(f"{log.path}: no 'run' metadata (controller settings): not a flight or case log")
    for name in ("vehicle.toml", "gains.toml"):
        if name not in log.attachments:
            raise LogError(f"{log.path}: the attachment {name} is missing")
    vehicle = load_vehicle(text=attachment_text(log.path, "vehicle.toml", log.attachments["vehicle.toml"]),
                           label=f"{log.path}:vehicle.toml")
    logged = attachment_text(log.path, "gains.toml", log.attachments["gains.toml"])
    if gains_path:
        # A partial file changes only the gains it names; the structure is the file's, unless told.
        gains = load_gains(gains_path, base=logged)
        structure = structure or gains.structure
    else:
        gains = load_gains(text=logged, label=f"{log.path}:gains.toml")
    return TlcController(vehicle, gains, int(run["control_hz"]), run.get("mode", "position"),
                         run.get("attitude_law", "quaternion"), structure or run.get("structure"))


def gain_changes(log) -> list[tuple[int, dict]]:
    """The log's gain changes, (first stamp they apply to, record), in stamp order."""
    out = []
    for r in log.topic("/gains"):
        d = r.data
        if not isinstance(d, dict) or not isinstance(d.get("time_boot_ms"), int) or \
                not isinstance(d.get("gains_toml"), str):
            raise _damaged(log.path, "/gains", r.log_time_ns, KeyError("time_boot_ms or gains_toml"))
        out.append((d["time_boot_ms"], d))
    out.sort(key=lambda x: x[0])
    return out


def replay(path, gains_path=None, structure=None, out_path=None) -> dict:
    log = read_log(path, topics=("/nav", "/reference", "/motor_cmd", "/gains"))
    ctrl = controller_from_log(log, gains_path, structure)
    # With other gains (what-if) the flight's own changes would undo them: only the resets are kept.
    changes = gain_changes(log)
    loaded = [(stamp, None if gains_path else load_gains(text=d["gains_toml"], label=f"{path}:/gains"),
               bool(d.get("reset"))) for stamp, d in changes]
    next_change = 0
    navs = log.topic("/nav")
    refs = _by_stamp(log, "/reference")
    cmds = {stamp: d["omega_rad_s"] for stamp, d in _by_stamp(log, "/motor_cmd").items()}
    if not navs:
        raise LogError(f"{path}: the log holds no navigation samples (/nav)")
    writer = None
    if out_path is not None:
        writer = open_log(out_path, "replay", {**log.metadata["run"], "replayed_from": str(path),
                                               "structure": ctrl.structure},
                          {"vehicle.toml": log.attachments["vehicle.toml"],
                           "gains.toml": ctrl.gains.source_text}, lockstep=True)
        rec = Recorder(writer, True, ctrl)
    n = compared = 0
    max_diff = 0.0
    sq = [0.0, 0.0, 0.0, 0.0]
    missing_ref = 0
    try:
        for rec_nav in navs:
            d = rec_nav.data
            stamp = d.get("time_boot_ms") if isinstance(d, dict) else None
            if stamp is None:
                raise _damaged(path, "/nav", rec_nav.log_time_ns, KeyError("time_boot_ms"))
            if stamp not in refs:
                missing_ref += 1
                continue
            refd = refs[stamp]
            try:
                nav, ref = nav_from_record(d), reference_from_record(refd)
            except (KeyError, TypeError, ValueError) as exc:
                raise _damaged(path, "/nav or /reference", rec_nav.log_time_ns, exc) from None
            t = float(refd.get("t_s", 0.0))
            while next_change < len(loaded) and loaded[next_change][0] <= stamp:
                _, gains, reset = loaded[next_change]
                if reset:
                    ctrl.reset()
                if gains is not None:
                    ctrl.set_gains(gains)
                next_change += 1
            cmd = ctrl.step(nav, ref, t)
            n += 1
            if writer is not None:
                rec.step(t, nav, ref, t, cmd)
            logged = cmds.get(stamp)
            if logged is None:
                continue
            compared += 1
            for i in range(4):
                diff = abs(cmd[i] - float(logged[i]))
                if not math.isfinite(diff):
                    diff = math.inf
                max_diff = max(max_diff, diff)
                sq[i] += diff * diff
    finally:
        if writer is not None:
            writer.close()
    out = {
        "log": str(path),
        "complete": log.complete,
        "samples": n,
        "compared": compared,
        "max_abs_diff_rad_s": max_diff,
        "rms_diff_rad_s": [math.sqrt(x / compared) if compared else 0.0 for x in sq],
        "structure": ctrl.structure,
        "gains": str(gains_path) if gains_path else "as logged",
        "missing_reference": missing_ref,
        "gain_changes": len(changes),
        "saturated_steps": ctrl.motors.saturated_count,
        "desaturation_cuts": ctrl.motors.cut_steps(),
        # With the logged configuration a difference is a platform's or the code's, not a what-if.
        "as_logged": not gains_path and ctrl.structure == log.metadata["run"].get("structure", ctrl.structure),
        "flown_on": flown_on(log.info),
        "replayed_on": this_platform(),
    }
    if out_path is not None:
        out["written"] = str(out_path)
    return out


# Measured: with musl's sin, cos and atan2 in the controller instead of glibc's (one ulp apart in about
# 3 % of its sin and cos calls and 19 % of its atan2 calls), a 100 s demo log flown with glibc replays
# to within 4.8e-12 rad/s.
PLATFORM_NOTE = ("another C library, CPU type or Python may round sin, cos or atan2 differently in the last bit: "
                 "differences of about 1e-12 rad/s are that, larger ones are not")


def format_replay(d: dict) -> str:
    lines = [f"replay of {d['log']} ({'complete' if d['complete'] else 'cut short'})",
             f"  samples replayed: {d['samples']}, compared with logged commands: {d['compared']}",
             f"  max |difference|: {d['max_abs_diff_rad_s']:.6g} rad/s; rms per motor: "
             + ", ".join(f"{x:.4g}" for x in d["rms_diff_rad_s"]),
             f"  structure {d['structure']}, gains {d['gains']}"]
    if d.get("written"):
        lines.append(f"  replayed commands written to {d['written']}")
    flown, here = d.get("flown_on", ""), d.get("replayed_on", "")
    if d["max_abs_diff_rad_s"] > 0.0 and d.get("as_logged") and flown and flown != here:
        # The usual cause of a difference with the logged configuration.
        lines += [f"  flown on    {flown}", f"  replayed on {here}", f"  {PLATFORM_NOTE}"]
    return "\n".join(lines)
