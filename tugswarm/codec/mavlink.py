"""`MavlinkSession`: the sans-IO MAVLink side of one daemon (the h11 ``Connection`` analogue).

Bytes in, `tugswarm.core.vehicle` values out; `tugswarm.core.vehicle` commands in, bytes out. The
session owns everything that is MAVLink-specific state: the receive buffer (a pymavlink ``MAVLink``
object created with ``file=None`` and fed through ``parse_buffer``), the outbound sequence number,
the target ids, the drop/reject counters, link liveness and stream requests. It never touches a
socket or a clock: every call carries the time ``t`` [s] (monotonic, or sim time) from the shell,
so replay can drive the very same object from a log.

Contract (ArduPilot reference §1-3, §6 "Daemon notes"; architecture.md "MAVLink"):

- Identity: our sysid defaults to the vehicle's (companion convention), compid 191
  (ONBOARD_COMPUTER); `on_tick` emits our HEARTBEAT (type 18 ONBOARD_CONTROLLER, autopilot 8
  INVALID) at 1 Hz.
- Inbound filter: only messages from (vehicle sysid, autopilot compid) become events; the attachment
  report (NAMED_VALUE_INT ``TS_ATTACH``) is also accepted from any other component of that system,
  because the magnet sensor may be a companion device. Everything else is *dropped and counted*:
  bad CRC, malformed frames, unknown message ids, other systems, other components, our own echo,
  COMMAND_ACKs addressed to another client. Values that are NaN, infinite or absurd are *rejected and
  counted* (`tugswarm.codec.mavlink_decode`). `receive` never raises.
- Streams: once the vehicle's heartbeat is seen, `on_tick` asks for each stream in ``streams`` with
  MAV_CMD_SET_MESSAGE_INTERVAL and, every ``stream_check_s``, re-asks for any that arrives at less
  than half its rate. If the autopilot refuses SET_MESSAGE_INTERVAL, or a stream is still missing
  after two re-requests, it falls back to REQUEST_DATA_STREAM for that stream's group.
- Velocity setpoints go out as SET_POSITION_TARGET_GLOBAL_INT, frame GLOBAL_INT (5), position and
  acceleration ignored: type_mask 2535 (velocity + yaw as heading) or 3559 (velocity only). We chose
  GLOBAL_INT over LOCAL_NED because Rover silently drops LOCAL_NED targets until an EKF origin
  exists (reference §2.1), and because GLOBAL_INT's vx/vy are plain NED on every Rover version.

MAVLink 2: we import pymavlink's ``dialects.v20.ardupilotmega`` directly, which is MAVLink 2 whatever
``MAVLINK20`` says and however imports were ordered; ``MAVLINK20=1`` only matters to ``mavutil``
(set by `tugswarm.transport.mavlink_link` before importing it). Version-1 frames are still parsed.
Signing is not implemented: signed frames are accepted unverified (pymavlink without a key).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as _ml

from tugswarm.codec import mavlink_decode as _dec
from tugswarm.codec import mavlink_encode as _enc
from tugswarm.codec.errors import DecodeError
from tugswarm.codec.mavlink_encode import MASK_VELOCITY, MASK_VELOCITY_YAW
from tugswarm.core.vehicle import (
    Heartbeat,
    MavCmd,
    MavResult,
    RequestDataStream,
    RequestMessageInterval,
    VehicleCommand,
    VehicleEvent,
    VehicleHeartbeat,
)

__all__ = [
    "MavlinkSession",
    "DEFAULT_STREAMS",
    "STREAM_GROUP",
    "COUNTER_KEYS",
    "DROP_KEYS",
    "MASK_VELOCITY",
    "MASK_VELOCITY_YAW",
    "ONBOARD_COMPID",
]

ONBOARD_COMPID = 191
"""MAV_COMP_ID_ONBOARD_COMPUTER."""


DEFAULT_STREAMS: Mapping[int, float] = {
    _ml.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 10.0,
    _ml.MAVLINK_MSG_ID_GPS_RAW_INT: 5.0,
    _ml.MAVLINK_MSG_ID_ATTITUDE: 10.0,
    _ml.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    _ml.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0,
    _ml.MAVLINK_MSG_ID_EKF_STATUS_REPORT: 1.0,
}
"""Message id -> wanted rate [Hz] for a tug daemon (HEARTBEAT is always sent at 1 Hz)."""

STREAM_GROUP: Mapping[int, int] = {
    _ml.MAVLINK_MSG_ID_SYS_STATUS: 2,  # MAV_DATA_STREAM_EXTENDED_STATUS
    _ml.MAVLINK_MSG_ID_GPS_RAW_INT: 2,
    _ml.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT: 2,
    _ml.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 6,  # POSITION
    _ml.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 6,
    _ml.MAVLINK_MSG_ID_ATTITUDE: 10,  # EXTRA1
    _ml.MAVLINK_MSG_ID_VFR_HUD: 11,  # EXTRA2
    _ml.MAVLINK_MSG_ID_SYSTEM_TIME: 12,  # EXTRA3
    _ml.MAVLINK_MSG_ID_EKF_STATUS_REPORT: 12,
}
"""ArduPilot's stream group (REQUEST_DATA_STREAM id) of each message, reference §3.1."""

DROP_KEYS = ("bad_crc", "malformed", "unknown_msgid", "other_sysid", "other_compid", "own_echo", "not_for_us")
"""Counters of frames dropped before decoding."""

COUNTER_KEYS = ("bytes", "frames", "messages", "events", "ignored", "rejected", "internal_error", "sent", *DROP_KEYS)
"""Every key of `MavlinkSession.counters`."""

_STATUSTEXT_CHUNK = 50
_MAX_CHUNKS = 8
_REFUSED = (MavResult.DENIED, MavResult.UNSUPPORTED, MavResult.FAILED)


class MavlinkSession:
    """One daemon's MAVLink conversation with one vehicle.

    Args:
        vehicle_sysid: the autopilot's system id; messages from any other system are dropped.
        own_sysid: our system id (default: ``vehicle_sysid``, the companion-computer convention).
        own_compid: our component id (191, ONBOARD_COMPUTER).
        vehicle_compid: the autopilot's component id (1) and the target of our commands.
        streams: message id -> wanted rate [Hz]; `DEFAULT_STREAMS` for a tug.
        heartbeat_period_s: our heartbeat period [s].
        stream_check_s: how often [s] the stream rates are checked and re-requested.
        link_timeout_s: the link counts as lost this long [s] after the last vehicle heartbeat.

    Attributes:
        last_heartbeat: the last `VehicleHeartbeat` received, or None.
    """

    def __init__(
        self,
        *,
        vehicle_sysid: int,
        own_sysid: int | None = None,
        own_compid: int = ONBOARD_COMPID,
        vehicle_compid: int = 1,
        streams: Mapping[int, float] = DEFAULT_STREAMS,
        heartbeat_period_s: float = 1.0,
        stream_check_s: float = 3.0,
        link_timeout_s: float = 3.0,
    ) -> None:
        own_sysid = vehicle_sysid if own_sysid is None else own_sysid
        for name, value in (("vehicle_sysid", vehicle_sysid), ("own_sysid", own_sysid)):
            if not 1 <= value <= 255:
                raise ValueError(f"{name}: must be in 1..255, got {value!r}")
        for name, value in (("own_compid", own_compid), ("vehicle_compid", vehicle_compid)):
            if not 0 <= value <= 255:
                raise ValueError(f"{name}: must be in 0..255, got {value!r}")
        for msg_id, rate in streams.items():
            if not (math.isfinite(rate) and rate > 0):
                raise ValueError(f"streams[{msg_id}]: rate must be a positive number of Hz, got {rate!r}")
        for name, value in (("heartbeat_period_s", heartbeat_period_s), ("stream_check_s", stream_check_s),
                            ("link_timeout_s", link_timeout_s)):
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name}: must be > 0, got {value!r}")
        self.vehicle_sysid = vehicle_sysid
        self.vehicle_compid = vehicle_compid
        self.own_sysid = own_sysid
        self.own_compid = own_compid
        self.streams: dict[int, float] = dict(streams)
        self.heartbeat_period_s = heartbeat_period_s
        self.stream_check_s = stream_check_s
        self.link_timeout_s = link_timeout_s
        self.last_heartbeat: VehicleHeartbeat | None = None

        self._mav = _ml.MAVLink(None, srcSystem=own_sysid, srcComponent=own_compid)
        self._mav.robust_parsing = True  # bad frames come back as BAD_DATA messages, not exceptions
        self._counters = dict.fromkeys(COUNTER_KEYS, 0)
        self._rejections: dict[str, int] = {}
        self._t_last = 0.0
        self._next_heartbeat_t: float | None = None
        self._window_start: float | None = None  # None: request every stream on the next tick
        self._window_counts = dict.fromkeys(self.streams, 0)
        self._attempts = dict.fromkeys(self.streams, 0)
        self._interval_refused = False
        self._text: tuple[int, int, list[str]] | None = None  # (id, severity, chunks) being reassembled
        self._decoders: dict[int, Callable[[Any, float], VehicleEvent]] = {
            _ml.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: _dec.decode_global_position,
            _ml.MAVLINK_MSG_ID_GPS_RAW_INT: _dec.decode_gps_raw,
            _ml.MAVLINK_MSG_ID_ATTITUDE: _dec.decode_attitude,
            _ml.MAVLINK_MSG_ID_SYS_STATUS: _dec.decode_sys_status,
            _ml.MAVLINK_MSG_ID_EKF_STATUS_REPORT: _dec.decode_ekf_status,
            _ml.MAVLINK_MSG_ID_SYSTEM_TIME: _dec.decode_system_time,
        }

    # ---------------------------------------------------------------- inbound

    def receive(self, data: bytes, t: float) -> list[VehicleEvent]:
        """Feed received bytes (any split: whole datagrams, stream chunks, single bytes).

        Args:
            data: raw bytes from the link.
            t: receive time [s], stamped by the shell.

        Returns:
            The events completed by these bytes, in arrival order. Bad input is counted in
            `counters` and `rejections`, never raised.
        """
        self._t_last = t
        self._counters["bytes"] += len(data)
        try:
            msgs = self._mav.parse_buffer(data) or []
        except Exception:  # pymavlink with robust_parsing should not raise; if it does, resync
            self._counters["internal_error"] += 1
            self._mav.buf = bytearray()
            self._mav.buf_index = 0
            self._mav.expected_length = _ml.HEADER_LEN_V1 + 2
            return []
        events: list[VehicleEvent] = []
        for msg in msgs:
            self._counters["frames"] += 1
            try:
                events.extend(self._handle(msg, t))
            except DecodeError as err:
                self._counters["rejected"] += 1
                key = f"{err.kind}.{err.reason}"
                self._rejections[key] = self._rejections.get(key, 0) + 1
            except Exception:  # a bug in a decoder must not stop the daemon; it shows in the counters
                self._counters["internal_error"] += 1
        self._counters["events"] += len(events)
        return events

    def _handle(self, msg: Any, t: float) -> list[VehicleEvent]:
        mtype = msg.get_type()
        if mtype == "BAD_DATA":
            self._counters["bad_crc" if "CRC" in msg.reason else "malformed"] += 1
            return []
        if mtype.startswith("UNKNOWN_"):
            self._counters["unknown_msgid"] += 1
            return []
        msg_id = msg.get_msgId()
        src, comp = msg.get_srcSystem(), msg.get_srcComponent()
        if src != self.vehicle_sysid:
            self._counters["other_sysid"] += 1
            return []
        if comp != self.vehicle_compid:
            if comp == self.own_compid and src == self.own_sysid:
                self._counters["own_echo"] += 1
                return []
            if not (msg_id == _ml.MAVLINK_MSG_ID_NAMED_VALUE_INT and msg.name == _dec.ATTACH_NAME):
                self._counters["other_compid"] += 1
                return []
        self._counters["messages"] += 1
        if msg_id in self._window_counts:
            self._window_counts[msg_id] += 1
        decoder = self._decoders.get(msg_id)
        if decoder is not None:
            return [decoder(msg, t)]
        if msg_id == _ml.MAVLINK_MSG_ID_HEARTBEAT:
            return self._on_heartbeat(msg, t)
        if msg_id == _ml.MAVLINK_MSG_ID_COMMAND_ACK:
            return self._on_command_ack(msg, t)
        if msg_id == _ml.MAVLINK_MSG_ID_STATUSTEXT:
            return self._on_statustext(msg, t)
        if msg_id == _ml.MAVLINK_MSG_ID_NAMED_VALUE_INT and msg.name == _dec.ATTACH_NAME:
            return [_dec.decode_attachment(msg, t)]
        self._counters["ignored"] += 1
        return []

    def _on_heartbeat(self, msg: Any, t: float) -> list[VehicleEvent]:
        event = _dec.decode_heartbeat(msg, t)
        if not self.link_alive(t):
            self._window_start = None  # (re)connected: the vehicle may have rebooted, ask again now
        self.last_heartbeat = event
        return [event]

    def _on_command_ack(self, msg: Any, t: float) -> list[VehicleEvent]:
        # ArduPilot fills target_* with the requester; an ACK for another client on a shared link is
        # not an answer to us (MAVSDK applies the same rule, reference §1.5).
        if msg.target_system not in (0, self.own_sysid) or (
            msg.target_system != 0 and msg.target_component not in (0, self.own_compid)
        ):
            self._counters["not_for_us"] += 1
            return []
        if msg.command == MavCmd.SET_MESSAGE_INTERVAL and msg.result in _REFUSED:
            self._interval_refused = True
        return [_dec.decode_command_ack(msg, t)]

    def _on_statustext(self, msg: Any, t: float) -> list[VehicleEvent]:
        # MAVLink 2 splits long texts into 50-char chunks sharing a non-zero id; the last chunk is
        # shorter than 50 chars (or NUL-terminated). id 0 means a single, complete text.
        text_id, severity, text = msg.id, msg.severity, msg.text
        out: list[VehicleEvent] = []
        if self._text is not None and (text_id == 0 or self._text[0] != text_id):
            stale_id, stale_severity, chunks = self._text  # the rest of that text was lost: flush it
            self._text = None
            out.append(_dec.decode_statustext(stale_severity, "".join(chunks), t))
        if text_id == 0:
            out.append(_dec.decode_statustext(severity, text, t))
            return out
        if self._text is None:
            self._text = (text_id, severity, [])
        self._text[2].append(text)
        if len(text) < _STATUSTEXT_CHUNK or len(self._text[2]) >= _MAX_CHUNKS:
            _id, first_severity, chunks = self._text
            self._text = None
            out.append(_dec.decode_statustext(first_severity, "".join(chunks), t))
        return out

    # ---------------------------------------------------------------- outbound

    def encode(self, command: VehicleCommand) -> bytes:
        """One command -> one MAVLink 2 frame, addressed to the vehicle, with the next sequence number.

        Raises:
            TypeError: ``command`` is not a `tugswarm.core.vehicle` command.
        """
        msg = _enc.build(self._mav, self.vehicle_sysid, self.vehicle_compid, self._t_last, command)
        return self._pack(msg)

    def _pack(self, msg: Any) -> bytes:
        buf = msg.pack(self._mav)
        self._mav.seq = (self._mav.seq + 1) % 256  # MAVLink.send would do this; we never call send
        self._counters["sent"] += 1
        return buf

    def on_tick(self, t: float) -> list[bytes]:
        """Periodic work at time ``t`` [s]: our heartbeat when due, stream (re-)requests while linked.

        Call it at any rate >= 1 Hz (the control tick is fine); it sends only what is due.
        """
        self._t_last = t
        out: list[bytes] = []
        if self._next_heartbeat_t is None or t >= self._next_heartbeat_t:
            out.append(self.encode(Heartbeat()))
            due = (self._next_heartbeat_t or t) + self.heartbeat_period_s
            self._next_heartbeat_t = due if due > t else t + self.heartbeat_period_s
        if not self.link_alive(t):
            self._window_start = None
        elif self._window_start is None or t - self._window_start >= self.stream_check_s:
            out.extend(self.encode(cmd) for cmd in self._stream_requests(t))
        return out

    def _stream_requests(self, t: float) -> list[VehicleCommand]:
        first = self._window_start is None
        window = 0.0 if first else t - self._window_start  # type: ignore[operator]
        requests: list[VehicleCommand] = []
        groups: dict[int, int] = {}
        for msg_id, rate in self.streams.items():
            if not first and self._window_counts[msg_id] >= 0.5 * rate * window:
                self._attempts[msg_id] = 0
                continue
            self._attempts[msg_id] += 1
            requests.append(RequestMessageInterval(msg_id=msg_id, interval_s=1.0 / rate))
            group = STREAM_GROUP.get(msg_id)
            if group is not None and (self._interval_refused or self._attempts[msg_id] >= 3):
                groups[group] = max(groups.get(group, 0), math.ceil(rate))
        requests.extend(RequestDataStream(stream_id=g, rate_hz=r) for g, r in sorted(groups.items()))
        self._window_start = t
        self._window_counts = dict.fromkeys(self.streams, 0)
        return requests

    # ---------------------------------------------------------------- state

    def link_alive(self, t: float) -> bool:
        """True while the last vehicle heartbeat is at most ``link_timeout_s`` older than ``t``."""
        hb = self.last_heartbeat
        return hb is not None and t - hb.t <= self.link_timeout_s

    @property
    def last_heartbeat_t(self) -> float | None:
        """Receive time [s] of the last vehicle heartbeat, or None."""
        return None if self.last_heartbeat is None else self.last_heartbeat.t

    @property
    def counters(self) -> dict[str, int]:
        """A snapshot of every counter in `COUNTER_KEYS` plus ``"dropped"`` (the sum of `DROP_KEYS`)."""
        snap = dict(self._counters)
        snap["dropped"] = sum(self._counters[k] for k in DROP_KEYS)
        return snap

    @property
    def rejections(self) -> dict[str, int]:
        """Rejected messages by ``"<MESSAGE>.<field>"`` (e.g. ``"GLOBAL_POSITION_INT.lat"``)."""
        return dict(self._rejections)

    @property
    def stream_attempts(self) -> dict[int, int]:
        """Consecutive unsatisfied requests per stream (0 = arriving at >= half the wanted rate)."""
        return dict(self._attempts)
