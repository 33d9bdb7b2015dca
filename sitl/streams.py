"""Message scheduling by sim time: ArduPilot's stream groups, message intervals and one-shot requests.

Model (``GCS_MAVLink_Parameters.cpp``, ``GCS_Common.cpp``, reference §3.1-3.2): every streamed message
has an interval. A message in a group (``SR0_EXT_STAT``...) defaults to ``1 / group rate``;
REQUEST_DATA_STREAM sets the group's rate parameter (in RAM, not saved) and re-initialises the
intervals of all the group's messages, overriding earlier SET_MESSAGE_INTERVALs, as ArduPilot does;
MAV_CMD_SET_MESSAGE_INTERVAL overrides one message (0 = back to its default, -1 = off). HEARTBEAT is
1 Hz and the attachment sensor's NAMED_VALUE_INT 2 Hz outside any group. Intervals shorter than the
caller's poll period are served once per poll (the physics rate caps the send rate).

Due times lie on a grid of sim time: after its first send a message with interval ``T`` is due at the
multiples of ``T`` (from sim time 0), not at its request time plus multiples of ``T``. So every
vehicle's 10 Hz messages leave in the same poll, whenever each client asked for them: a fleet's
daemons read their positions, attitudes and GPS fixes at the same sim instants in every run and at
every ``--speed`` (the sim-clock sync points, `tugswarm.fleet.pacing`, freeze the clock there).

Pure.
"""

from __future__ import annotations

import math

from sitl.params import ParamTable

__all__ = ["StreamScheduler", "GROUPS", "STREAM_IDS", "FIXED_DEFAULTS_S"]

GROUPS: dict[str, tuple[str, ...]] = {
    "SR0_RAW_SENS": (),
    "SR0_EXT_STAT": ("SYS_STATUS", "GPS_RAW_INT", "NAV_CONTROLLER_OUTPUT", "POSITION_TARGET_GLOBAL_INT"),
    "SR0_RC_CHAN": ("SERVO_OUTPUT_RAW",),
    "SR0_RAW_CTRL": (),
    "SR0_POSITION": ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED"),
    "SR0_EXTRA1": ("ATTITUDE",),
    "SR0_EXTRA2": ("VFR_HUD",),
    "SR0_EXTRA3": ("SYSTEM_TIME", "EKF_STATUS_REPORT"),
}
"""The Rover-relevant members of each stream group that this emulator can send."""

STREAM_IDS: dict[int, str] = {
    1: "SR0_RAW_SENS", 2: "SR0_EXT_STAT", 3: "SR0_RC_CHAN", 4: "SR0_RAW_CTRL", 6: "SR0_POSITION",
    10: "SR0_EXTRA1", 11: "SR0_EXTRA2", 12: "SR0_EXTRA3",
}
"""MAV_DATA_STREAM ids of REQUEST_DATA_STREAM (0 = all of them)."""

FIXED_DEFAULTS_S: dict[str, float | None] = {
    "HEARTBEAT": 1.0,
    "NAMED_VALUE_INT": 0.5,
    "HOME_POSITION": None,
    "GPS_GLOBAL_ORIGIN": None,
    "AUTOPILOT_VERSION": None,
    "EXTENDED_SYS_STATE": None,
}
"""Messages outside the groups and their default intervals (None = only on request)."""

_MAX_INTERVAL_S = 60.0


def _next_on_grid(t: float, interval: float) -> float:
    """The first multiple of ``interval`` after ``t`` (sim time 0 is on every grid)."""
    return (math.floor(t / interval + 1e-9) + 1) * interval


class StreamScheduler:
    """Intervals and due times of the messages one vehicle may stream.

    Args:
        params: the vehicle's table (the SR0_* group rates live there).
        available: names of the messages this vehicle can build (others are never scheduled).
    """

    def __init__(self, params: ParamTable, available: frozenset[str]) -> None:
        self._params = params
        self.available = available
        self._group_of = {m: g for g, members in GROUPS.items() for m in members if m in available}
        self.intervals: dict[str, float | None] = {}
        self._next_due: dict[str, float] = {}
        self.next_due_s = -math.inf
        """Earliest due time of any stream (a poll before it has nothing to send)."""
        for name in sorted(available):
            self.intervals[name] = self.default_interval(name)

    def default_interval(self, name: str) -> float | None:
        """The interval a message has with no override [s], None when not streamed."""
        group = self._group_of.get(name)
        if group is not None:
            rate = self._params.stream_rate_hz(group)
            return 1.0 / rate if rate > 0.0 else None
        return FIXED_DEFAULTS_S.get(name)

    def knows(self, name: str) -> bool:
        return name in self.available

    def set_interval(self, name: str, interval_s: float | None) -> None:
        """Override one message (None = stop); the next send is due one interval after the last."""
        if interval_s is not None:
            interval_s = min(max(interval_s, 0.001), _MAX_INTERVAL_S)
        self.intervals[name] = interval_s
        self._next_due.pop(name, None)
        self.next_due_s = -math.inf

    def reset_to_default(self, name: str) -> None:
        self.set_interval(name, self.default_interval(name))

    def request_data_stream(self, stream_id: int, rate_hz: int, start: bool) -> None:
        """REQUEST_DATA_STREAM: set the group rate(s) and re-initialise their messages' intervals."""
        if stream_id == 0:
            groups = list(STREAM_IDS.values())
        elif stream_id in STREAM_IDS:
            groups = [STREAM_IDS[stream_id]]
        else:
            return
        for group in groups:
            self._params.set(group, float(rate_hz) if start else 0.0)
            self.reset_group(group)

    def reset_group(self, group: str) -> None:
        """Re-initialise the intervals of a group's messages from its rate parameter."""
        for name in GROUPS.get(group, ()):
            if name in self.available:
                self.reset_to_default(name)

    def interval_us(self, name: str) -> int:
        """For MESSAGE_INTERVAL: microseconds, -1 when not streaming."""
        interval = self.intervals.get(name)
        return -1 if interval is None else round(interval * 1e6)

    def due(self, t: float) -> list[str]:
        """Names of the messages due at ``t``, advancing their next due times."""
        if t + 1e-9 < self.next_due_s:
            return []
        out = []
        next_due = self._next_due
        for name, interval in self.intervals.items():
            if interval is None:
                continue
            due_t = next_due.get(name)
            if due_t is None:
                next_due[name] = _next_on_grid(t, interval)
                out.append(name)
            elif t + 1e-9 >= due_t:
                # keep the grid; after a long gap go on from its next point instead of sending a burst
                nxt = due_t + interval
                next_due[name] = nxt if nxt > t else _next_on_grid(t, interval)
                out.append(name)
        self.next_due_s = min(next_due.values(), default=math.inf)
        return out
