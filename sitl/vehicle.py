"""MAVLink bytes in and out, in the autopilot role, around one emulated autopilot (or the barge tracker).

One :class:`Vehicle` is one ArduPilot channel behind a mavlink-router-like endpoint: it parses every
client's bytes with that client's own pymavlink parser (``file=None``, ``parse_buffer``), acts on what
is addressed to it, and produces the bytes to send back, scheduled by sim time:

- messages are processed if ``target_system`` is 0 or ours and ``target_component`` 0 or 1
  (``MAVLink_routing.cpp``); others are dropped and counted, as are bad CRCs, malformed frames and
  unknown message ids. Nothing a client sends can raise out of :meth:`Vehicle.receive`;
- untargeted messages (telemetry, STATUSTEXT, PARAM_VALUE) go to every client heard from in the last
  ``client_timeout_s``; targeted ones (COMMAND_ACK, MISSION_*) only to the clients that system was seen
  on, like mavlink-router (falling back to all if it was seen nowhere);
- exactly one COMMAND_ACK per COMMAND_LONG / COMMAND_INT, addressed to the sender (reference §1.5);
  SET_MODE is answered by the HEARTBEAT only (4.6 / 4.7-dev send no ack for it);
- the parameter protocol: PARAM_REQUEST_LIST (banner, then every parameter, rate-limited per poll),
  PARAM_REQUEST_READ by name or index, PARAM_SET with a PARAM_VALUE echo (index -1), unknown names and
  NaN ignored; missions: MISSION_COUNT for mission (1 item: home), fence and rally (0);
- streams per :mod:`sitl.streams`, message contents per :mod:`sitl.telemetry`.

Pure: the caller passes the time and moves the bytes (:mod:`sitl.server` over UDP, or tests in memory).
"""

from __future__ import annotations

from collections.abc import Hashable
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from sitl import autopilot_guided as guided
from sitl.ahrs import Ahrs
from sitl.autopilot import Autopilot
from sitl.mavfast import FastEncoder, Frame, pack_frame, parse_datagram
from sitl.streams import StreamScheduler
from sitl.telemetry import BUILDERS, Geo, TelemetryContext, banner_lines
from sitl.vehicle_commands import handle_command

__all__ = ["Vehicle", "VehicleCounters", "TRACKER_MESSAGES"]

TRACKER_MESSAGES = frozenset({"HEARTBEAT", "GPS_RAW_INT", "GLOBAL_POSITION_INT", "ATTITUDE", "AUTOPILOT_VERSION"})
_MTU = 1400
_PARAMS_PER_POLL = 20


@dataclass(slots=True)
class VehicleCounters:
    """What arrived and what was done with it (the server prints these at shutdown)."""

    rx_datagrams: int = 0
    rx_packets: int = 0
    rx_bad_crc: int = 0
    rx_malformed: int = 0
    rx_unknown_msgid: int = 0
    rx_other_target: int = 0
    rx_unhandled: int = 0
    rx_ignored_setpoints: int = 0
    commands: int = 0
    tx_packets: int = 0
    tx_bytes: int = 0
    clients_expired: int = 0


@dataclass(slots=True)
class _Client:
    parser: mavlink2.MAVLink
    last_rx_t: float = -1e18
    systems: set[int] = field(default_factory=set)
    valid: bool = False


class Vehicle:
    """One MAVLink endpoint's worth of autopilot (see the module docstring).

    Args:
        ap: the emulated autopilot (``tracker=True`` for the barge tracker).
        ahrs: its navigation filter (for GPS_RAW_INT's raw fix).
        geo: fleet-plane <-> WGS-84 conversions at the fleet origin.
        client_timeout_s: a client is served this long after its last valid packet.
        unix_epoch_s: wall-clock Unix time at sim time 0 (SYSTEM_TIME); 0 = unknown (sends 0).
    """

    def __init__(self, ap: Autopilot, ahrs: Ahrs, geo: Geo, *, client_timeout_s: float = 10.0,
                 unix_epoch_s: float = 0.0) -> None:
        self.ap = ap
        self.tracker = ap.tracker
        self.sysid = ap.p.sysid
        self.geo = geo
        self.mav = mavlink2.MAVLink(None, srcSystem=self.sysid, srcComponent=1)
        self.client_timeout_s = client_timeout_s
        available = TRACKER_MESSAGES if self.tracker else frozenset(BUILDERS)
        self.streams = StreamScheduler(ap.params, available)
        # telemetry builders encode through the fast path (sitl.mavfast): same bytes, a third of the cost
        self.ctx = TelemetryContext(FastEncoder(self.mav), ap, ahrs, geo, self.tracker, unix_epoch_s=unix_epoch_s)
        self.counters = VehicleCounters()
        self._clients: dict[Hashable, _Client] = {}
        self._out: list[tuple[bytes, int | None]] = []
        self._once: list[str] = []
        self._param_queue: list[int] = []
        self._t = 0.0
        self._handlers = {
            "HEARTBEAT": _nop, "COMMAND_LONG": self._on_command_long, "COMMAND_INT": self._on_command_int,
            "SET_MODE": self._on_set_mode, "SET_POSITION_TARGET_LOCAL_NED": self._on_local_ned,
            "SET_POSITION_TARGET_GLOBAL_INT": self._on_global_int, "SET_ATTITUDE_TARGET": self._on_attitude_target,
            "REQUEST_DATA_STREAM": self._on_request_data_stream, "PARAM_REQUEST_LIST": self._on_param_list,
            "PARAM_REQUEST_READ": self._on_param_read, "PARAM_SET": self._on_param_set,
            "MISSION_REQUEST_LIST": self._on_mission_request_list, "MISSION_REQUEST_INT": self._on_mission_request,
            "MISSION_REQUEST": self._on_mission_request, "MISSION_COUNT": self._on_mission_upload,
            "MISSION_CLEAR_ALL": self._on_mission_clear, "MISSION_ACK": _nop,
            "AUTOPILOT_VERSION_REQUEST": lambda m: self.queue_once("AUTOPILOT_VERSION"), "TIMESYNC": self._on_timesync,
        }

    # ------------------------------------------------------------------ inbound
    @property
    def clients(self) -> list[Hashable]:
        """Keys of the clients currently served."""
        return [k for k, c in self._clients.items() if c.valid]

    def receive(self, data: bytes, client: Hashable, t: float) -> None:
        """Bytes from ``client`` (any hashable key: a UDP address) at sim time ``t``. Never raises."""
        self._t = t
        self.counters.rx_datagrams += 1
        entry = self._clients.get(client)
        if entry is None:
            parser = mavlink2.MAVLink(None)
            parser.robust_parsing = True
            entry = self._clients[client] = _Client(parser)
        parser = entry.parser
        # whole valid frames (the usual datagram) are decoded by the fast path when pymavlink's parser holds
        # no partial frame; anything else goes to pymavlink's parser, which then sees exactly these bytes
        msgs = parse_datagram(data) if parser.buf_index == len(parser.buf) else None
        if msgs is not None:
            parser.total_bytes_received += len(data)
            parser.total_packets_received += len(msgs)
            for msg in msgs:
                self._dispatch(msg, entry, t)
            return
        try:
            msgs = parser.parse_buffer(data) or []
        except Exception:  # noqa: BLE001 - remote garbage must never stop the simulator
            self.counters.rx_malformed += 1
            entry.parser = mavlink2.MAVLink(None)
            entry.parser.robust_parsing = True
            return
        for msg in msgs:
            self._dispatch(msg, entry, t)

    def _dispatch(self, msg: mavlink2.MAVLink_message, entry: _Client, t: float) -> None:
        kind = msg.get_type()
        c = self.counters
        if kind == "BAD_DATA":
            if "CRC" in str(getattr(msg, "reason", "")):
                c.rx_bad_crc += 1
            else:
                c.rx_malformed += 1
            return
        if kind.startswith("UNKNOWN_"):
            c.rx_unknown_msgid += 1
            return
        c.rx_packets += 1
        entry.valid = True
        entry.last_rx_t = t
        entry.systems.add(msg.get_srcSystem())
        target_system = getattr(msg, "target_system", 0)
        target_component = getattr(msg, "target_component", 0)
        if target_system not in (0, self.sysid) or target_component not in (0, 1):
            c.rx_other_target += 1
            return
        handler = self._handlers.get(kind)
        if handler is None:
            c.rx_unhandled += 1
            return
        try:
            handler(msg)
        except (ValueError, TypeError, OverflowError, IndexError):  # a field out of any sane range
            c.rx_malformed += 1

    # ------------------------------------------------------------------ handlers
    def _ack(self, msg: mavlink2.MAVLink_message, command: int, result: int) -> None:
        self.counters.commands += 1
        self.send_now("COMMAND_ACK", self.mav.command_ack_encode(command, result, 0, 0, msg.get_srcSystem(),
                                                                  msg.get_srcComponent()))

    def _on_command_long(self, m: mavlink2.MAVLink_message) -> None:
        params = (m.param1, m.param2, m.param3, m.param4, m.param5, m.param6, m.param7)
        self._ack(m, m.command, handle_command(self, m.command, params))

    def _on_command_int(self, m: mavlink2.MAVLink_message) -> None:
        params = (m.param1, m.param2, m.param3, m.param4, float(m.x), float(m.y), m.z)
        self._ack(m, m.command, handle_command(self, m.command, params, m.x, m.y, m.frame))

    def _on_set_mode(self, m: mavlink2.MAVLink_message) -> None:
        if m.base_mode & 1:  # same rule as DO_SET_MODE; the result is only visible in HEARTBEAT
            self.ap.set_mode(m.custom_mode)

    def _on_local_ned(self, m: mavlink2.MAVLink_message) -> None:
        if self.tracker or not guided.handle_position_target_local_ned(
                self.ap, m.coordinate_frame, m.type_mask, m.x, m.y, m.vx, m.vy, m.yaw, m.yaw_rate):
            self.counters.rx_ignored_setpoints += 1

    def _on_global_int(self, m: mavlink2.MAVLink_message) -> None:
        if self.tracker or not guided.handle_position_target_global_int(
                self.ap, m.coordinate_frame, m.type_mask, m.lat_int, m.lon_int, m.vx, m.vy, m.yaw, m.yaw_rate,
                self.geo.to_ne):
            self.counters.rx_ignored_setpoints += 1

    def _on_attitude_target(self, m: mavlink2.MAVLink_message) -> None:
        if self.tracker or not guided.handle_attitude_target(self.ap, m.type_mask, m.q, m.body_yaw_rate, m.thrust):
            self.counters.rx_ignored_setpoints += 1

    def _on_request_data_stream(self, m: mavlink2.MAVLink_message) -> None:
        if m.start_stop in (0, 1):
            self.streams.request_data_stream(m.req_stream_id, m.req_message_rate, m.start_stop == 1)

    def _on_param_list(self, m: mavlink2.MAVLink_message) -> None:
        self.send_banner()
        self._param_queue = list(range(len(self.ap.params)))

    def _param_value(self, index: int, reply_index: int) -> mavlink2.MAVLink_message:
        name, value, mav_type = self.ap.params.entry(index)
        return self.mav.param_value_encode(name.encode(), value, mav_type, len(self.ap.params), reply_index & 0xFFFF)

    def _on_param_read(self, m: mavlink2.MAVLink_message) -> None:
        table = self.ap.params
        if m.param_index >= 0:
            if m.param_index < len(table):
                self.send_now("PARAM_VALUE", self._param_value(m.param_index, m.param_index))
            return
        name = _text(m.param_id)
        index = table.index_of(name)
        if index is not None:  # unknown names are silently ignored; clients retry
            self.send_now("PARAM_VALUE", self._param_value(index, -1))

    def _on_param_set(self, m: mavlink2.MAVLink_message) -> None:
        name = _text(m.param_id)
        result = self.ap.params.set(name, float(m.param_value))
        if not result.accepted:
            return
        if name.startswith("SR0_"):
            self.streams.reset_group(name)
        self.send_now("PARAM_VALUE", self.mav.param_value_encode(name.encode(), result.value, result.mav_type,
                                                                 len(self.ap.params), 0xFFFF))  # uint16 -1

    def _on_mission_request_list(self, m: mavlink2.MAVLink_message) -> None:
        mission_type = getattr(m, "mission_type", 0)
        count = 1 if mission_type == 0 else 0  # an ArduPilot mission always holds home as item 0
        self.send_now("MISSION_COUNT", self.mav.mission_count_encode(m.get_srcSystem(), m.get_srcComponent(),
                                                                     count, mission_type))

    def _on_mission_request(self, m: mavlink2.MAVLink_message) -> None:
        src, comp = m.get_srcSystem(), m.get_srcComponent()
        mission_type = getattr(m, "mission_type", 0)
        if m.seq != 0 or mission_type != 0:
            self.send_now("MISSION_ACK", self.mav.mission_ack_encode(src, comp, mavlink2.MAV_MISSION_INVALID_SEQUENCE,
                                                                     mission_type))
            return
        home = self.ap.home_ne or (0.0, 0.0)
        lat, lon = self.geo.latlon(*home) if self.ap.home_ne is not None else (0.0, 0.0)
        alt = self.geo.origin.alt_m
        if m.get_type() == "MISSION_REQUEST_INT":
            item = self.mav.mission_item_int_encode(src, comp, 0, 0, 16, 0, 1, 0, 0, 0, 0, round(lat * 1e7),
                                                    round(lon * 1e7), alt, 0)
        else:
            item = self.mav.mission_item_encode(src, comp, 0, 0, 16, 0, 1, 0, 0, 0, 0, lat, lon, alt, 0)
        self.send_now(item.get_type(), item)

    def _on_mission_upload(self, m: mavlink2.MAVLink_message) -> None:
        # AUTO is not emulated, so a mission cannot be stored: refuse the upload at once.
        self.send_now("MISSION_ACK", self.mav.mission_ack_encode(m.get_srcSystem(), m.get_srcComponent(),
                                                                 mavlink2.MAV_MISSION_DENIED,
                                                                 getattr(m, "mission_type", 0)))

    def _on_mission_clear(self, m: mavlink2.MAVLink_message) -> None:
        self.send_now("MISSION_ACK", self.mav.mission_ack_encode(m.get_srcSystem(), m.get_srcComponent(),
                                                                 mavlink2.MAV_MISSION_ACCEPTED,
                                                                 getattr(m, "mission_type", 0)))

    def _on_timesync(self, m: mavlink2.MAVLink_message) -> None:
        if m.tc1 == 0:  # a request: answer with our time in ns, echoing ts1
            self.send_now("TIMESYNC", self.mav.timesync_encode(int(self._t * 1e9), m.ts1))

    # ------------------------------------------------------------------ outbound
    def send_now(self, name: str, msg: mavlink2.MAVLink_message) -> None:
        """Pack ``msg`` into the outbox (sent at the next :meth:`poll`)."""
        del name
        mav = self.mav
        if type(msg) is Frame and not mav.signing.sign_outgoing:
            # _pack's fast-frame case written out (a Frame never has a target): all periodic telemetry
            buf = pack_frame(msg, mav.seq, mav.srcSystem, mav.srcComponent)
            mav.seq = (mav.seq + 1) % 256
            c = self.counters
            c.tx_packets += 1
            c.tx_bytes += len(buf)
            self._out.append((buf, None))
            return
        target = None if type(msg) is Frame else getattr(msg, "target_system", 0) or None
        self._out.append((self._pack(msg), target))

    def queue_once(self, name: str) -> None:
        """Send message ``name`` once at the next poll (REQUEST_MESSAGE)."""
        self._once.append(name)

    def send_banner(self) -> None:
        for line in banner_lines(self.sysid, self.tracker):
            self.send_now("STATUSTEXT", self.mav.statustext_encode(6, line.encode()))

    def set_attached(self, attached: bool) -> None:
        """The attachment sensor's state; a change is reported at once (and at 2 Hz anyway)."""
        if attached != self.ctx.attached:
            self.ctx.attached = attached
            if not self.tracker:
                self.queue_once("NAMED_VALUE_INT")

    def _pack(self, msg: mavlink2.MAVLink_message | Frame) -> bytes:
        mav = self.mav
        if type(msg) is Frame and not mav.signing.sign_outgoing:
            buf = pack_frame(msg, mav.seq, mav.srcSystem, mav.srcComponent)
        else:
            if type(msg) is Frame:
                msg = msg.spec.cls(*msg.args)
            buf = msg.pack(mav)
        mav.seq = (mav.seq + 1) % 256
        self.counters.tx_packets += 1
        self.counters.tx_bytes += len(buf)
        return bytes(buf)

    def poll(self, t: float) -> list[tuple[Hashable, bytes]]:
        """Everything due at ``t``: ``(client, datagram)`` pairs to send."""
        self._t = t
        ap = self.ap
        if (t + 1e-9 < self.streams.next_due_s and not self._out and not self._once and not ap.statustexts
                and not ap.events and not self._param_queue):
            return []  # the common case at 50 Hz polling: nothing due
        for key in [k for k, c in self._clients.items() if c.valid and t - c.last_rx_t > self.client_timeout_s]:
            del self._clients[key]
            self.counters.clients_expired += 1
        due = self.streams.due(t)
        texts, ap.statustexts = ap.statustexts, []
        events, ap.events = ap.events, []
        once, self._once = self._once, []
        serving = any(c.valid for c in self._clients.values())
        if not serving:  # nobody listens: skip the encoding work, but keep the schedule
            self._out.clear()
            self._param_queue.clear()
            return []
        for severity, text in texts:
            self.send_now("STATUSTEXT", self.mav.statustext_encode(severity, text.encode()))
        for event in events:
            if event == "home":
                once += ["HOME_POSITION", "GPS_GLOBAL_ORIGIN"]
            elif event == "origin":
                once.append("GPS_GLOBAL_ORIGIN")
            elif event == "wp_reached":
                self.send_now("MISSION_ITEM_REACHED", self.mav.mission_item_reached_encode(0))
        for name in dict.fromkeys(due + once):
            builder = BUILDERS.get(name)
            if builder is None or name not in self.streams.available:
                continue
            msg = builder(self.ctx)
            if msg is not None:
                self.send_now(name, msg)
        for index in self._param_queue[:_PARAMS_PER_POLL]:
            self.send_now("PARAM_VALUE", self._param_value(index, index))
        del self._param_queue[:_PARAMS_PER_POLL]
        return self._route()

    def _route(self) -> list[tuple[Hashable, bytes]]:
        outbox = self._out
        if not outbox:
            return []
        valid = {k: c for k, c in self._clients.items() if c.valid}
        if all(target is None for _, target in outbox):
            # the usual poll (telemetry only): every client gets the same datagrams, so cut them once
            # (same bytes and order as the per-client loop below)
            chunks, parts, size = [], [], 0
            for packet, _ in outbox:
                if parts and size + len(packet) > _MTU:
                    chunks.append(b"".join(parts))
                    parts, size = [], 0
                parts.append(packet)
                size += len(packet)
            chunks.append(b"".join(parts))
            outbox.clear()
            return [(key, chunk) for key in valid for chunk in chunks]
        buffers: dict[Hashable, list[bytes]] = {}
        for packet, target in self._out:
            keys = [k for k, c in valid.items() if target in c.systems] if target is not None else []
            for key in keys or valid:
                buffers.setdefault(key, []).append(packet)
        self._out.clear()
        out: list[tuple[Hashable, bytes]] = []
        for key, packets in buffers.items():
            chunk = b""
            for packet in packets:
                if chunk and len(chunk) + len(packet) > _MTU:
                    out.append((key, chunk))
                    chunk = b""
                chunk += packet
            out.append((key, chunk))
        return out


def _nop(msg: mavlink2.MAVLink_message) -> None:
    del msg


def _text(value: str | bytes) -> str:
    if isinstance(value, bytes):
        value = value.decode("ascii", errors="replace")
    return value.split("\x00", 1)[0]
