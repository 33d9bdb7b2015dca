"""The capture law's relay through the daemon's core: an attached tug announces in its state, a free one hears.

TugCore computes its own announcement from its own view (its neighbours within range) while ATTACHED and
puts it in the TugState it publishes (tug-state v2 on the wire); it hands the neighbours' announcements,
which came with their states, to the law's one-robot form (node -> control.compute -> velocity_of_one).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from tests.helpers import Loop, ScriptedVehicle, make_config, published
from tugswarm.codec import payloads
from tugswarm.core.commands import PublishKind
from tugswarm.core.events import Received
from tugswarm.core.law_capture import CaptureLaw
from tugswarm.core.law_capture_arcs import blocked_half_widths
from tugswarm.core.law_capture_one import capture_announcement_of_one
from tugswarm.core.messages import Phase as WirePhase
from tugswarm.core.messages import TugState
from tugswarm.core.modes import Phase
from tugswarm.core.node import TugCore

CFG = make_config(controller__law="capture", controller__law_options={"relay": True})  # the demo barge: 2 m x 0.7 m (perimeter 5.4 m), range 2 m


def _attached_state(t: float, seq: int, tug_id: str, x: float, y: float,
                    relay: tuple[float | None, ...] = (None, None)) -> TugState:
    hints = relay[2:] if len(relay) > 2 else (None, None)
    return TugState(tug_id=tug_id, seq=seq, t=t, x_m=x, y_m=y, vx_mps=0.0, vy_mps=0.0, cov_xx_m2=1e-4, cov_xy_m2=0.0,
                    cov_yy_m2=1e-4, yaw_rad=0.0, phase=WirePhase.ATTACHED, attached=True, relay_ccw_m=relay[0],
                    relay_cw_m=relay[1], hint_ccw_m=hints[0], hint_cw_m=hints[1])


def test_an_attached_tug_announces_what_it_verifies_and_a_free_one_announces_nothing() -> None:
    loop = Loop(TugCore(CFG, "tug1"), ScriptedVehicle(CFG, 0.0, 0.85, yaw=-math.pi / 2))  # 0.25 m off the top edge
    loop.start()
    approach = published(loop.run(1.0), PublishKind.STATE)
    assert loop.core.phase is Phase.APPROACH and all(m.relay_ccw_m is None and m.relay_cw_m is None for m in approach)
    assert all(payloads.encode(m)[0] == 1 for m in approach)  # as before v2: nothing announced
    states = published(loop.run(20.0), PublishKind.STATE)
    assert loop.core.phase is Phase.ATTACHED
    last = states[-1]
    # it docked at the north-east corner (the grasp ascent: vertex (1, 0.35), arc coordinate 0.7); alone, it
    # announces the point D along the top edge and the end of its own blocked arc clockwise, round the
    # south-east corner (verified through both vertices of the 0.7 m edge: the chord bound past two
    # vertices; with one vertex only it was not)
    assert last.attached and last.relay_ccw_m is not None and last.relay_cw_m is not None
    _, landing, _, _ = loop.core.law.spacing(CFG.field)
    assert abs(last.relay_ccw_m - (0.7 + landing)) < 1e-9
    corner = np.array([[1.0, 0.35]])
    _, behind = blocked_half_widths(CFG.hull, np.array([1]), np.zeros(1), corner, landing)
    assert abs((0.7 - last.relay_cw_m) % CFG.hull.perimeter - behind[0]) < 1e-9 and behind[0] > 0.7
    ctl = loop.core.control
    assert ctl is not None
    expected = capture_announcement_of_one(loop.core.law, ctl.body_position_m, np.zeros((0, 2)), np.zeros(0, dtype=bool),
                                           CFG.hull, CFG.field)
    assert (last.relay_ccw_m, last.relay_cw_m, last.hint_ccw_m, last.hint_cw_m) == expected
    wire = payloads.encode(last)
    back = payloads.decode("tug-state", wire)  # (float32 velocities, covariances and yaw on the wire)
    assert wire[0] == 2 and (back.relay_ccw_m, back.relay_cw_m, back.attached) == (last.relay_ccw_m, last.relay_cw_m, True)
    # without the relay nothing is announced
    off = Loop(TugCore(make_config(controller__law="capture", controller__law_options={"relay": False}), "tug1"),
               ScriptedVehicle(CFG, 0.0, 0.85, yaw=-math.pi / 2))
    off.start()
    quiet = published(off.run(21.0), PublishKind.STATE)
    assert off.core.phase is Phase.ATTACHED and all(m.relay_ccw_m is None and m.relay_cw_m is None for m in quiet)


def _chain() -> list[tuple[str, float, float]]:
    """Attached tugs along the demo barge's top edge and round both top corners (test_capture_identity's
    blind scene): a tug in the lane above sees no landing point it can verify."""
    y = 0.35 + 0.25 + 0.01
    xs = np.arange(-1.0, 1.01, 0.704)
    return [(f"c{k}", float(x), y) for k, x in enumerate(xs)] + [("ce", 1.26, 0.55), ("cw", -1.26, 0.55)]


def test_a_free_tug_steers_by_an_announcement_it_hears_with_a_neighbour_state() -> None:
    law = CaptureLaw(relay=True)
    chain = _chain()
    pts = np.array([(x, y) for _, x, y in chain])
    lane = law.spacing(CFG.field)[2]
    own = np.array([0.2, 0.6 + 1.6 * lane])  # approaching, above the lane: it aims at the nearer free end it sees
    plan = law.plan(np.vstack([own, pts]), np.array([False] + [True] * len(pts)), CFG.hull, CFG.field)
    assert not (plan.verified_right[0] or plan.verified_left[0]) and plan.delta[0] == plan.x_left[0]  # east (+x)
    # the tug at x = -0.296 tells of the free point counter-clockwise beyond the chain (west), which tug1 sees
    # (its x_right) but cannot verify: heard, it is the only verified point known, and tug1 heads west
    ccw = float((plan.s[0] + plan.x_right[0]) % CFG.hull.perimeter)
    teller = chain[1][0]

    def states(relay: bool, teller_attached: bool = True):
        def extra(t: float, k: int) -> list:
            out = []
            for i, x, y in chain:
                msg = _attached_state(t, k + 1, i, x, y, (ccw, None) if relay and i == teller else (None, None))
                if i == teller and not teller_attached:  # the same announcement in a state that says "free"
                    msg = dataclasses.replace(msg, attached=False, phase=WirePhase.APPROACH)
                out.append(Received(t=t, message=msg, key_id=i))
            return out
        return extra

    seen = {}
    for case, extra in (("off", states(False)), ("heard", states(True)), ("free teller", states(True, False))):
        loop = Loop(TugCore(CFG, "tug1"), ScriptedVehicle(CFG, *own, yaw=-math.pi / 2), extra=extra)
        loop.start()
        loop.run(0.3)
        ctl = loop.core.control
        assert ctl is not None and ctl.neighbours_used == len(chain) - 1  # the west corner's tug: out of range
        seen[case] = ctl.field_velocity_mps
    assert seen["off"][0] > 0.05 and seen["heard"][0] < -0.05
    assert seen["free teller"][0] > 0.05  # only an attached tug's state counts as an announcement


def test_a_free_tug_keeps_the_heard_point_through_its_ticks_until_it_goes_stale() -> None:
    # relay_keep: the point heard with a neighbour's state is kept in TugCore from tick to tick (the control
    # output's relay_kept, fed to the next compute), so the tug keeps heading for it after the teller falls
    # silent, for relay_keep_s (1 s), and not longer; without relay_keep it turns back at once. The tug is
    # moored: descending, it would see other ends, and the test is about what the core keeps
    chain = _chain()
    pts = np.array([(x, y) for _, x, y in chain])
    law = CaptureLaw(relay=True)
    lane = law.spacing(CFG.field)[2]
    own = np.array([0.2, 0.6 + 1.6 * lane])
    plan = law.plan(np.vstack([own, pts]), np.array([False] + [True] * len(pts)), CFG.hull, CFG.field)
    ccw = float((plan.s[0] + plan.x_right[0]) % CFG.hull.perimeter)
    teller = chain[1][0]

    def extra(t: float, k: int) -> list:
        return [Received(t=t, message=_attached_state(t, k + 1, i, x, y, (ccw, None) if i == teller and t < 0.3 else
                                                      (None, None)), key_id=i) for i, x, y in chain]

    heading: dict[tuple[bool, float], float] = {}
    kept_at: dict[float, object] = {}
    for keep in (False, True):
        cfg = make_config(controller__law="capture", controller__law_options={"relay": True, "relay_keep": keep})
        loop = Loop(TugCore(cfg, "tug1"), ScriptedVehicle(cfg, *own, yaw=-math.pi / 2, moored=True), extra=extra)
        loop.start()
        for until in (0.25, 0.8, 1.6):
            loop.run(until - loop.t + 1e-9)
            ctl = loop.core.control
            assert ctl is not None
            heading[(keep, until)] = float(ctl.field_velocity_mps[0])
            if keep:
                kept_at[until] = ctl.relay_kept
            else:
                assert ctl.relay_kept is None
    assert heading[(False, 0.25)] < -0.05 and heading[(True, 0.25)] < -0.05  # both heard it: west
    assert heading[(False, 0.8)] > 0.05  # silent teller, nothing kept: back east
    assert heading[(True, 0.8)] < -0.05  # kept: still west, 0.5 s after it was last heard
    s_kept, up, heard_s, way, _ = kept_at[0.8]
    assert abs(s_kept - ccw) < 1e-9 and up and 0.1 <= heard_s < 0.3 and way == 1.0
    # more than relay_keep_s later: the point is dropped (above the lane it aims at the nearer end it sees,
    # east), and only the way it lay is remembered (sweep_memory: for when it sweeps blind in the lane)
    assert heading[(True, 1.6)] > 0.05 and math.isnan(kept_at[1.6][0]) and kept_at[1.6][3] == 1.0


def test_a_blind_tug_in_the_lane_sweeps_towards_the_nearer_gap_hint_it_hears() -> None:
    # gap_hints: over the chain, in the lane, tug1 (index 0: its parity sweeps counter-clockwise, west along
    # the top edge) verifies nothing and hears no point it may land on; a chain tug's state hints at a free
    # point 1 m clockwise and another 2 m counter-clockwise: it heads clockwise (east) instead, and an
    # attached tug passes on what an attached neighbour beyond it hinted, in its own state
    chain = _chain()
    pts = np.array([(x, y) for _, x, y in chain])
    law = CaptureLaw()
    lane = law.spacing(CFG.field)[2]
    own = np.array([0.2, 0.35 + 0.25 + lane])
    plan = law.plan(np.vstack([own, pts]), np.array([False] + [True] * len(pts)), CFG.hull, CFG.field)
    assert not (plan.free_here[0] or plan.verified_right[0] or plan.verified_left[0]) and plan.delta[0] == 1e300
    per = CFG.hull.perimeter
    hint = (None, None, float((plan.s[0] + 2.0) % per), float((plan.s[0] - 1.0) % per))
    teller = chain[1][0]

    def states(t: float, k: int) -> list:
        return [Received(t=t, message=_attached_state(t, k + 1, i, x, y, hint if i == teller else (None, None)), key_id=i)
                for i, x, y in chain]

    seen = {}
    for case, options in (("hints", {}), ("no hints", {"gap_hints": False})):
        cfg = make_config(controller__law="capture", controller__law_options=options)
        loop = Loop(TugCore(cfg, "tug1"), ScriptedVehicle(cfg, *own, yaw=-math.pi / 2), extra=states)
        loop.start()
        loop.run(0.3)
        ctl = loop.core.control
        assert ctl is not None and ctl.valid
        seen[case] = ctl.field_velocity_mps
        if not options:
            assert ctl.relay_kept is not None and ctl.relay_kept[3] == -1.0  # remembered: clockwise
    assert seen["no hints"][0] < -0.05 and seen["hints"][0] > 0.05
    # the chain tug east of the teller, attached, verifies nothing counter-clockwise (west: the chain goes on)
    # and hears the teller's hint there: it passes it on
    k = 2
    others = [j for j in range(len(chain)) if j != k]
    near = [j for j in others if np.hypot(*(pts[j] - pts[k])) - 0.5 < CFG.field.ds]
    said = [hint if chain[j][0] == teller else (None,) * 4 for j in near]
    out = law.announcement_of_one(pts[k], pts[near], np.ones(len(near), dtype=bool), CFG.hull, CFG.field, said)
    assert out[0] is None and out[2] == hint[2]
