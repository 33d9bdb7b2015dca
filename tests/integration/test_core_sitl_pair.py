"""The in-memory pair: real tug cores and MAVLink sessions against the real SITL (world + emulated Rover).

No sockets, no clock (tests/helpers.py `SitlPair`): bytes go between `MavlinkSession` and
`sitl.vehicle.Vehicle` in memory, stepped by sim time. This checks what the core's unit tests cannot:
that the commands it emits, encoded by the codec, make an ArduPilot-like autopilot do what the core
meant, and that the autopilot's telemetry, decoded, gives the core an estimate that matches the truth.

The barge poses are the world's truth (the barge bridge is not in this pair), the zenoh bus between
cores is in memory (with a latency and loss model where a test says so).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from tugswarm.core import vehicle as vh
from tugswarm.core.commands import LogRecord
from tugswarm.core.messages import Health
from tugswarm.core.modes import Phase
from tests.helpers import SitlPair, make_config

GUIDED, HOLD, MANUAL = int(vh.RoverMode.GUIDED), int(vh.RoverMode.HOLD), int(vh.RoverMode.MANUAL)


def _one_tug(x: float, y: float, yaw_deg: float) -> SitlPair:
    return SitlPair(make_config(tugs=[{"id": "tug1", "sysid": 1, "start_xy_m": [x, y], "start_yaw_deg": yaw_deg}]))


def _started(pair: SitlPair, settle_s: float = 2.0, after_s: float = 2.0) -> SitlPair:
    pair.run(settle_s)
    pair.start()
    pair.run(after_s)
    return pair


def test_nothing_is_commanded_before_start_then_guided_armed_and_approaching() -> None:
    pair = _one_tug(0.0, 2.0, -90.0)  # north of the barge, bow south
    pair.run(3.0)
    core, ap = pair.cores["tug1"], pair.autopilot("tug1")
    assert core.phase is Phase.WAITING and core.reason == "waiting for the start command"
    assert pair.commands("tug1") == []
    assert int(ap.mode) != GUIDED and not ap.armed
    before = pair.clearance("tug1")
    pair.start()
    pair.run(8.0)
    assert int(ap.mode) == GUIDED and ap.armed  # the SITL autopilot took DO_SET_MODE and ARM
    assert core.phase is Phase.APPROACH and core.reason == "approaching"
    assert pair.clearance("tug1") < before - 0.5  # it moved south, forward, towards the hull
    est = core.own.estimate(pair.t)
    truth = pair.sim.world.tug_state().position_m[0]
    assert est is not None and np.linalg.norm(est.position_m - truth) < 0.1  # decoded telemetry matches the world
    assert pair.sim.world.incidents == []


def test_a_tug_facing_away_turns_round_instead_of_reversing() -> None:
    pair = _one_tug(0.0, 2.5, 90.0)  # bow north; the barge is south
    _started(pair, after_s=0.5)
    start = pair.clearance("tug1")
    surge = []
    for _ in range(120):
        pair.run(0.1)
        surge.append(float(pair.sim.world.tug_state().body_velocity[0, 0]))
    core = pair.cores["tug1"]
    assert core.control is not None
    assert math.cos(float(pair.sim.world.tug_state().yaw_rad[0]) - core.control.yaw_rad) > math.cos(math.radians(20))
    assert pair.clearance("tug1") < start - 0.3
    assert min(surge) > -0.02  # never driven astern


def test_a_tug_starting_in_contact_is_attached_by_its_sensor_and_holds() -> None:
    pair = _started(_one_tug(0.0, 0.605, -90.0))  # bow 5 mm off the long side: the magnet catches
    core = pair.cores["tug1"]
    assert bool(pair.sim.world.attached[0])
    assert core.phase is Phase.ATTACHED and core.reason == "attached (sensor)"
    assert int(pair.autopilot("tug1").mode) == HOLD
    assert [c for c in pair.commands("tug1") if isinstance(c, vh.VelocitySetpoint) and (c.vel_east_mps or c.vel_north_mps)] == []


def test_a_human_at_a_ground_station_overrides_and_the_core_lets_go() -> None:
    pair = _started(_one_tug(0.0, 2.5, -90.0), after_s=3.0)
    pair.gcs_set_mode("tug1", MANUAL)
    pair.run(1.5)
    core = pair.cores["tug1"]
    assert core.phase is Phase.OVERRIDDEN and core.reason == "overridden: mode changed to MANUAL by someone else"
    since = pair.t
    pair.run(5.0)
    assert pair.commands("tug1", since=since) == []
    assert int(pair.autopilot("tug1").mode) == MANUAL  # never taken back
    assert any(isinstance(c, LogRecord) and c.kind == "override" for _, _, c in pair.log)


def test_barge_pose_dropout_puts_the_sitl_boat_in_hold() -> None:
    pair = _started(_one_tug(0.0, 2.5, -90.0), after_s=3.0)
    pair.barge_up = False
    pair.run(2.5)
    core = pair.cores["tug1"]
    assert core.phase is Phase.FAULT and core.reason.startswith("barge pose stale")
    assert int(pair.autopilot("tug1").mode) == HOLD
    pair.barge_up = True
    pair.run(1.5)
    assert core.phase is Phase.APPROACH and int(pair.autopilot("tug1").mode) == GUIDED


def test_autopilot_link_loss_faults_and_recovers() -> None:
    pair = _started(_one_tug(0.0, 2.5, -90.0), after_s=3.0)
    pair.link_up["tug1"] = False
    pair.run(4.0)
    core = pair.cores["tug1"]
    assert core.phase is Phase.FAULT and core.health & Health.LINK_LOST
    pair.link_up["tug1"] = True
    pair.run(3.0)
    assert core.phase is Phase.APPROACH
    assert int(pair.autopilot("tug1").mode) == GUIDED and pair.autopilot("tug1").armed


def test_three_tugs_with_a_lossy_late_radio_approach_without_incident() -> None:
    pair = SitlPair(make_config(), latency_s=0.3, loss=0.2, seed=4)
    _started(pair, after_s=15.0)
    truth = pair.sim.world.tug_state().position_m
    for n, tug_id in enumerate(pair.ids):
        core = pair.cores[tug_id]
        assert core.phase is Phase.APPROACH, (tug_id, core.reason)
        fresh = dict(core.neighbours.fresh(pair.t))
        assert sorted(fresh) == sorted(set(pair.ids) - {tug_id})  # everyone heard, none stale
        for other, est in fresh.items():
            assert np.linalg.norm(est.position_m - truth[pair.index(other)]) < 0.15
    assert pair.sim.world.incidents == []
    assert all(pair.clearance(i) < 1.2 for i in pair.ids)


def test_the_pair_is_deterministic() -> None:
    logs = []
    for _ in range(2):
        pair = _started(SitlPair(make_config()), after_s=3.0)
        logs.append(pair.log)
    assert logs[0] == logs[1] and len(logs[0]) > 100


def test_with_the_capture_law_every_tug_docks_in_the_sitl_without_incident() -> None:
    # The end-to-end criterion, in memory: every tug attached (the SITL's magnet), no incident.
    # The docking limit (control.py, step 4) is what keeps the boats from hitting the barge here.
    pair = SitlPair(make_config(controller__law="capture"))
    pair.run(2.0)
    pair.start()
    for _ in range(12):
        pair.run(5.0)
        if all(pair.sim.world.attached):
            break
    assert all(pair.sim.world.attached), [pair.clearance(i) for i in pair.ids]
    assert pair.sim.world.incidents == []
    assert all(pair.cores[i].phase is Phase.ATTACHED and pair.cores[i].reason == "attached (sensor)" for i in pair.ids)
    assert all(int(pair.autopilot(i).mode) == HOLD for i in pair.ids)


def _min_gap_until_grasp(pair: SitlPair, limit_s: float) -> float:
    """The smallest true disc clearance between two tugs until all attach (or ``limit_s``)."""
    radius, smallest = pair.config.field.robot_radius, math.inf
    for _ in range(int(round(limit_s / pair.dt))):
        pair.step()
        p = pair.sim.world.tug_state().position_m
        d = np.hypot(p[:, None, 0] - p[None, :, 0], p[:, None, 1] - p[None, :, 1]) + np.eye(len(p)) * 1e9
        smallest = min(smallest, float(d.min()) - 2 * radius)
        if all(pair.sim.world.attached):
            break
    return smallest


def test_boats_from_a_crowded_start_keep_the_spacing_floor_and_all_dock() -> None:
    # Four tugs in a 2 x 2 block 0.2 m apart (dmin 0.2), headings 20-55 deg off the barge. A boat moves along
    # its heading, not along the field's velocity, so without the boat's own spacing limit (control.py,
    # module doc 8) two of them end touching; with it none comes within the floor dmin - spacing_tolerance.
    starts = [(0.071, 2.861, -78.6), (0.767, 2.861, -125.4), (0.071, 3.557, -69.7), (0.767, 3.557, -125.2)]
    tugs = [{"id": f"tug{n + 1}", "sysid": n + 1, "start_xy_m": [x, y], "start_yaw_deg": yaw} for n, (x, y, yaw) in enumerate(starts)]
    cfg = make_config(controller__law="capture", tugs=tugs)
    floor = cfg.field.dmin - cfg.controller.spacing_tolerance_m
    gaps = {}
    for limited in (True, False):
        pair = SitlPair(cfg)
        if not limited:
            for core in pair.cores.values():
                core.control_params = dataclasses.replace(core.control_params, spacing_tolerance_m=None)
        pair.run(1.0)
        pair.start()
        gaps[limited] = _min_gap_until_grasp(pair, 90.0)
        assert all(pair.sim.world.attached) and pair.sim.world.incidents == [], limited
    assert gaps[True] >= floor
    assert gaps[False] < floor - 0.1
