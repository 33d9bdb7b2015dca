"""The tug's estimators: its own state, the barge's pose and motion, and neighbour tracks.

Built on `tugswarm.core.kalman` (filterpy EKFs with gating, in the ENU world frame). This module
turns measurements in the units the rest of the core speaks (world-frame metres, ENU yaw) into
measurement vectors, Jacobians and noise, and reads estimates back out as frozen values.

- `OwnEstimator`: constant velocity + constant turn rate of heading, from the autopilot's position
  and ground velocity (GLOBAL_POSITION_INT, converted to ENU by the caller) and its heading and
  yaw rate (ATTITUDE). The position noise comes from the receiver's reported accuracy when there
  is one (GPS_RAW_INT ``h_acc``), otherwise from `EstimatorParams.gps_pos_std_m`. A refused fix is
  never restarted from (a jumped GPS must not steer the boat); a heading refused
  ``reinit_after_rejects`` times in a row restarts the yaw alone (the hull was turned by a force the
  model has no input for).
- `BargeEstimator`: rigid-body pose ``(x, y, yaw)``, body velocities and yaw rate, from the barge
  topic (position, yaw, world velocity, yaw rate, covariance). The velocity measurement is
  nonlinear in the state (``v_world = R(yaw) [u, v]``), so this one is a genuine EKF.
- `NeighbourTrack`: a constant-velocity track from a neighbour's published state, updated at the
  message's own timestamp and predicted to "now" (latency compensation).

Out-of-order own measurements: the shell stamps receive times from several queues, so an own
measurement may arrive a few milliseconds "before" the track's time. Those within
``reorder_slack_s`` are fused at the track's time (a negligible error); older ones are refused.

Pure: numpy only, plus the kalman module. Textbook letters are allowed in this module.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tugswarm.core.kalman import BARGE_MODEL, CV_MODEL, OWN_MODEL, EstimatorParams, Track, Verdict, wrap_angle

__all__ = [
    "EstimatorParams",
    "Verdict",
    "OwnEstimate",
    "BargeEstimate",
    "TrackEstimate",
    "OwnEstimator",
    "BargeEstimator",
    "NeighbourTrack",
]

_REORDER_SLACK_S = 0.05
_H_POS_VEL = np.eye(4, 6)  # [x, y, vx, vy] out of the own state
_H_POS = np.eye(2, 6)
_H_HEADING = np.zeros((2, 6))
_H_HEADING[0, 4] = _H_HEADING[1, 5] = 1.0
_H_YAW = _H_HEADING[:1]
# The same measurements as slices of the state (Track.update's ``select``: H is those rows of the identity).
_S_POS_VEL, _S_POS, _S_HEADING, _S_YAW = slice(0, 4), slice(0, 2), slice(4, 6), slice(4, 5)


@dataclass(frozen=True, slots=True)
class OwnEstimate:
    """The own tug's estimate at time ``t`` (ENU world frame)."""

    t: float
    position_m: np.ndarray
    """(2,) [m]."""
    velocity_mps: np.ndarray
    """(2,) ground velocity [m/s]."""
    yaw_rad: float
    """Heading as ENU yaw [rad], CCW from east."""
    yaw_rate_radps: float
    position_cov_m2: np.ndarray
    """(2, 2) position covariance [m^2]."""
    heading_known: bool
    """False until a heading was measured (the yaw is then a guess with a pi-sized sigma)."""


@dataclass(frozen=True, slots=True)
class BargeEstimate:
    """The barge's estimate at time ``t`` (ENU world frame)."""

    t: float
    position_m: np.ndarray
    yaw_rad: float
    velocity_mps: np.ndarray
    """(2,) world-frame velocity of the barge's origin [m/s]."""
    yaw_rate_radps: float
    cov: np.ndarray
    """(3, 3) covariance of (x, y, yaw)."""


@dataclass(frozen=True, slots=True)
class TrackEstimate:
    """A neighbour's estimate predicted to ``t``."""

    t: float
    position_m: np.ndarray
    velocity_mps: np.ndarray
    position_cov_m2: np.ndarray


def _rot(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s], [s, c]])


class OwnEstimator:
    """The own tug. ``track`` is None until the first accepted fix."""

    __slots__ = ("params", "track", "heading_known", "_pending_heading", "_R_heading", "_R_yaw", "_R_fix")

    def __init__(self, params: EstimatorParams) -> None:
        self.params = params
        self.track: Track | None = None
        self.heading_known = False
        self._pending_heading: tuple[float, float] | None = None
        # Measurement noise is constant per sensor (the fix's only changes with the receiver's
        # reported accuracy): built once, not per message. Tracks never modify an R.
        self._R_heading = np.diag([params.heading_std_rad**2, params.yaw_rate_std_radps**2])
        self._R_yaw = np.eye(1) * params.heading_std_rad**2
        self._R_fix: tuple[float, np.ndarray, np.ndarray] | None = None  # (sigma, R pos+vel, R pos)

    def _time(self, t: float) -> float | None:
        assert self.track is not None
        if t >= self.track.t:
            return t
        return self.track.t if t >= self.track.t - _REORDER_SLACK_S else None

    def update_fix(
        self, t: float, position_m: np.ndarray, velocity_mps: np.ndarray | None, pos_std_m: float | None = None
    ) -> Verdict:
        """Fuse a position (and ground velocity, when known) measured at ``t``.

        Never `Verdict.RESET`: a refused jump is accepted only once the prediction is uncertain
        enough to explain it (see the comment below).
        """
        p = self.params
        sp = max(pos_std_m if pos_std_m is not None else p.gps_pos_std_m, p.min_pos_std_m)
        pos = np.asarray(position_m, dtype=float)
        vel = None if velocity_mps is None else np.asarray(velocity_mps, dtype=float)

        def init() -> tuple[np.ndarray, np.ndarray]:
            yaw, yaw_var = 0.0, math.pi**2
            if self._pending_heading is not None:
                yaw, yaw_var = self._pending_heading[0], p.heading_std_rad**2
            v0 = vel if vel is not None else np.zeros(2)
            v_var = p.gps_vel_std_mps**2 if vel is not None else p.init_vel_std_mps**2
            x0 = np.array([pos[0], pos[1], v0[0], v0[1], yaw, 0.0])
            P0 = np.diag([sp**2, sp**2, v_var, v_var, yaw_var, p.yaw_rate_std_radps**2 * 4.0])
            return x0, P0

        if self.track is not None and not self.track.finite:
            self.track = None  # corrupted (it cannot happen from valid inputs): start again from this fix
        if self.track is None:
            x0, P0 = init()
            self.track = Track(OWN_MODEL, x0, P0, t, p)
            self.heading_known = self._pending_heading is not None
            return Verdict.ACCEPTED
        tm = self._time(t)
        if tm is None:
            return Verdict.OUT_OF_ORDER
        if self._R_fix is None or self._R_fix[0] != sp:
            self._R_fix = (sp, np.diag([sp**2, sp**2, p.gps_vel_std_mps**2, p.gps_vel_std_mps**2]), np.eye(2) * sp**2)
        if vel is not None:
            z, H, R, sel = np.concatenate([pos, vel]), _H_POS_VEL, self._R_fix[1], _S_POS_VEL
        else:
            z, H, R, sel = pos, _H_POS, self._R_fix[2], _S_POS
        # No reinit for the own tug: a position that jumps away is held off until the prediction's
        # covariance has grown enough to explain it (tens of seconds for 50 m), while the node
        # holds the tug. Restarting on the jumped fix after a few samples would steer the boat
        # by a possibly wrong GPS.
        return self.track.update(tm, z, H, R, source="fix", select=sel)

    def update_heading(self, t: float, yaw_rad: float, yaw_rate_radps: float | None) -> Verdict:
        """Fuse a heading (ENU yaw) and optionally a yaw rate, measured at ``t``."""
        self._pending_heading = (wrap_angle(yaw_rad), 0.0 if yaw_rate_radps is None else yaw_rate_radps)
        if self.track is None:
            return Verdict.ACCEPTED  # remembered: it seeds the heading of the first fix
        tm = self._time(t)
        if tm is None:
            return Verdict.OUT_OF_ORDER
        if yaw_rate_radps is not None:
            z, H, R, sel = np.array([yaw_rad, yaw_rate_radps]), _H_HEADING, self._R_heading, _S_HEADING
        else:
            z, H, R, sel = np.array([yaw_rad]), _H_YAW, self._R_yaw, _S_YAW
        track = self.track

        def restart_heading() -> tuple[np.ndarray, np.ndarray]:
            # The autopilot's heading is a primary sensor: refused ten times in a row, it is right and the
            # filter is wrong (the hull was turned by a force the model has no input for: a magnet
            # capture, a collision, a human). Only yaw (and yaw rate, if measured) restart from it; the
            # position and velocity keep their state, their cross-covariance with the heading dropped.
            x, P = track.predicted(tm)
            rows = [4] if yaw_rate_radps is None else [4, 5]
            x[rows] = z
            P[rows, :] = 0.0
            P[:, rows] = 0.0
            P[rows, rows] = np.diag(R)
            return x, P

        verdict = track.update(tm, z, H, R, angles=(0,), reinit=restart_heading, source="heading", select=sel)
        if verdict.used:
            self.heading_known = True
        return verdict

    def position_at(self, t: float) -> np.ndarray | None:
        """The predicted position at ``t`` alone (no covariance: cheaper); None before the first fix."""
        return None if self.track is None else self.track.predicted_state(t)[0:2]

    def estimate(self, t: float) -> OwnEstimate | None:
        """The estimate predicted to ``t``; None before the first fix."""
        if self.track is None:
            return None
        x, P = self.track.predicted(t)
        return OwnEstimate(
            t=t,
            position_m=x[0:2],
            velocity_mps=x[2:4],
            yaw_rad=float(x[4]),
            yaw_rate_radps=float(x[5]),
            position_cov_m2=P[0:2, 0:2],
            heading_known=self.heading_known,
        )


_H_BARGE_POSE = np.eye(3, 6)  # [x, y, yaw] out of the barge state
_S_BARGE_POSE = slice(0, 3)


def _barge_motion_h(x: np.ndarray) -> np.ndarray:
    # World velocity of the barge origin and its yaw rate: v = R(yaw) [u, v], r. On Python floats
    # (numpy scalars cost several times more per operation), like the models' F and Q.
    _px, _py, yaw, u, v, r = x.tolist()
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([c * u - s * v, s * u + c * v, r])


def _barge_motion_H(x: np.ndarray) -> np.ndarray:
    _px, _py, yaw, u, v, _r = x.tolist()
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([
        [0.0, 0.0, -s * u - c * v, c, -s, 0.0],
        [0.0, 0.0, c * u - s * v, s, c, 0.0],
        [0.0, 0.0, 0.0, 0.0, 0.0, 1.0],
    ])


class BargeEstimator:
    """The barge, from its published pose. ``track`` is None until the first pose."""

    __slots__ = ("params", "track", "_cov_default", "_floor", "_R_motion")

    def __init__(self, params: EstimatorParams) -> None:
        self.params = params
        self.track: Track | None = None
        p = params  # the noise that does not come with the message, built once
        self._cov_default = np.diag([p.barge_pos_std_m**2, p.barge_pos_std_m**2, p.barge_yaw_std_rad**2])
        self._floor = np.diag([p.min_pos_std_m**2, p.min_pos_std_m**2, 1e-6])
        self._R_motion = np.diag([p.barge_vel_std_mps**2, p.barge_vel_std_mps**2, p.barge_yaw_rate_std_radps**2])

    def update_pose(
        self,
        t: float,
        position_m: np.ndarray,
        yaw_rad: float,
        velocity_mps: np.ndarray,
        yaw_rate_radps: float,
        cov: np.ndarray | None = None,
    ) -> Verdict:
        """Fuse a barge pose measured at ``t``. ``cov`` is the (3, 3) covariance of (x, y, yaw), if sent."""
        cov = self._cov_default if cov is None else np.asarray(cov, dtype=float)
        R_pose = 0.5 * (cov + cov.T) + self._floor
        z = np.array([position_m[0], position_m[1], wrap_angle(yaw_rad), velocity_mps[0], velocity_mps[1], yaw_rate_radps])

        def init() -> tuple[np.ndarray, np.ndarray]:
            u, v = _rot(-z[2]) @ z[3:5]
            R = np.zeros((6, 6))  # block diagonal: pose, motion
            R[0:3, 0:3], R[3:6, 3:6] = R_pose, self._R_motion
            return np.array([z[0], z[1], z[2], u, v, z[5]]), R

        if self.track is None:
            x0, P0 = init()
            self.track = Track(BARGE_MODEL, x0, P0, t, self.params)
            return Verdict.ACCEPTED
        # Two sequential updates, pose then motion (R is block diagonal, so this is the same
        # estimator up to relinearisation). Keeping every innovation at <= 4 dimensions keeps it on
        # kalman.small_inverse's closed forms (scipy's inv, which filterpy's update calls, went to
        # OpenBLAS's threaded path for 5x5 and larger: milliseconds per call on a loaded 2-core machine).
        pose = self.track.update(t, z[0:3], _H_BARGE_POSE, R_pose, angles=(2,), reinit=init, source="pose", select=_S_BARGE_POSE)
        if pose is Verdict.ACCEPTED:
            self.track.update(t, z[3:6], _barge_motion_H, self._R_motion, hx=_barge_motion_h, source="motion")
        return pose

    def estimate(self, t: float) -> BargeEstimate | None:
        """The barge predicted to ``t``; None before the first pose."""
        if self.track is None:
            return None
        x, P = self.track.predicted(t)
        return BargeEstimate(
            t=t,
            position_m=x[0:2],
            yaw_rad=float(x[2]),
            velocity_mps=_rot(float(x[2])) @ x[3:5],
            yaw_rate_radps=float(x[5]),
            cov=P[0:3, 0:3],
        )


class NeighbourTrack:
    """A neighbour's constant-velocity track, at the time of its last message.

    Positions, velocities and covariances may be arrays or plain sequences of floats (the neighbour
    table passes a message's numbers as tuples).
    """

    __slots__ = ("params", "track", "_floor", "_r_vel")

    def __init__(
        self, params: EstimatorParams, t: float, position_m: np.ndarray, velocity_mps: np.ndarray, pos_cov_m2: np.ndarray
    ) -> None:
        self.params = params
        self._floor, self._r_vel = params.min_pos_std_m**2, params.neighbour_vel_std_mps**2  # _R's constants
        R = self._R_matrix(*self._R(pos_cov_m2))
        x0 = np.array([position_m[0], position_m[1], velocity_mps[0], velocity_mps[1]], dtype=float)
        self.track = Track(CV_MODEL, x0, R, t, params)

    def _R(self, pos_cov_m2: np.ndarray) -> tuple[tuple[float, float, float], float]:
        # The reported position covariance, symmetrised, plus the floor, as (xx, xy, yy); the
        # velocity variance from the params. On Python floats: this runs for every neighbour message.
        (xx, xy), (yx, yy) = pos_cov_m2.tolist() if isinstance(pos_cov_m2, np.ndarray) else pos_cov_m2
        floor = self._floor
        return (0.5 * (xx + xx) + floor, 0.5 * (xy + yx), 0.5 * (yy + yy) + floor), self._r_vel

    @staticmethod
    def _R_matrix(r_pos: tuple[float, float, float], r_vel: float) -> np.ndarray:
        xx, xy, yy = r_pos
        return np.array([[xx, xy, 0.0, 0.0], [xy, yy, 0.0, 0.0], [0.0, 0.0, r_vel, 0.0], [0.0, 0.0, 0.0, r_vel]])

    @property
    def t(self) -> float:
        return self.track.t

    @property
    def rejecting(self) -> bool:
        """True while the last message(s) were refused by the gate."""
        return self.track.rejects.get("state", 0) > 0

    def update(self, t: float, position_m: np.ndarray, velocity_mps: np.ndarray, pos_cov_m2: np.ndarray) -> Verdict:
        """Fuse the neighbour's state as published at its time ``t``."""
        # H = I: the closed-form update on floats (Track.update_full_cv; the same estimator as
        # Track.update(t, z, eye(4), R), a quarter of the cost).
        z = [float(position_m[0]), float(position_m[1]), float(velocity_mps[0]), float(velocity_mps[1])]
        r_pos, r_vel = self._R(pos_cov_m2)
        return self.track.update_full_cv(t, z, r_pos, r_vel, reinit=lambda: (np.array(z), self._R_matrix(r_pos, r_vel)),
                                         source="state")

    def estimate(self, t: float) -> TrackEstimate:
        """The track predicted to ``t`` (constant velocity)."""
        x, P = self.track.predicted(t)
        return TrackEstimate(t=t, position_m=x[0:2], velocity_mps=x[2:4], position_cov_m2=P[0:2, 0:2])

    def position_at(self, t: float) -> np.ndarray:
        """The predicted position at ``t`` (constant velocity), without the covariance."""
        x = self.track.x
        dt = t - self.track.t
        return x[0:2] + x[2:4] * dt if dt > 0.0 else x[0:2].copy()

    def last_position(self) -> np.ndarray:
        """Where the neighbour was at its last message (a view: do not modify)."""
        return self.track.x[0:2]

    def last(self) -> TrackEstimate:
        """The track at its last message, not extrapolated (where a silent neighbour was last known)."""
        x, P = self.track.x, self.track.P
        return TrackEstimate(t=self.track.t, position_m=x[0:2].copy(), velocity_mps=x[2:4].copy(), position_cov_m2=P[0:2, 0:2].copy())
