"""The pure barge bridge: tracker events -> the own-state EKF -> BargePose at the configured rate."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from tests.helpers import make_config
from tugswarm.codec import payloads
from tugswarm.core import vehicle as vh
from tugswarm.core.bridge import BRIDGE_ID, BridgeCore
from tugswarm.core.commands import LogRecord
from tugswarm.core.events import InputDropped, Received, Tick
from tugswarm.core.frames import enu_to_geodetic, wrap_pi, yaw_to_compass
from tugswarm.core.messages import BargePose, Health, Phase, TugStatus
from tugswarm.core.node import TugCore

CFG = make_config()


@dataclass
class Barge:
    """A barge drifting east at 5 cm/s and turning at 0.01 rad/s, behind a tracker (seeded noise)."""

    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.3
    vx: float = 0.05
    vy: float = 0.0
    r: float = 0.01
    noise_m: float = 0.0
    offset_m: float = 0.0
    link: bool = True
    fix: bool = True
    rng: np.random.Generator = None  # type: ignore[assignment]

    def __post_init__(self) -> None:
        self.rng = np.random.default_rng(3)

    def step(self, dt: float) -> None:
        self.x += self.vx * dt
        self.y += self.vy * dt
        self.yaw = wrap_pi(self.yaw + self.r * dt)

    def events(self, t: float, k: int) -> list:
        if not self.link:
            return []
        out: list = []
        if k % 10 == 0:
            out.append(vh.VehicleHeartbeat(t=t, sysid=200, vehicle_type=11, autopilot=3, base_mode=1, mode=4,
                                           mode_name="HOLD", armed=False, system_status=3))
        n = self.rng.normal(0.0, self.noise_m, 2) if self.noise_m else np.zeros(2)
        lat, lon = enu_to_geodetic(self.x + n[0] + self.offset_m, self.y + n[1], CFG.origin)
        out.append(vh.GpsRaw(t=t, time_s=t, fix_type=3 if self.fix else 1, lat_deg=lat if self.fix else None,
                             lon_deg=lon if self.fix else None, alt_m=0.0, hdop=0.8, h_acc_m=max(self.noise_m, 0.02),
                             vel_acc_mps=0.1, ground_speed_mps=None, cog_rad=None, satellites=10))
        if self.fix:
            heading = yaw_to_compass(self.yaw) % (2 * math.pi)
            out.append(vh.GlobalPosition(t=t, time_boot_s=t, lat_deg=lat, lon_deg=lon, alt_m=0.0, relative_alt_m=0.0,
                                         vel_north_mps=self.vy, vel_east_mps=self.vx, vel_down_mps=0.0, heading_rad=heading))
        out.append(vh.Attitude(t=t, time_boot_s=t, roll_rad=0.0, pitch_rad=0.0,
                               yaw_ned_rad=wrap_pi(math.pi / 2 - self.yaw), yaw_rate_radps=-self.r))
        return out


def run(core: BridgeCore, barge: Barge, seconds: float, t0: float = 0.0, dt: float = 0.1) -> tuple[float, list]:
    """Tracker at 10 Hz, ticks at 20 Hz (between and on the measurements)."""
    out: list = []
    t = t0
    for k in range(int(round(seconds / dt))):
        for ev in barge.events(t, k):
            assert core.handle(ev) == []
        out += core.handle(Tick(t=t))
        out += core.handle(Tick(t=t + dt / 2))
        barge.step(dt)
        t = round(t + dt, 9)
    return t, out


def poses(out: list) -> list[BargePose]:
    return [o for o in out if isinstance(o, BargePose)]


def statuses(out: list) -> list[TugStatus]:
    return [o for o in out if isinstance(o, TugStatus)]


def test_nothing_is_published_until_the_tracker_has_a_fix_and_a_heading() -> None:
    core = BridgeCore(CFG)
    out = core.handle(Tick(t=0.0))
    assert poses(out) == [] and statuses(out)[0].phase is Phase.CONNECTING
    assert statuses(out)[0].reason == "no tracker heartbeat yet" and statuses(out)[0].tug_id == BRIDGE_ID
    core.handle(vh.VehicleHeartbeat(t=0.1, sysid=200, vehicle_type=11, autopilot=3, base_mode=1, mode=4,
                                    mode_name="HOLD", armed=False, system_status=3))
    out = core.handle(Tick(t=0.2))
    assert poses(out) == [] and core.phase is Phase.WAITING and core.reason == "no barge fix yet"
    assert any(isinstance(o, LogRecord) and o.text.startswith("connecting -> waiting") for o in out)


def test_publishes_at_the_configured_rate_and_tracks_the_truth() -> None:
    core, barge = BridgeCore(CFG), Barge(noise_m=0.03)
    t, out = run(core, barge, 10.0)
    ps = poses(out)
    assert core.phase is Phase.APPROACH and core.reason == "publishing at 10 Hz"
    assert len(ps) == pytest.approx(10.0 * CFG.rates.barge_hz, abs=3)
    assert [p.seq for p in ps] == list(range(1, len(ps) + 1))
    last = ps[-1]
    assert last.t == pytest.approx(t - 0.05, abs=0.051)
    assert math.hypot(last.x_m - barge.x, last.y_m - barge.y) < 0.06
    assert abs(wrap_pi(last.yaw_rad - barge.yaw)) < 0.03
    assert math.hypot(last.vx_mps - barge.vx, last.vy_mps - barge.vy) < 0.03
    assert last.yaw_rate_radps == pytest.approx(barge.r, abs=0.01)
    assert 0 < last.cov_xx_m2 < 0.03**2 and 0 < last.var_yaw_rad2 < 0.05**2
    for p in ps:  # every one fits the wire and decodes to itself
        assert payloads.decode("barge-pose", payloads.encode(p)).seq == p.seq
    assert len(statuses(out)) >= 9  # 1 Hz plus transitions


def test_a_tug_core_accepts_the_bridge_poses_as_its_barge() -> None:
    core, barge = BridgeCore(CFG), Barge(noise_m=0.03)
    tug = TugCore(CFG, "tug1")
    t, out = run(core, barge, 10.0)
    for p in poses(out):
        tug.handle(Received(t=p.t + 0.01, message=p))
    est = tug.barge.estimate(t)
    assert est is not None and tug.counters.total("rejected") == 0 and tug.counters.total("stale") == 0
    assert np.linalg.norm(est.position_m - [barge.x, barge.y]) < 0.06
    assert abs(wrap_pi(est.yaw_rad - barge.yaw)) < 0.03


def test_fix_dropout_stops_publication_and_says_why_then_recovers() -> None:
    core, barge = BridgeCore(CFG), Barge()
    t, _ = run(core, barge, 5.0)
    barge.fix = False
    t, out = run(core, barge, 3.0, t0=t)
    after = [p for p in poses(out) if p.t > t - 3.0 + CFG.timeouts.own_position_s + 0.01]
    assert after == []
    assert core.phase is Phase.FAULT and core.reason == "tracker GPS has no fix" and core.health & Health.NO_OWN_FIX
    assert statuses(out)[-1].phase is Phase.FAULT
    barge.fix = True
    t, out = run(core, barge, 1.0, t0=t)
    assert core.phase is Phase.APPROACH and len(poses(out)) >= 8


def test_tracker_silence_is_a_lost_link_and_positions_alone_go_stale() -> None:
    core, barge = BridgeCore(CFG), Barge()
    t, _ = run(core, barge, 5.0)
    barge.link = False
    t, out = run(core, barge, 4.0, t0=t)
    assert core.phase is Phase.FAULT and core.reason.startswith("tracker link lost") and core.health & Health.LINK_LOST
    assert [p for p in poses(out) if p.t > t - 4.0 + CFG.timeouts.own_position_s + 0.01] == []


def test_a_50_m_jump_is_gated_and_never_published() -> None:
    core, barge = BridgeCore(CFG), Barge()
    t, _ = run(core, barge, 5.0)
    barge.offset_m = 50.0
    t, out = run(core, barge, 0.5, t0=t)
    assert core.counters.get("rejected.fix:gated") >= 4
    assert all(abs(p.x_m - barge.x) < 0.2 for p in poses(out))


def test_absurd_positions_are_rejected_and_drops_counted() -> None:
    core, barge = BridgeCore(CFG), Barge()
    t, _ = run(core, barge, 2.0)
    lat, lon = enu_to_geodetic(200_000.0, 0.0, CFG.origin)
    core.handle(vh.GlobalPosition(t=t, time_boot_s=t, lat_deg=lat, lon_deg=lon, alt_m=0.0, relative_alt_m=0.0,
                                  vel_north_mps=0.0, vel_east_mps=0.0, vel_down_mps=0.0, heading_rad=None))
    core.handle(InputDropped(t=t, channel="mavlink", reason="bad_crc"))
    status = statuses(core.handle(Tick(t=t + 1.5)))[-1]
    assert core.counters.get("rejected.fix:absurd") == 1 and status.rejected >= 1 and status.dropped == 1


def test_backwards_ticks_are_counted_not_obeyed() -> None:
    core, barge = BridgeCore(CFG), Barge()
    t, _ = run(core, barge, 2.0)
    assert core.handle(Tick(t=t - 1.0)) == []
    assert core.counters.get("stale.tick:backwards") == 1


def test_deterministic() -> None:
    outs = []
    for _ in range(2):
        _, out = run(BridgeCore(CFG), Barge(noise_m=0.03), 5.0)
        outs.append(out)
    assert outs[0] == outs[1] and len(poses(outs[0])) > 30
