"""``tugswarm barge``: the barge bridge against the SITL's barge tracker, as real processes on loopback."""

from __future__ import annotations

import math
import re
import signal
import subprocess
import sys
import time

import pytest

from tests.integration.fleet_procs import ENV, ROOT, Fleet, Observer, write_config
from tugswarm.codec import payloads
from tugswarm.core.frames import wrap_pi

pytestmark = pytest.mark.integration


def test_a_bad_config_exits_2_naming_the_key(tmp_path) -> None:
    cfg = write_config(tmp_path)
    bad = tmp_path / "bad.toml"
    bad.write_text(cfg.read_text().replace("sysid = 200", "sysid = 300"))
    r = subprocess.run([sys.executable, "-m", "tugswarm.cli", "barge", str(bad)], cwd=ROOT, env=ENV,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and f"{bad}: barge.sysid: must be in 1..255, got 300" in r.stderr


def test_publishes_the_tracked_barge_stops_when_the_tracker_stops_and_recovers(tmp_path) -> None:
    f = Fleet(write_config(tmp_path, tugs=[("tug1", 1, 0.0, 2.6, -90.0)]), tmp_path)
    obs = None
    try:
        sitl = f.sitl(1.0)
        bridge = f.bridge(clock="monotonic")
        obs = Observer(f.config)
        bridge.wait_for(r"^READY barge mavlink=udpout:127\.0\.0\.1:\d+ zenoh peer", 60)
        pose_key = payloads.barge_pose_key(obs.config.fleet.name)
        obs.bus.subscribe(pose_key, capacity=256)
        obs.wait(lambda v: v.barge is not None and v.barge.phase.name == "APPROACH", 40, "the bridge publishing")
        assert obs.view.barge.reason == "publishing at 10 Hz" and obs.view.barge.tug_id == "barge"

        # Poses at the configured rate, close to the SITL's ground truth (same machine, same clock).
        poses, truths = [], []
        t0 = time.monotonic()
        while time.monotonic() - t0 < 4.0:
            for s in obs.bus.poll():
                if s.key == pose_key:
                    poses.append(payloads.decode("barge-pose", s.payload))
                elif s.key.endswith("/sitl/truth"):
                    truths.append(payloads.decode("sitl-truth", s.payload))
            time.sleep(0.05)
        # The rate from the poses' own stamps (the bridge's clock), not from how many a wall-clock window
        # caught: a loaded machine delays delivery, not the bridge's 10 Hz.
        assert len(poses) >= 10, len(poses)
        assert [p.seq for p in poses] == list(range(poses[0].seq, poses[0].seq + len(poses)))
        rate_hz = (len(poses) - 1) / (poses[-1].t - poses[0].t)
        assert 7.5 <= rate_hz <= 12.5, rate_hz  # the tolerance the wall-clock window had (30-50 poses in 4 s)
        truth, pose = truths[-1], poses[-1]
        assert math.hypot(pose.x_m - truth.barge_x_m, pose.y_m - truth.barge_y_m) < 0.5
        assert abs(wrap_pi(pose.yaw_rad - truth.barge_yaw_rad)) < 0.1
        assert 0 < pose.cov_xx_m2 < 1.0 and 0 < pose.var_yaw_rad2 < 0.1

        # The tracker goes silent (the whole SITL frozen): publication stops and the status says why.
        sitl.signal(signal.SIGSTOP)
        try:
            took = obs.wait(lambda v: v.barge.phase.name == "FAULT", 10, "the bridge reporting stale input")
            # Positions (10 Hz) and GPS reports (5 Hz) both stop; whichever passes the timeout first is named.
            assert took < 6.0 and re.match(r"(barge fix|tracker GPS report) stale for", obs.view.barge.reason), \
                obs.view.barge.reason
            for s in obs.bus.poll():
                pass
            time.sleep(1.0)
            assert [s for s in obs.bus.poll() if s.key == pose_key] == []
            assert bridge.popen.poll() is None
        finally:
            sitl.signal(signal.SIGCONT)
        obs.wait(lambda v: v.barge.phase.name == "APPROACH", 15, "the bridge publishing again")
        bridge.signal(signal.SIGTERM)
        assert bridge.wait(15) == 0
        assert "barge bridge: t=" in bridge.stderr() and "stale -> publishing" in bridge.stderr()
    finally:
        if obs is not None:
            obs.close()
        f.close()
    assert (f.run_dir / "barge" / "telemetry.tlog").stat().st_size > 1000


def test_the_operator_names_bridge_phases_as_the_bridge_does() -> None:
    from tugswarm.core.bridge import BRIDGE_PHASE_NAMES as core_names
    from tugswarm.operator import BRIDGE_PHASE_NAMES as operator_names

    assert operator_names == core_names


def test_in_the_pair_the_bridge_estimate_is_as_good_as_the_truth_for_docking() -> None:
    """In memory (no sockets): the SITL's barge tracker -> MavlinkSession -> BridgeCore -> every tug core,
    instead of the world's truth that tests/helpers.py SitlPair hands the cores. Two tugs dock head on."""
    from tests.helpers import SitlPair, make_config
    from tugswarm.barge_bridge import BARGE_STREAMS
    from tugswarm.codec.mavlink import MavlinkSession
    from tugswarm.core.bridge import BridgeCore
    from tugswarm.core.events import Received, Tick
    from tugswarm.core.messages import BargePose

    class BridgedPair(SitlPair):
        def __init__(self, config) -> None:  # noqa: ANN001
            super().__init__(config)
            self.bridge = BridgeCore(config)
            self.session = MavlinkSession(vehicle_sysid=config.barge.sysid, streams=BARGE_STREAMS)
            self.poses: list[BargePose] = []
            self.errors: list[float] = []

        def step(self) -> None:
            n, t = len(self.ids), round(self.sim.t, 9)
            for client, data in self.sim.poll(n):
                if client == "bridge":
                    for event in self.session.receive(data, t):
                        self.bridge.handle(event)
            if self.k % self.tick_every == 0:
                for frame in self.session.on_tick(t):
                    self.sim.receive(n, frame, "bridge")
                self.poses += [o for o in self.bridge.handle(Tick(t=t)) if isinstance(o, BargePose)]
            self.barge_up = False  # the parent would send the truth; the bridge's newest pose goes instead
            super().step()
            if self.poses:
                pose, truth = self.poses[-1], self.sim.world.barge_state()
                self.errors.append(math.hypot(pose.x_m - truth.position_m[0], pose.y_m - truth.position_m[1]))
                for i in self.cored:
                    self.cores[i].handle(Received(t=self.t, message=pose))
                self.poses.clear()

    config = make_config(controller={"law": "capture", "vmax_mps": 0.2, "capture_tolerance_m": 0.05},
                         tugs=[{"id": "tug1", "sysid": 1, "start_xy_m": [-3.0, -1.5], "start_yaw_deg": 30.0},
                               {"id": "tug2", "sysid": 2, "start_xy_m": [3.0, -1.5], "start_yaw_deg": 150.0}])
    pair = BridgedPair(config)
    pair.run(3.0)
    pair.start()
    pair.run(25.0)  # docking takes 11-14 s; 40 s when a law version let tug1 stall at the corner (6d5ad73)
    assert list(pair.sim.world.attached) == [True, True]
    assert pair.sim.world.incidents == []
    assert max(pair.errors[50:]) < 0.06  # cm-level: the GPS's own error
