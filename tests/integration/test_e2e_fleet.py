"""End to end with real processes on loopback: the SITL, the barge bridge and three tug daemons.

Real UDP MAVLink between the daemons and the emulated Rover autopilots, real zenoh sessions (the
config's peer mesh) between everything, the SITL's sim clock at ``SPEED`` times real time followed
by every daemon. The start command goes out with ``tugswarm fleet start``; success is read from the
SITL's own record (its ground truth topic while running, its incident record file at exit).

Fault tests, also real processes: a neighbour SIGKILLed while the others approach within ds.
"""

from __future__ import annotations

import json
import signal
import time

import pytest

from tests.integration.fleet_procs import Fleet, Observer, write_config

pytestmark = pytest.mark.integration

SPEED = 1.0
"""Sim seconds per wall second. Real time: on a loaded 2-core machine a faster SITL starves and catches up in
bursts of sim time that the daemons cannot follow (setpoints late in sim time, docking too fast)."""
GRASP_TIMEOUT_S = 120.0
"""Sim seconds for all three tugs to attach (45 s in the in-memory pair; live noise changes the paths)."""


@pytest.fixture
def fleet(tmp_path, request):
    made: list[tuple[Fleet, Observer | None]] = []

    def make(**kw):
        f = Fleet(write_config(tmp_path, **kw), tmp_path)
        made.append((f, None))
        return f

    yield make
    for f, _ in made:
        f.close()


def _all(view, ids, phase):
    return all(view.status.get(i) is not None and view.status[i].phase.name == phase for i in ids)


# The demo's three tugs, tug1 moved off the middle of the barge's long side (where both laws stall it
# for minutes, issue 6), at 0.2 m/s: in the in-memory pair (tests/helpers.py SitlPair, the SITL's
# truth as the barge pose) the capture law attaches all three in 45 s without an incident.
LAYOUT = [("tug1", 1, -1.2, 2.6, -70.0), ("tug2", 2, -3.0, -1.5, 30.0), ("tug3", 3, 3.0, -1.5, 150.0)]


def test_three_daemons_attach_every_tug_without_incident(fleet, tmp_path) -> None:
    f = fleet(tugs=LAYOUT, law="capture", vmax_mps=0.2)
    ids = ["tug1", "tug2", "tug3"]
    f.sitl(SPEED)
    f.bridge()
    for i in ids:
        f.tug(i)
    obs = Observer(f.config)
    try:
        for i in ids:
            f.procs[i].wait_for(r"^READY tug", 60)
        obs.wait(lambda v: _all(v, ids, "WAITING") and v.barge is not None and v.barge.phase.name == "APPROACH",
                 60, "every tug waiting for start and the barge bridge publishing")
        t_start = obs.poll().truth.t  # sim time just before the command (which takes seconds to import on a busy machine)
        start = f.fleet_cmd("start", "--listen", "0.5")
        assert start.returncode == 0, start.stdout + start.stderr
        assert "sent START to fleet demo" in start.stdout
        obs.wait(lambda v: all(any(tug == i and phase == "APPROACH" for _, tug, phase, _ in obs.phases) for i in ids),
                 20, "every tug approaching")
        obs.wait(lambda v: v.truth is not None and all(g.attached for g in v.truth.tugs),
                 GRASP_TIMEOUT_S / SPEED, "every tug attached in the SITL")
        obs.wait(lambda v: _all(v, ids, "ATTACHED"), 10, "every daemon reporting ATTACHED")
        status = f.fleet_cmd("status")
        assert status.returncode == 0
        attach_s = {i: round(obs.first_attached[i] - t_start, 1) for i in ids}
        print(f"\nattached (sim s after the start command): {attach_s}\n{status.stdout}")
        seen_incidents = obs.max_incidents
        for i in ids:
            st = obs.view.status[i]
            assert st.reason == "attached (sensor)" and st.health == 0, (i, st)
    finally:
        obs.close()
    codes = f.close()
    assert codes == {"tug1": 0, "tug2": 0, "tug3": 0, "barge": 0, "sitl": 0}, codes
    record = json.loads((tmp_path / "truth.json").read_text())  # the SITL's own record, written at its exit
    assert seen_incidents == 0 and record["incidents"] == [], record["incidents"]
    assert all(record["attached"].values()), record
    for i in ids:
        assert "SIGTERM: commanded HOLD (phase attached): the autopilot reports HOLD" in f.procs[i].stderr()
        assert (f.run_dir / "tugs" / i / "mission.mcap").stat().st_size > 10_000
        assert (f.run_dir / "tugs" / i / "telemetry.tlog").stat().st_size > 10_000


def test_a_neighbour_killed_within_ds_makes_the_others_hold_and_say_why(fleet) -> None:
    # Three tugs 0.7 m apart in a row 4.5 m north of the barge, facing it: each within the others' ds
    # (1.5 m), and still approaching (not attached: an attached tug holds already) for about 15 s.
    ids = ["tug1", "tug2", "tug3"]
    f = fleet(tugs=[("tug1", 1, -0.7, 5.0, -90.0), ("tug2", 2, 0.0, 5.0, -90.0), ("tug3", 3, 0.7, 5.0, -90.0)])
    f.sitl(SPEED)
    f.bridge()
    for i in ids:
        f.tug(i)
    obs = Observer(f.config)
    try:
        obs.wait(lambda v: _all(v, ids, "WAITING") and v.barge is not None, 60, "every tug waiting")
        assert f.fleet_cmd("start", "--listen", "0.5").returncode == 0
        obs.wait(lambda v: _all(v, ids, "APPROACH"), 60, "every tug approaching")
        time.sleep(0.5)
        f.procs["tug2"].popen.send_signal(signal.SIGKILL)
        obs.wait(lambda v: _all(v, ["tug1", "tug3"], "FAULT"), 10, "tug1 and tug3 holding")
        # In sim time (a loaded machine slows the SITL, and the daemons follow its clock, so a wall-clock
        # bound would test the machine): each declares tug2 gone when its liveliness token is deleted
        # (measured: 0.1-0.2 sim s after its last state) or at the latest once that state is
        # neighbour_s old, within a few 10 Hz control periods.
        last_state_t = obs.view.state["tug2"].t
        timeout = obs.config.timeouts.neighbour_s
        for i in ("tug1", "tug3"):
            st = obs.view.status[i]
            assert "neighbour tug2 silent within ds" in st.reason and st.health & 8, (i, st)
            fault_t = min(t for t, tug, phase in obs.stamped_phases if tug == i and phase == "FAULT" and t > last_state_t)
            print(f"\n{i}: FAULT {fault_t - last_state_t:.2f} sim s after tug2's last state (timeout {timeout} s)")
            assert 0.0 < fault_t - last_state_t <= timeout + 0.5
        assert f.procs["tug2"].popen.wait(5) == -signal.SIGKILL
        assert obs.view.alive.get("tug/tug2") is False
    finally:
        obs.close()
    codes = f.close()
    assert codes["tug1"] == 0 and codes["tug3"] == 0
    for i in ("tug1", "tug3"):
        assert "commanded HOLD (phase fault): the autopilot reports HOLD" in f.procs[i].stderr()
