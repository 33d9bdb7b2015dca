"""Whose mode change is it? A heartbeat showing the mode we last requested is ours, however late it comes;
any other change while we command is a human's (never fight a human: OVERRIDDEN for good)."""

from __future__ import annotations

import math

from tugswarm.core import vehicle as vh
from tugswarm.core.events import Tick
from tugswarm.core.messages import FleetCommandKind
from tugswarm.core.modes import Phase
from tugswarm.core.node import CoreTuning, TugCore
from tests.helpers import Loop, ScriptedVehicle, make_config

CFG = make_config()


def _approaching() -> Loop:
    loop = Loop(TugCore(CFG, "tug1"), ScriptedVehicle(CFG, 0.0, 3.0, yaw=-math.pi / 2))
    loop.start()
    loop.run(2.0)
    assert loop.core.phase is Phase.APPROACH and loop.vehicle.mode == vh.RoverMode.GUIDED
    return loop


def _hold_requests(loop: Loop) -> list[float]:
    return [t for t, c in loop.log if c == vh.SetMode(mode=vh.RoverMode.HOLD)]


def _hold_then_link_gap(loop: Loop, during_gap=None) -> float:  # noqa: ANN001
    """Operator HOLD; the autopilot applies it, then its link goes quiet until the core has stopped retrying
    for longer than ``mode_confirm_s``; the link comes back. Returns the age of our last HOLD request when the
    first heartbeat after the gap (the first to show the new mode) arrived."""
    loop.command(FleetCommandKind.HOLD, 2)
    while not _hold_requests(loop):
        loop.step()
    loop.vehicle.link_up = False  # the HOLD reached the autopilot; its heartbeats (still GUIDED) stop here
    loop.run(8.0)  # retries until the link times out (link_s = 3 s), then none
    if during_gap is not None:
        during_gap(loop.vehicle)
    loop.vehicle.link_up = True
    while loop.k % 10:  # the scripted vehicle's heartbeat comes every 10 steps
        loop.step()
    hb_t = loop.t
    loop.step()
    return hb_t - _hold_requests(loop)[-1]


def test_our_hold_confirmed_after_more_than_mode_confirm_s_is_not_an_override() -> None:
    loop = _approaching()
    age = _hold_then_link_gap(loop)
    assert age > CoreTuning().mode_confirm_s  # the case in question: confirmed later than the window
    assert loop.vehicle.mode == vh.RoverMode.HOLD
    loop.run(2.0)
    assert loop.core.phase is not Phase.OVERRIDDEN, loop.core.reason
    assert loop.core.phase is Phase.HOLD, loop.core.reason
    loop.command(FleetCommandKind.RESUME, 3)  # still ours to command
    loop.run(2.0)
    assert loop.core.phase is Phase.APPROACH and loop.vehicle.mode == vh.RoverMode.GUIDED


def test_the_logged_case_a_heartbeat_5_02_s_after_our_hold_request() -> None:
    """tug9's log (docs/daemon.md): the first heartbeat in HOLD came 5.02 s after our last HOLD request."""
    loop = _approaching()
    loop.command(FleetCommandKind.HOLD, 2)
    while not _hold_requests(loop):
        loop.step()
    t_req = _hold_requests(loop)[-1]
    assert loop.vehicle.mode == vh.RoverMode.HOLD  # applied; its heartbeats have not shown it yet
    t = t_req + 5.02
    loop.feed(loop.vehicle.heartbeat(t))
    loop.feed(Tick(t=t))
    assert loop.core.phase is Phase.HOLD, loop.core.reason


def test_a_mode_we_never_asked_for_after_the_same_gap_is_an_override() -> None:
    loop = _approaching()

    def human(vehicle: ScriptedVehicle) -> None:
        vehicle.mode = vh.RoverMode.MANUAL

    assert _hold_then_link_gap(loop, human) > CoreTuning().mode_confirm_s
    loop.run(1.0)
    assert loop.core.phase is Phase.OVERRIDDEN
    assert loop.core.reason == "overridden: mode changed to MANUAL by someone else"


def test_a_change_away_from_our_last_request_to_an_old_one_of_ours_is_an_override() -> None:
    """GUIDED was ours once (the approach); after our HOLD, a switch back to GUIDED that we did not ask for
    again is a human's."""
    loop = _approaching()
    loop.command(FleetCommandKind.HOLD, 2)
    loop.run(8.0)
    assert loop.core.phase is Phase.HOLD and loop.vehicle.mode == vh.RoverMode.HOLD
    loop.vehicle.mode = vh.RoverMode.GUIDED
    loop.run(1.1)
    assert loop.core.phase is Phase.OVERRIDDEN
    assert loop.core.reason == "overridden: mode changed to GUIDED by someone else"


def test_a_late_heartbeat_of_an_earlier_request_of_ours_within_the_window_is_still_ours() -> None:
    """HOLD then RESUME in quick succession: a heartbeat still showing the HOLD (requested < mode_confirm_s ago)
    is our own lag, not a human."""
    loop = _approaching()
    loop.command(FleetCommandKind.HOLD, 2)
    while not _hold_requests(loop):
        loop.step()
    loop.run(0.3)
    loop.command(FleetCommandKind.RESUME, 3)
    loop.run(3.0)
    assert loop.core.phase is Phase.APPROACH, loop.core.reason
