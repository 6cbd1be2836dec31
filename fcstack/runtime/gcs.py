"""The ground-station links of ``fcstack fly``: bytes in and out of each link, one small piece at a time.

Each link has its transport, its own ``MavlinkCodec`` (system 1, component 1: the vehicle's autopilot as
ground stations see it; any sender accepted, or only signed frames with a key) and its own
``GroundLink`` (message intervals, telemetry schedule). ``GroundStations.work`` does one piece (one
datagram read and answered, or one message encoded and sent) and says whether it did any: the control
loop calls it in its idle time (``runtime.idle.IdleWork``), so ground-station traffic never sits between
a navigation sample and its motor command.

The autopilot answers everything else and says its own events; ``CompanionEvents`` adds the
companion's events, so every event of the flight reaches the ground stations as STATUSTEXT.
"""

from __future__ import annotations

import contextlib
import math
import select
from collections import deque
from collections.abc import Callable

from pymavlink.dialects.v20 import common as mavlink

from fcstack.link.codec import MavlinkCodec
from fcstack.link.signing import MavlinkSigning
from fcstack.transport import LinkError, Transport
from fcstack.vehicle.commands import command_ack
from fcstack.vehicle.groundlink import OUR_COMPID, OUR_SYSID, GroundLink, severity_of
from fcstack.vehicle.text import statustext

QUEUE_MAX = 512  # messages waiting to be sent on one link; beyond it the oldest telemetry is dropped, counted
LINK_COUNTERS = ("frames_received", "frames_sent", "crc_errors", "parse_errors", "signature_failures",
                 "replayed", "unsigned_rejected", "signed_unexpected")


class CompanionEvents:
    """A ``FlightTap`` that hands the companion's own events (the board found, arm, disarm, navigation lost,
    the link lost...) to the ground stations as STATUSTEXT; the autopilot's events are its own STATUSTEXT
    already (``Autopilot._say``), so the ones it relays through the companion are not said twice."""

    def __init__(self, autopilot) -> None:
        self._autopilot = autopilot
        self.texts: list[tuple[int, str]] = []  # (MAV_SEVERITY, text), emptied by GroundStations

    def step(self, now_s, sample, ref, t_s, cmd) -> None:
        pass

    def rpm(self, now_s, index, rpm) -> None:
        pass

    def gains(self, now_s, time_boot_ms, gains, changes, reset) -> None:
        pass

    def event(self, now_s, kind, text) -> None:
        if (kind, text) not in self._autopilot.events:
            self.texts.append((severity_of(kind), text))


class GcsLink:
    """One ground-station endpoint: its transport, codec and protocol state, and what waits to be sent."""

    def __init__(self, name: str, transport: Transport, ground: GroundLink, signing: MavlinkSigning | None) -> None:
        self.name = name
        self.transport = transport
        self.ground = ground
        self.codec = MavlinkCodec(OUR_SYSID, OUR_COMPID, signing=signing, datagrams=transport.datagrams,
                                  accept_mavlink1=signing is None)
        self.queue: deque = deque()
        self.dropped_queue = 0
        self.send_errors = 0
        self.handler_errors = 0  # messages whose handling raised (answered FAILED, the flight went on)
        self.senders: set[tuple[int, int]] = set()


class GroundStations:
    """Every ground-station link of a flight, served in the loop's idle time.

    ``vehicle``: the autopilot (``handle``, ``outbox``, ``gcs_heartbeat``, ``status``); its ``outbox`` goes
    to every link. ``texts``: more events for every link, (MAV_SEVERITY, text) each, sent whole in
    chunks. ``log_event(now_s, kind, text)``: where the links' own events go (the flight log).
    """

    def __init__(self, links: list[GcsLink], vehicle, clock: Callable[[], float], texts: list | None = None,
                 log_event: Callable[[float, str, str], None] | None = None) -> None:
        self.links = links
        self.vehicle = vehicle
        self.texts = texts if texts is not None else []
        self._clock = clock
        self._log_event = log_event
        self._next_text_id = 1
        self._fds = [link.transport.fileno() for link in links]

    @property
    def fds(self) -> list[int]:
        return self._fds

    def wake(self) -> tuple[list[int], float]:
        """For ``IdleWork``: the descriptors to watch, and when telemetry or queued output next needs a piece."""
        if self.vehicle.outbox or self.texts or any(link.queue for link in self.links):
            return self._fds, self._clock()
        return self._fds, min((link.ground.next_due_s for link in self.links), default=math.inf)

    def set_log_event(self, log_event: Callable[[float, str, str], None] | None) -> None:
        self._log_event = log_event

    def _event(self, now_s: float, kind: str, text: str) -> None:
        if self._log_event is not None:
            self._log_event(now_s, kind, text)

    def work(self) -> bool:
        """One piece of ground-station work; False when there was none."""
        now = self._clock()
        for link in self.links:
            try:
                data = link.transport.recv(0.0)
            except LinkError as e:
                link.send_errors += 1
                if link.send_errors == 1:
                    self._event(now, "error", f"ground station {link.name}: {e}")
                continue
            if data:
                self._receive(link, data, now)
                return True
        for link in self.links:
            if link.queue:
                self._send(link, link.queue.popleft())
                return True
        if self.vehicle.outbox or self.texts:
            self._broadcast()
            return True
        for link in self.links:
            if link.ground.next_due_s <= now:
                self._enqueue(link, link.ground.due(now))
                return True
        return False

    def _receive(self, link: GcsLink, data: bytes, now: float) -> None:
        for msg in link.codec.feed(data):
            sender = (msg.get_srcSystem(), msg.get_srcComponent())
            if sender not in link.senders and sender != (OUR_SYSID, OUR_COMPID):
                link.senders.add(sender)
                self._event(now, "info", f"ground station {sender[0]}/{sender[1]} on {link.name}")
            try:
                replies = link.ground.receive(msg, now)
            except Exception as e:  # noqa: BLE001 - one ground-station message must never end a flight
                replies = self._not_handled(link, msg, sender, now, e)
            for reply in replies:
                self._send(link, reply)  # answers first, ahead of queued telemetry

    def _not_handled(self, link: GcsLink, msg, sender: tuple[int, int], now: float, exc: Exception) -> list:
        """A message whose handling failed (a fault of ours): counted, said in the log and to the ground
        stations, and a command answered MAV_RESULT_FAILED; the flight goes on with what it was doing."""
        link.handler_errors += 1
        text = f"{msg.get_type()} from {sender[0]}/{sender[1]} not handled: {type(exc).__name__}: {exc}"
        self._event(now, "error", f"ground station {link.name}: {text}")
        self.texts.append((mavlink.MAV_SEVERITY_ERROR, text))
        if type(msg).id in (mavlink.MAVLINK_MSG_ID_COMMAND_LONG, mavlink.MAVLINK_MSG_ID_COMMAND_INT):
            return [command_ack(msg.command, mavlink.MAV_RESULT_FAILED, sender)]
        return []

    def _broadcast(self) -> None:
        """The vehicle's messages (its STATUSTEXT come chunked) and the events' texts, whole in chunks, for
        every ground station."""
        msgs = list(self.vehicle.outbox)
        self.vehicle.outbox.clear()
        for severity, text in self.texts:
            msgs += self._text(severity, text)
        self.texts.clear()
        for link in self.links:
            self._enqueue(link, msgs)

    def _text(self, severity: int, text: str) -> list:
        chunks = statustext(severity, text, self._next_text_id)
        if len(chunks) > 1:
            self._next_text_id = self._next_text_id % 0xFFFF + 1
        return chunks

    def _enqueue(self, link: GcsLink, msgs: list) -> None:
        q = link.queue
        q.extend(msgs)
        while len(q) > QUEUE_MAX:
            q.popleft()
            link.dropped_queue += 1

    def _send(self, link: GcsLink, msg) -> None:
        try:
            link.transport.send(link.codec.encode(msg))
        except LinkError as e:
            link.send_errors += 1
            if link.send_errors == 1:
                self._event(self._clock(), "error", f"ground station {link.name}: {e}")

    def serve_for(self, seconds: float) -> None:
        """Serve the links alone for ``seconds`` (before and after a flight, when no loop runs)."""
        end = self._clock() + seconds
        while self._clock() < end:
            if not self.work():
                select.select(self._fds, (), (), max(0.0, min(end, self.wake()[1]) - self._clock()))

    def close(self) -> None:
        for link in self.links:
            with contextlib.suppress(LinkError, OSError):
                link.transport.close()

    def summary(self) -> dict:
        out = {}
        for link in self.links:
            c = link.codec.counters.as_dict()
            entry = {k: c[k] for k in LINK_COUNTERS}
            entry.update(link.ground.counters)
            entry["senders"] = sorted(f"{s}/{k}" for s, k in link.senders)
            entry["dropped_queue"] = link.dropped_queue
            entry["send_errors"] = link.send_errors
            entry["handler_errors"] = link.handler_errors
            for attr in ("clients_seen", "dropped_no_peer", "dropped_send"):
                if hasattr(link.transport, attr):
                    entry[attr] = getattr(link.transport, attr)
            out[link.name] = entry
        return out
