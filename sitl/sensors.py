"""GPS and compass models: white noise, a GPS bias random walk, sample rates and latency. Vectorised.

PURE: every random draw comes from the ``numpy.random.Generator`` passed in (one per sensor bank), so a
seed reproduces every measurement bit for bit; time is the caller's simulated time.

Outputs are in the world ENU frame: GPS position of the body origin ``(x, y)`` [m] and its world
velocity ``(vx, vy)`` [m/s]; compass yaw CCW from east in (-pi, pi] [rad] and the gyro yaw rate
[rad/s]. Converting to latitude/longitude, NED or a compass heading is the autopilot emulation's job
(``tugswarm.core.frames``).

Timing: each body's sensor samples on its own grid ``t0_i + k / rate_hz`` (phases ``t0_i`` drawn once,
uniform over one period, so a fleet's fixes do not all land in the same physics step); samples are taken
at the first physics step at or after the grid time. A sample measured at ``t_s`` becomes available at
``t_s + latency_s`` (a FIFO queue; the latency is constant, so order is preserved), and
:meth:`GpsBank.pop_available` hands out everything whose ``available_t_s`` has passed.

GPS noise: ``z = p + b + n``, ``n ~ N(0, noise_sigma_m^2 I)`` white per fix, ``b`` a random walk
``b <- b + bias_walk_mps * sqrt(1/rate_hz) * N(0, I)`` (units m/sqrt(s)) starting at 0; the
velocity gets its own white noise. Defaults are RTK-like (2 cm), because the Fig. 1 rig works at
centimetre scale; a plain u-blox fix (1-2 m) would make capture on a 2 m barge impossible.
"""

from __future__ import annotations

import heapq
import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, fields
from typing import NamedTuple

import numpy as np

__all__ = ["GpsParams", "CompassParams", "GpsReading", "CompassReading", "GpsBank", "CompassBank", "BARGE"]

BARGE = -1
"""``source`` of readings from the barge's own pose tracker."""

_EPS_T = 1e-9  # time comparisons on the physics grid
_TWO_PI = 2.0 * math.pi
_NORMAL_BLOCK = 512


@dataclass(frozen=True, slots=True)
class GpsParams:
    """GPS receiver model. Raises ValueError naming the field when out of range."""

    rate_hz: float = 5.0
    noise_sigma_m: float = 0.02
    bias_walk_m_per_sqrt_s: float = 0.002
    velocity_sigma_mps: float = 0.02
    latency_s: float = 0.1

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{f.name}: must be finite and >= 0, got {value}")
        if not 0.5 <= self.rate_hz <= 50.0:
            raise ValueError(f"rate_hz: must be in 0.5..50 Hz, got {self.rate_hz}")
        if self.latency_s > 2.0:
            raise ValueError(f"latency_s: must be <= 2 s, got {self.latency_s}")


@dataclass(frozen=True, slots=True)
class CompassParams:
    """Compass (heading) and yaw-rate gyro model. Raises ValueError naming the field when out of range."""

    rate_hz: float = 10.0
    noise_sigma_rad: float = 0.01
    gyro_sigma_rps: float = 0.005
    latency_s: float = 0.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{f.name}: must be finite and >= 0, got {value}")
        if not 0.5 <= self.rate_hz <= 200.0:
            raise ValueError(f"rate_hz: must be in 0.5..200 Hz, got {self.rate_hz}")
        if self.latency_s > 2.0:
            raise ValueError(f"latency_s: must be <= 2 s, got {self.latency_s}")


class GpsReading(NamedTuple):
    """One GPS fix of one body (world ENU).

    An immutable NamedTuple rather than a frozen dataclass (like :class:`sitl.autopilot.NavState`): a
    fleet makes hundreds per second and a frozen dataclass costs three times more to construct.
    """

    t_s: float
    """Measurement (validity) time [s of sim time]."""
    available_t_s: float
    """When the fix left the receiver: ``t_s + latency_s``."""
    source: int
    """Tug index, or :data:`BARGE`."""
    x_m: float
    y_m: float
    vx_mps: float
    vy_mps: float
    h_acc_m: float
    """The receiver's stated 1-sigma horizontal accuracy (the model's noise sigma)."""


class CompassReading(NamedTuple):
    """One heading measurement of one body: yaw CCW from east (-pi, pi] and gyro yaw rate (a NamedTuple,
    as :class:`GpsReading`)."""

    t_s: float
    available_t_s: float
    source: int
    yaw_rad: float
    yaw_rate_rps: float


class _Bank:
    # Scheduling is a heap of (next sample time, body): a physics step pops the k bodies due, in
    # O(k log n), instead of scanning all n times with numpy (several calls of ~1 us each per step).
    # Normal draws come from a block drawn ahead (a generator's normals are the same values whether
    # drawn one call per fix or many at once, in order), so a step does not pay a numpy call per bank.
    __slots__ = ("n", "period", "latency", "rng", "queue", "sources", "_source_ids", "_next_min", "_heap", "_normals",
                 "_used")

    def __init__(self, rate_hz: float, latency_s: float, n: int, rng: np.random.Generator,
                 sources: np.ndarray | None) -> None:
        self.n = n
        self.period = 1.0 / rate_hz
        self.latency = latency_s
        self.rng = rng
        self._heap = [(t0, i) for i, t0 in enumerate(rng.uniform(0.0, self.period, n).tolist())]
        heapq.heapify(self._heap)
        self._next_min = self._heap[0][0] if n else math.inf
        self.queue: deque[GpsReading | CompassReading] = deque()
        self.sources = np.arange(n) if sources is None else np.asarray(sources)
        self._source_ids = [int(x) for x in self.sources]  # as Python ints, for the readings
        self._normals: list[float] = []
        self._used = 0

    def _standard_normal(self, count: int) -> list[float]:
        """The next ``count`` values of ``rng.standard_normal`` (as ``standard_normal(count)`` would give)."""
        used = self._used
        if used + count > len(self._normals):
            self._normals = self._normals[used:] + self.rng.standard_normal(max(_NORMAL_BLOCK, count)).tolist()
            used = 0
        self._used = used + count
        return self._normals[used:used + count]

    def due(self, t: float) -> bool:
        """True when at least one body's sample is due at ``t`` (cheap: one float compare)."""
        return t + _EPS_T >= self._next_min

    def _due(self, t: float) -> list[int] | None:
        """Indices (ascending) of the bodies due at ``t``, their next sample times advanced."""
        if t + _EPS_T < self._next_min:  # the common case: nobody due this physics step
            return None
        heap, period, limit = self._heap, self.period, t + _EPS_T
        due = []
        while heap and heap[0][0] <= limit:
            due.append(heapq.heappop(heap))
        for t_i, i in due:
            nt = t_i + period  # stay on the grid; if the caller skipped time, jump ahead instead of bursting
            heapq.heappush(heap, (t + period if nt <= t else nt, i))
        self._next_min = heap[0][0]
        indices = [i for _, i in due]
        if len(indices) > 1:
            indices.sort()
        return indices

    def pop_available(self, t: float) -> list[GpsReading | CompassReading]:
        """Remove and return every queued reading with ``available_t_s <= t``, oldest first."""
        out = []
        q = self.queue
        while q and q[0].available_t_s <= t + _EPS_T:
            out.append(q.popleft())
        return out


class GpsBank(_Bank):
    """GPS receivers of ``n`` bodies (one generator for the bank).

    Args:
        params: receiver model.
        n: number of bodies.
        rng: generator for phases, noise and bias walk.
        sources: ``source`` ids to stamp on readings (default ``0..n-1``).
    """

    __slots__ = ("params", "bias")

    def __init__(self, params: GpsParams, n: int, rng: np.random.Generator,
                 sources: np.ndarray | None = None) -> None:
        super().__init__(params.rate_hz, params.latency_s, n, rng, sources)
        self.params = params
        self.bias = np.zeros((n, 2))
        """(n, 2) current bias of each receiver [m] (ground truth for evaluation)."""

    def sample(self, t: float, pos: np.ndarray, vel: np.ndarray | Callable[[int], tuple[float, float]]) -> None:
        """Take the fixes due at time ``t`` from true positions (n, 2) and velocities and queue them.

        ``vel`` is an (n, 2) array, or a function of the body index returning its ``(vx, vy)``, so that a
        caller can compute the velocities of just the few bodies sampled this step.
        """
        due = self._due(t)
        if due is None:
            return
        p, k = self.params, len(due)
        # one draw: bias step, position noise, velocity noise. A physics step has a few fixes due, so the
        # arithmetic is done on Python floats (numpy calls would cost more than the math; same results)
        w = self._standard_normal(6 * k)  # standard_normal((3, k, 2)) flattened: bias steps, position, velocity
        walk = p.bias_walk_m_per_sqrt_s * math.sqrt(self.period)
        sigma, vsigma = p.noise_sigma_m, p.velocity_sigma_mps
        avail = t + self.latency
        bias, src, queue = self.bias, self._source_ids, self.queue
        for j, i in enumerate(due):  # .item(): a Python float straight from the array
            jb, jp, jv = 2 * j, 2 * (k + j), 2 * (2 * k + j)
            bx = bias.item(i, 0) + walk * w[jb]
            by = bias.item(i, 1) + walk * w[jb + 1]
            bias[i, 0], bias[i, 1] = bx, by
            vx, vy = vel(i) if callable(vel) else (float(vel[i, 0]), float(vel[i, 1]))
            queue.append(GpsReading(t, avail, src[i], float(pos[i, 0]) + bx + sigma * w[jp],
                                    float(pos[i, 1]) + by + sigma * w[jp + 1], vx + vsigma * w[jv],
                                    vy + vsigma * w[jv + 1], sigma))


class CompassBank(_Bank):
    """Compasses (plus yaw-rate gyros) of ``n`` bodies; arguments as for :class:`GpsBank`."""

    __slots__ = ("params",)

    def __init__(self, params: CompassParams, n: int, rng: np.random.Generator,
                 sources: np.ndarray | None = None) -> None:
        super().__init__(params.rate_hz, params.latency_s, n, rng, sources)
        self.params = params

    def sample(self, t: float, yaw: np.ndarray, yaw_rate: np.ndarray) -> None:
        """Take the headings due at ``t`` from true yaw and yaw rate (n,) and queue them."""
        due = self._due(t)
        if due is None:
            return
        p = self.params
        k = len(due)
        w = self._standard_normal(2 * k)  # standard_normal((2, k)) flattened: heading noise, then gyro noise
        sigma, gsigma = p.noise_sigma_rad, p.gyro_sigma_rps
        avail = t + self.latency
        src, queue = self._source_ids, self.queue
        for j, i in enumerate(due):  # Python floats, as in GpsBank.sample
            z = float(yaw[i]) + sigma * w[j]
            z = math.pi - (math.pi - z) % _TWO_PI  # wrap to (-pi, pi]
            queue.append(CompassReading(t, avail, src[i], z, float(yaw_rate[i]) + gsigma * w[k + j]))
