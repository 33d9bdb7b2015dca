"""How long the position -> setpoint loop takes in *sim* time, seen from the simulator. Pure.

A tug daemon ticks its core right after each own position (``GLOBAL_POSITION_INT``) and answers with a
velocity setpoint (``SET_POSITION_TARGET_GLOBAL_INT`` / ``_LOCAL_NED``, whose ``time_boot_ms`` is the
daemon's tick time on its clock: the sim clock in a fleet). Per tug this records, for every setpoint,
relative to the sim time of the last position sent to that tug:

- ``stamp``: the daemon's tick time (the setpoint's ``time_boot_ms``) - when the core thought it ran;
- ``arrival``: the sim time at which the simulator read the setpoint off its socket;
- ``applied``: the sim time of the autopilot loop that first uses it (the next loop step).

With a wall-clock delay ``d`` in the daemon and the links, ``arrival`` and ``applied`` grow as ``X d``
at ``--speed X`` (`docs/launch.md`); ``applied`` is what the closed loop sees.

`frame_ids` splits a datagram into MAVLink frames (v1 and v2) and returns their message ids and
payloads; it never raises (garbage ends the scan).
"""

from __future__ import annotations

import statistics
import struct

__all__ = ["LoopDelays", "frame_ids", "GLOBAL_POSITION_INT", "SETPOINT_IDS"]

GLOBAL_POSITION_INT = 33
SETPOINT_IDS = frozenset({84, 86})
"""SET_POSITION_TARGET_LOCAL_NED, SET_POSITION_TARGET_GLOBAL_INT (``time_boot_ms`` first in both)."""


def frame_ids(data: bytes) -> list[tuple[int, bytes]]:
    """(message id, payload) of every whole MAVLink frame in ``data``, in order."""
    out, i, n = [], 0, len(data)
    while i + 8 <= n:
        magic, length = data[i], data[i + 1]
        if magic == 0xFD and i + 12 + length <= n:
            signed = data[i + 2] & 0x01
            msg_id = data[i + 7] | data[i + 8] << 8 | data[i + 9] << 16
            out.append((msg_id, data[i + 10:i + 10 + length]))
            i += 12 + length + (13 if signed else 0)
        elif magic == 0xFE and i + 8 + length <= n:
            out.append((data[i + 5], data[i + 6:i + 6 + length]))
            i += 8 + length
        else:
            break
    return out


def _time_boot_s(payload: bytes) -> float:
    # MAVLink 2 trims trailing zero bytes of a payload: pad before unpacking
    return struct.unpack_from("<I", payload.ljust(4, b"\0"))[0] * 1e-3


class LoopDelays:
    """Per vehicle index: the sim time of the last position sent, and the delays of each setpoint."""

    def __init__(self) -> None:
        self._last_position: dict[int, float] = {}
        self.samples: dict[int, list[tuple[float, float, float]]] = {}
        """Index -> [(stamp, arrival, applied) delay [s]] per setpoint."""

    def positions_sent(self, indices: list[int], sim_t: float) -> None:
        """Vehicles ``indices`` were sent a ``GLOBAL_POSITION_INT`` at ``sim_t``."""
        for index in indices:
            self._last_position[index] = sim_t

    def received(self, index: int, sim_t: float, apply_t: float, data: bytes) -> None:
        """A datagram for vehicle ``index`` was read at ``sim_t``; its commands act at ``apply_t``."""
        t_pos = self._last_position.get(index)
        if t_pos is None:
            return
        for msg_id, payload in frame_ids(data):
            if msg_id in SETPOINT_IDS:
                self.samples.setdefault(index, []).append(
                    (_time_boot_s(payload) - t_pos, sim_t - t_pos, apply_t - t_pos))

    def summary(self, names: dict[int, str] | None = None) -> dict[str, dict[str, object]]:
        """JSON-ready: per vehicle, medians and maxima [ms] and the histogram of ``applied`` [ms]."""
        out: dict[str, dict[str, object]] = {}
        for index, rows in sorted(self.samples.items()):
            cols = list(zip(*rows, strict=True))
            record: dict[str, object] = {"setpoints": len(rows)}
            for name, col in zip(("stamp", "arrival", "applied"), cols, strict=True):
                ms = sorted(v * 1e3 for v in col)
                record[f"{name}_ms"] = {"min": round(ms[0], 2), "median": round(statistics.median(ms), 2),
                                        "p90": round(ms[int(0.9 * (len(ms) - 1))], 2), "max": round(ms[-1], 2)}
            hist: dict[str, int] = {}
            for v in cols[2]:
                key = f"{round(v * 1e3):d}"
                hist[key] = hist.get(key, 0) + 1
            record["applied_hist_ms"] = dict(sorted(hist.items(), key=lambda kv: int(kv[0])))
            out[(names or {}).get(index, str(index))] = record
        return out
