"""The capture law's one-hop relay (law_capture_relay.py): announcements, who takes them, both forms, the delay.

An attached robot announces the nearest free landing points beside it that it verifies from its own view; a
blocked robot that verifies no free end of its own takes the nearest announced point of a neighbour in range
that is not blocked in its own view (docs/capture.md §2 L). The daemon evaluates the one-robot forms
(law_capture_one.py) and hears announcements in its neighbours' tug states; the study evaluates the batch
and hears the announcements of a past step (swarm.simulate). These tests hold the forms together, check the
two behaviours on constructed scenes, and check that the simulation never hands a law the same step's
announcements.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.core.test_law_capture_one import HULLS, PARAMS, _at
from tugswarm.core.field_params import FieldParams
from tugswarm.core.geometry import Hull
from tugswarm.core.law_capture import CaptureLaw
from tugswarm.core.law_capture_one import capture_announcement_of_one, capture_velocity_of_one
from tugswarm.core.law_capture_arcs import boundary_at
from tugswarm.core.law_capture_relay import Announcements, KeptPoints
from tugswarm.core.laws import velocity_of_one
from tugswarm.core.swarm import SwarmParams, random_starts, simulate

TOL = 1e-9
RECT = Hull.rectangle(3.0, 1.5)  # fleet10's barge
TUGS = FieldParams(ds=1.5, dmin=0.2, nu=5000.0, kappa=2.0, k=0.15, workspace_radius=8.0, robot_radius=0.25)
LAW = CaptureLaw(relay=True, relay_keep=False, relay_pick="nearest", funnel=0.5, sweep_memory=False,
                 gap_hints=False)  # the relay as session 5 made it
LAWS = {"relay": LAW, "limited": CaptureLaw(relay=True, speed_limit_mps=0.3),
        "wide": CaptureLaw(relay=True, lane_factor=1.6, verify_slack=0.5),
        "no-parity": CaptureLaw(relay=True, sweep_by_parity=False, approach_height=np.inf),
        "no-hop": CaptureLaw(relay=True, relay_hop=False), "own-side": CaptureLaw(relay=True, relay_own_side=True),
        "value": CaptureLaw(relay=True, relay_pick="value"),
        "value-0": CaptureLaw(relay=True, relay_pick="value", relay_pick_gain=0.0), "default": CaptureLaw(),
        "hints-no-parity": CaptureLaw(sweep_by_parity=False)}


def _pairs(a: Announcements, rows) -> list[tuple[float | None, ...]]:
    """The one-robot form's input: per row ``(ccw, cw, hint_ccw, hint_cw)``, None where nothing is announced."""
    def at(s: np.ndarray, ok: np.ndarray, j: int) -> float | None:
        return float(s[j]) if ok[j] else None
    return [(at(a.s_ccw, a.ok_ccw, j), at(a.s_cw, a.ok_cw, j), at(a.hint_ccw, a.hint_ok_ccw, j),
             at(a.hint_cw, a.hint_ok_cw, j)) for j in rows]


def _chain(s_own: float, chain: list[float], law: CaptureLaw = LAW) -> tuple[np.ndarray, np.ndarray]:
    """A free robot in the lane above arc coordinate ``s_own`` of fleet10's barge and attached robots at ``chain``."""
    rho, lane = TUGS.robot_radius, law.spacing(TUGS)[2]
    world = np.array([_at(RECT, s_own, rho + lane)] + [_at(RECT, s, rho + 0.01) for s in chain])
    return world, np.array([False] + [True] * len(chain))


def test_a_free_robot_takes_a_point_it_cannot_verify_that_a_neighbour_announces() -> None:
    # a chain of five tugs on the top edge (s 4.6-7.44 of 9.0); the free robot above its middle sees both free
    # ends of the chain 2.18 and 2.22 of arc away, beyond what it can verify with its 2 m range
    world, att = _chain(6.02, [4.6, 5.31, 6.02, 6.73, 7.44])
    heard = LAW.announce(world, att, RECT, TUGS)
    assert heard.ok_ccw.tolist() == [False, False, False, False, False, True]  # the chain's ends, outwards
    assert heard.ok_cw.tolist() == [False, True, False, False, False, False]
    blind = LAW.plan(world, att, RECT, TUGS)
    assert not blind.verified_right[0] and not blind.verified_left[0] and blind.delta[0] == 1e300  # sweeps
    plan = LAW.plan(world, att, RECT, TUGS, announcements=heard)
    nearest = heard.s_ccw[5] - 6.02  # 2.18 counter-clockwise, against 2.22 clockwise
    assert plan.relayed[0] and abs(plan.delta[0] - nearest) < TOL
    assert abs(plan.delta[0] - plan.x_right[0]) < TOL  # it is the far end the robot saw but could not verify
    trace: dict = {}
    one = capture_velocity_of_one(LAW, world[0], world[1:], att[1:], RECT, TUGS, trace, announcements=_pairs(heard, range(1, 6)))
    assert trace["relayed"] and abs(trace["delta"] - plan.delta[0]) < TOL
    np.testing.assert_allclose(one, LAW.velocities(world, att, RECT, TUGS, announcements=heard)[0], rtol=0.0, atol=TOL)
    # relay_own_side: in the lane only points in the robot's own sweep direction; a robot numbered 1 sweeps
    # clockwise, so it takes the clockwise end (2.22 away) instead of the nearer counter-clockwise one
    for law, expect in ((dataclasses.replace(LAW, own_index=1), nearest),
                        (dataclasses.replace(LAW, relay_own_side=True, own_index=1), heard.s_cw[1] - 6.02),
                        (dataclasses.replace(LAW, relay_own_side=True), nearest)):
        side = law.plan(world, att, RECT, TUGS, announcements=heard)
        assert side.relayed[0] and abs(side.delta[0] - expect) < TOL
        tr: dict = {}
        capture_velocity_of_one(law, world[0], world[1:], att[1:], RECT, TUGS, tr, announcements=_pairs(heard, range(1, 6)))
        assert abs(tr["delta"] - expect) < TOL
    # without the relay (on by default since session 7) the announcements are not heard
    assert CaptureLaw().relay
    off = CaptureLaw(relay=False)
    assert off.announce(world, att, RECT, TUGS) is None and off.announcement_of_one(world[1], world[2:], att[2:], RECT, TUGS) == (None,) * 4
    np.testing.assert_array_equal(off.velocities(world, att, RECT, TUGS, announcements=heard), off.velocities(world, att, RECT, TUGS))
    assert off.plan(world, att, RECT, TUGS, announcements=heard).delta[0] == 1e300


def test_an_announced_point_blocked_in_the_own_view_is_not_taken_as_it_is() -> None:
    # the chain's end at s = 6.73 announces the free point 7.434 (heard one state period late); meanwhile a
    # robot lower than the listener commits at the corner vertex (s = 7.5) and blocks that point, in view of the
    # listener (1.95 m away) but not yet in the announcement
    world, att = _chain(6.02, [4.6, 5.31, 6.02, 6.73])
    made = LAW.announce(world, att, RECT, TUGS)
    assert made.ok_ccw[4] and abs(made.s_ccw[4] - 7.434) < TOL
    only = Announcements.verified(np.append(made.s_ccw, 0.0), np.zeros(6), np.array([False] * 4 + [True, False]),
                                  np.zeros(6, dtype=bool))
    late = np.array([-1.5 - 0.27, 0.75 + 0.27])  # in the corner's cone, clearance 0.13 < claim height 0.44
    now, att_now = np.vstack([world, late]), np.append(att, False)
    # before the late robot came, the announcement was taken as it is
    assert LAW.plan(world, att, RECT, TUGS, announcements=only.take(np.arange(5))).relayed[0]
    fallback = LAW.plan(now, att_now, RECT, TUGS)
    assert fallback.delta[0] == 1e300  # nothing heard: the robot's own blind sweep
    # relay_hop=False: the taken point is dropped, and with nothing else heard the robot sweeps blind
    no_hop = CaptureLaw(relay=True, relay_hop=False)
    plan = no_hop.plan(now, att_now, RECT, TUGS, announcements=only)
    assert not plan.relayed[0] and plan.delta[0] == 1e300
    # the default: it hops on, counter-clockwise as announced, past the late robot's blocked arc (7.5 +- D) to
    # the next point free in its own view, 8.204, its own far end, which it could not verify itself
    hop = LAW.plan(now, att_now, RECT, TUGS, announcements=only)
    assert hop.relayed[0] and not hop.verified_right[0] and abs(hop.delta[0] - (7.5 + 0.704 - 6.02)) < TOL
    assert abs(hop.delta[0] - hop.x_right[0]) < TOL
    for law, expect in ((no_hop, 1e300), (LAW, hop.delta[0])):
        trace: dict = {}
        u = capture_velocity_of_one(law, now[0], now[1:], att_now[1:], RECT, TUGS, trace, announcements=_pairs(only, range(1, 6)))
        assert trace["relayed"] == (law is LAW) and abs(trace["delta"] - expect) < TOL
        np.testing.assert_allclose(u, law.velocities(now, att_now, RECT, TUGS, announcements=only)[0], rtol=0.0, atol=TOL)


def _world(seed: int, hull: Hull, params: FieldParams, law: CaptureLaw) -> tuple[np.ndarray, np.ndarray]:
    """Chains of attached robots with gaps, committed robots and robots in the lane, from a seed."""
    rng = np.random.default_rng(seed)
    rho = params.robot_radius
    _, pitch, lane, claim = law.spacing(params)
    s, pts, att = rng.uniform(0.0, hull.perimeter), [], []
    for _ in range(int(rng.integers(2, 9))):
        s += pitch * (rng.uniform(1.0, 1.2) if rng.random() < 0.7 else rng.uniform(1.5, 3.5))
        pts.append(_at(hull, s, rho + rng.uniform(0.0, 0.03)))
        att.append(True)
    span = s - pitch
    for _ in range(int(rng.integers(1, 6))):
        h = rng.uniform(0.1, 0.9) * claim if rng.random() < 0.3 else rng.uniform(0.6, 2.2) * lane
        pts.append(_at(hull, span + rng.uniform(-2.0, 2.0) * pitch * 3, rho + h))
        att.append(False)
    return np.array(pts), np.array(att)


def _check_announcements(law: CaptureLaw, world: np.ndarray, att: np.ndarray, hull: Hull, params: FieldParams) -> Announcements:
    """Two rounds of announcements, the second hearing the first (its gap hints), both forms compared."""
    per = hull.perimeter
    first = None
    for _ in range(2):
        made = law.announce(world, att, hull, params, heard=first)
        for k in np.flatnonzero(att):
            others = np.delete(np.arange(len(world)), k)
            one = capture_announcement_of_one(law, world[k], world[others], att[others], hull, params,
                                              None if first is None else _pairs(first, others))
            for side, (s_b, ok_b) in enumerate(((made.s_ccw[k], made.ok_ccw[k]), (made.s_cw[k], made.ok_cw[k]),
                                                (made.hint_ccw[k], made.hint_ok_ccw[k]), (made.hint_cw[k], made.hint_ok_cw[k]))):
                assert (one[side] is not None) == bool(ok_b), f"robot {k} side {side}: one-robot {one[side]}, batch {ok_b}"
                if ok_b:
                    assert 0.0 <= s_b < per and abs((one[side] - s_b + 0.5 * per) % per - 0.5 * per) < TOL
        assert not (made.hint_ok_ccw & made.ok_ccw).any() and not (made.hint_ok_cw & made.ok_cw).any()  # one per side
        assert not (made.ok_ccw[~att].any() or made.ok_cw[~att].any())  # free robots announce nothing
        assert not (made.hint_ok_ccw[~att].any() or made.hint_ok_cw[~att].any())
        first = made
    return made


@settings(derandomize=True, max_examples=120, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from(sorted(HULLS)), st.sampled_from(sorted(PARAMS)), st.sampled_from(sorted(LAWS)))
def test_both_forms_agree_on_announcements_and_on_the_velocity_that_hears_them(seed, hull, params, law) -> None:
    _agree(seed, HULLS[hull], PARAMS[params], LAWS[law])


def _agree(seed: int, hull: Hull, params: FieldParams, law: CaptureLaw) -> list[bool]:
    """Every announcement and every free robot's velocity, one-robot form against batch; which free robots took one."""
    world, att = _world(seed, hull, params, law)
    heard = _check_announcements(law, world, att, hull, params)
    took = []
    for i in np.flatnonzero(~att):  # each free robot as row 0 (never attached), hearing the others
        order = np.concatenate(([i], np.delete(np.arange(len(world)), i)))
        pos, flags, ann = world[order], att[order], heard.take(order)
        with np.errstate(divide="ignore"):
            batch = law.velocities(pos, flags, hull, params, announcements=ann)[0]
        plan = law.plan(pos, flags, hull, params, announcements=ann)
        trace: dict = {}
        one = capture_velocity_of_one(law, pos[0], pos[1:], flags[1:], hull, params, trace, announcements=_pairs(ann, range(1, len(pos))))
        assert trace["relayed"] == bool(plan.relayed[0]), f"seed {seed}: relayed {trace['relayed']} vs {plan.relayed[0]}"
        assert abs(trace["delta"] - plan.delta[0]) < TOL or trace["delta"] == plan.delta[0], f"seed {seed}: delta"
        np.testing.assert_allclose(one, batch, rtol=0.0, atol=TOL, err_msg=f"seed {seed} robot {i}")
        via = velocity_of_one(law, pos[0], pos[1:], flags[1:], hull, params, None, _pairs(ann, range(1, len(pos))))
        np.testing.assert_array_equal(via, np.asarray(one))  # laws.velocity_of_one hands them over
        took.append(bool(plan.relayed[0]))
    return took


def test_the_seeded_sweep_reaches_the_relay_and_its_refusals() -> None:
    """The agreement above means something only if the sweep takes announcements, and also refuses some."""
    took = [t for seed in range(40) for law in (LAW, LAWS["no-hop"], LAWS["own-side"]) for t in _agree(seed, RECT, TUGS, law)]
    assert sum(took) >= 5 and len(took) - sum(took) >= 5, f"relayed {sum(took)} of {len(took)}"


def test_the_seeded_sweep_reaches_gap_hints_that_turn_a_blind_robot() -> None:
    """... and only if chains hint at far gaps, and a hint sends some blind robots against their parity."""
    law, hints, turned = LAWS["default"], 0, 0
    for seed in range(60):
        world, att = _world(seed, RECT, TUGS, law)
        made = _check_announcements(law, world, att, RECT, TUGS)
        hints += int(made.hint_ok_ccw.sum() + made.hint_ok_cw.sum())
        for i in np.flatnonzero(~att):
            order = np.concatenate(([i], np.delete(np.arange(len(world)), i)))
            pos, flags = world[order], att[order]
            for number in (0, 1):
                numbered = dataclasses.replace(law, own_index=number)
                plan = numbered.plan(pos, flags, RECT, TUGS, announcements=made.take(order))
                unhinted = dataclasses.replace(numbered, gap_hints=False).plan(pos, flags, RECT, TUGS, announcements=made.take(order))
                turned += abs(plan.delta[0]) == 1e300 and plan.delta[0] != unhinted.delta[0]
    assert hints >= 10 and turned >= 3, f"hints {hints}, blind robots turned {turned}"


class _Recording:
    """The real capture law, recording what simulate asks it to announce and what it then hears."""

    def __init__(self, law: CaptureLaw) -> None:
        self.law, self.name = law, law.name
        self.made: list[tuple[int, Announcements]] = []
        self.heard: list[Announcements | None] = []

    def announce(self, *args, **kwargs):
        made = self.law.announce(*args, **kwargs)
        self.made.append((len(self.heard) + 1, made))  # the step it is made at (velocities not called yet)
        return made

    def velocities(self, *args, announcements=None, **kwargs):
        self.heard.append(announcements)
        return self.law.velocities(*args, announcements=announcements, **kwargs)


def test_the_simulation_hears_announcements_one_state_period_late() -> None:
    starts = random_starts(np.random.default_rng(3), 1, 6, RECT, TUGS, radii_m=(1.8, 2.6))[0]
    sim = SwarmParams(dt_s=0.05, horizon_s=6.0, capture_tolerance_m=0.05, speed_limit_mps=0.3)
    rec = _Recording(LAW)
    simulate(starts, RECT, TUGS, rec, sim)
    assert [step for step, _ in rec.made][:4] == [1, 3, 5, 7]  # every 0.1 s, from that step's state
    made = dict(rec.made)
    assert rec.heard[0] is None and rec.heard[1] is None  # nothing heard before 0.1 s have passed
    for step, heard in enumerate(rec.heard[2:], start=3):
        source = max(k for k in made if k <= step - 2)  # made at least 2 steps (0.1 s) before
        assert heard is not None and np.array_equal(heard.s_ccw, made[source].s_ccw)
        assert np.array_equal(heard.ok_ccw, made[source].ok_ccw) and np.array_equal(heard.ok_cw, made[source].ok_cw)
    assert any(h.ok_ccw.any() or h.ok_cw.any() for h in rec.heard[2:])  # someone attached and announced
    # announcements never heard (delay beyond the horizon): the law without its relay, exactly
    far = SwarmParams(dt_s=0.05, horizon_s=6.0, capture_tolerance_m=0.05, speed_limit_mps=0.3, announce_delay_s=1e6)
    a = simulate(starts, RECT, TUGS, LAW, far)
    b = simulate(starts, RECT, TUGS, dataclasses.replace(LAW, relay=False), far)
    np.testing.assert_array_equal(a.final_positions, b.final_positions)


# ---- relay_keep: the relayed point a robot steers by is kept between steps (docs/capture.md §5.4)

KEEP = dataclasses.replace(LAW, relay_keep=True, relay_keep_s=1.0)  # the kept point as session 6 made it


def _kept_pair(k: KeptPoints | None, row: int = 0) -> tuple[float, bool, float, float, float] | None:
    """The one-robot form's ``kept``: row ``row`` of the batch's, None where nothing is kept (NaN ``s`` where
    only a sweep direction is)."""
    if k is None or not (k.ok[row] or k.sweep[row] != 0.0):
        return None
    if not k.ok[row]:
        return math.nan, False, 0.0, float(k.sweep[row]), float(k.sweep_s[row])
    return float(k.s[row]), bool(k.up[row]), float(k.heard_s[row]), float(k.sweep[row]), float(k.sweep_s[row])


def test_a_kept_point_nearer_than_every_point_heard_is_kept_until_it_goes_stale() -> None:
    # the chain of the first test: the free robot heard the counter-clockwise end (2.18 away) last step; now it
    # hears only the clockwise end (2.22 away: the ccw announcer left its range, as at the ship's bow)
    world, att = _chain(6.02, [4.6, 5.31, 6.02, 6.73, 7.44])
    made = KEEP.announce(world, att, RECT, TUGS)
    first = KEEP.plan(world, att, RECT, TUGS, announcements=made, kept=None, t_s=3.0)
    assert first.relayed[0] and first.kept is not None and first.kept.ok[0] and first.kept.up[0]
    assert abs(first.kept.s[0] - made.s_ccw[5]) < TOL and first.kept.heard_s[0] == 3.0  # heard now
    assert not first.kept.ok[1:].any()  # attached robots keep nothing
    cw_only = Announcements.verified(made.s_ccw, made.s_cw, np.zeros(6, dtype=bool), made.ok_cw)
    for law, t, expect, heard_s in ((KEEP, 3.5, made.s_ccw[5] - 6.02, 3.0),  # kept: nearer, heard 0.5 s ago
                                    (KEEP, 4.0, made.s_cw[1] - 6.02, 4.0),  # 1 s old: gone, the heard one
                                    (LAW, 3.5, made.s_cw[1] - 6.02, None)):  # without relay_keep: turns round
        plan = law.plan(world, att, RECT, TUGS, announcements=cw_only, kept=first.kept, t_s=t)
        assert plan.relayed[0] and abs(plan.delta[0] - expect) < TOL, (law.relay_keep, t)
        assert (plan.kept is None) == (heard_s is None)
        if plan.kept is not None:
            assert plan.kept.heard_s[0] == heard_s and plan.kept.up[0] == (expect > 0)
        u, kept = law.steer_of_one(world[0], world[1:], att[1:], RECT, TUGS, _pairs(cw_only, range(1, 6)),
                                   _kept_pair(first.kept), t)
        np.testing.assert_allclose(u, law.steer(world, att, RECT, TUGS, announcements=cw_only, kept=first.kept,
                                                t_s=t)[0][0], rtol=0.0, atol=TOL)
        assert kept == _kept_pair(plan.kept)
    # a kept point heard nowhere any more is still steered by (nothing heard at all), until it goes stale
    kept_only = KEEP.plan(world, att, RECT, TUGS, announcements=Announcements.none(6), kept=first.kept, t_s=3.9)
    assert kept_only.relayed[0] and abs(kept_only.delta[0] - (made.s_ccw[5] - 6.02)) < TOL
    stale = KEEP.plan(world, att, RECT, TUGS, announcements=Announcements.none(6), kept=first.kept, t_s=4.0)
    assert not stale.relayed[0] and stale.delta[0] == 1e300 and not stale.kept.ok.any()


def test_a_kept_point_taken_meanwhile_is_moved_on_past_what_the_robot_sees() -> None:
    # the second test's scene: the kept point 7.434 is blocked by a late robot committing at the corner
    world, att = _chain(6.02, [4.6, 5.31, 6.02, 6.73])
    late = np.array([-1.5 - 0.27, 0.75 + 0.27])
    now, att_now = np.vstack([world, late]), np.append(att, False)
    kept = KeptPoints(np.array([7.434] + [0.0] * 5), np.array([True] + [False] * 5), np.array([True] + [False] * 5),
                      np.array([1.0] + [0.0] * 5), np.zeros(6), np.full(6, -np.inf))
    plan = KEEP.plan(now, att_now, RECT, TUGS, announcements=Announcements.none(6), kept=kept, t_s=1.5)
    assert plan.relayed[0] and abs(plan.delta[0] - (7.5 + 0.704 - 6.02)) < TOL
    assert abs(plan.kept.s[0] - (7.5 + 0.704)) < TOL and plan.kept.heard_s[0] == 1.0  # moved on, not heard anew


KEEPS = {"keep": KEEP, "own-side": CaptureLaw(relay=True, relay_keep=True, relay_own_side=True),
         "own-side-1": CaptureLaw(relay=True, relay_keep=True, relay_own_side=True, own_index=1),
         "no-hop": CaptureLaw(relay=True, relay_keep=True, relay_hop=False),
         "short": CaptureLaw(relay=True, relay_keep=True, relay_keep_s=0.05),
         "value": CaptureLaw(relay=True, relay_keep=True, relay_pick="value"),
         "value-0": CaptureLaw(relay=True, relay_keep=True, relay_pick="value", relay_pick_gain=0.0),
         "default": CaptureLaw(), "default-1": CaptureLaw(own_index=1)}


@settings(derandomize=True, max_examples=80, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from(sorted(HULLS)), st.sampled_from(sorted(PARAMS)), st.floats(0.0, 2.0),
       st.sampled_from(sorted(KEEPS)), st.sampled_from(["heard", "none", "nothing"]))
def test_both_forms_agree_on_the_kept_point(seed, hull_name, params_name, age, law_name, hearing) -> None:
    _agree_kept(seed, HULLS[hull_name], PARAMS[params_name], age, KEEPS[law_name], hearing)


def test_the_kept_point_agreement_reaches_a_kept_point() -> None:
    """The agreement above means something only if robots in it steer by a kept point, not only by one heard."""
    used = sum(_agree_kept(seed, RECT, TUGS, 0.3, KEEP, hearing) for seed in range(30) for hearing in ("heard", "nothing"))
    assert used >= 10, used


def _agree_kept(seed: int, hull: Hull, params: FieldParams, age: float, law: CaptureLaw, hearing: str) -> int:
    """One-robot form against batch with a random kept point per free robot; how many steered by the kept one.

    ``hearing``: the announcements made ("heard"), announcements with nothing in them ("nothing"), or none
    at all ("none": the batch's None, the one-robot form's None)."""
    world, att = _world(seed, hull, params, law)
    made = law.announce(world, att, hull, params)
    heard = made if hearing == "heard" else Announcements.none(len(world))
    rng = np.random.default_rng(seed)
    used = 0
    for i in np.flatnonzero(~att):
        order = np.concatenate(([i], np.delete(np.arange(len(world)), i)))
        pos, flags, ann = world[order], att[order], heard.take(order)
        m = len(pos)
        kept = KeptPoints.none(m).put(np.array([0]), KeptPoints(np.array([rng.uniform(0.0, hull.perimeter)]),
                                                                 np.array([rng.random() < 0.5]), np.array([True]),
                                                                 np.array([5.0 - age]),
                                                                 np.array([float(rng.integers(-1, 2))]),
                                                                 np.array([5.0 - rng.uniform(0.0, 4.0)])))
        batch_ann = None if hearing == "none" else ann
        one_ann = None if hearing == "none" else _pairs(ann, range(1, m))
        batch_u, batch_kept = law.steer(pos, flags, hull, params, announcements=batch_ann, kept=kept, t_s=5.0)
        one_u, one_kept = law.steer_of_one(pos[0], pos[1:], flags[1:], hull, params, one_ann, _kept_pair(kept), 5.0)
        np.testing.assert_allclose(one_u, batch_u[0], rtol=0.0, atol=TOL, err_msg=f"seed {seed} robot {i}")
        assert (one_kept is None) == (not batch_kept.ok[0] and batch_kept.sweep[0] == 0.0)
        if one_kept is not None and batch_kept.ok[0]:
            assert abs((one_kept[0] - batch_kept.s[0] + 0.5 * hull.perimeter) % hull.perimeter - 0.5 * hull.perimeter) < TOL
            assert one_kept[1:] == (bool(batch_kept.up[0]), float(batch_kept.heard_s[0]), float(batch_kept.sweep[0]),
                                    float(batch_kept.sweep_s[0]))
            used += one_kept[2] != 5.0
        elif one_kept is not None:
            assert math.isnan(one_kept[0]) and one_kept[3:] == (batch_kept.sweep[0], batch_kept.sweep_s[0])
    return used


def test_the_ship_trial_that_never_grasped_with_the_relay_grasps_with_the_kept_point() -> None:
    # ship, seed 1, trial 189 of 1000 (docs/capture.md §5.2): with the relay alone one robot turned between
    # two announced points every other step for the whole 120 s horizon
    from tugswarm.config import load_config
    from tugswarm.study import start_positions, swarm_params

    cfg = load_config("configs/scenarios/ship.toml")
    starts = start_positions(cfg, 1000, 1)[[189]]
    sim = dataclasses.replace(swarm_params(cfg), horizon_s=40.0)
    law = dataclasses.replace(cfg.controller.build_law("capture"), relay_pick="nearest", funnel=0.5, relay_keep_s=1.0,
                              sweep_memory=False, gap_hints=False)  # the law of session 6
    alone = simulate(starts, cfg.hull, cfg.field, dataclasses.replace(law, relay=True, relay_keep=False), sim)
    kept = simulate(starts, cfg.hull, cfg.field, dataclasses.replace(law, relay=True, relay_keep=True), sim)
    assert alone.attached.sum() == 19 and not np.isfinite(alone.time_to_grasp_s[0])
    assert kept.attached.all() and kept.time_to_grasp_s[0] < 20.0


def test_the_same_point_heard_again_is_heard_anew() -> None:
    # a robot in the lane over a chain of five on fleet10's barge, drifting along and hearing the chain's ends
    # (those whose announcer is in its range): whenever the point it steers by is one it hears now, its heard
    # time is now (the kept copy of the same point, one rounding step nearer, used to win and leave it
    # stale: review of 22d308f)
    rng = np.random.default_rng(0)
    rho, lane, per = TUGS.robot_radius, KEEP.spacing(TUGS)[2], RECT.perimeter
    steered = 0
    for _ in range(60):
        c = rng.uniform(0.0, per)
        chain = [(c + d) % per for d in (-1.42, -0.71, 0.0, 0.71, 1.42)]
        world = np.array([_at(RECT, c, rho + lane)] + [_at(RECT, x, rho + 0.01) for x in chain])
        att = np.array([False] + [True] * 5)
        made = KEEP.announce(world, att, RECT, TUGS)
        s, kept, v = c + rng.uniform(-0.2, 0.2), None, rng.choice([-0.013, 0.013])
        for step in range(12):
            t = step * 0.05
            world[0] = _at(RECT, s % per, rho + lane)
            heard_now = KEEP.plan(world, att, RECT, TUGS, announcements=made)  # what it hears, nothing kept
            _, one = KEEP.steer_of_one(world[0], world[1:], att[1:], RECT, TUGS, _pairs(made, range(1, 6)),
                                       _kept_pair(kept), t)
            plan = KEEP.plan(world, att, RECT, TUGS, announcements=made, kept=kept, t_s=t)
            kept = plan.kept
            assert one == _kept_pair(kept)
            if kept.ok[0] and heard_now.relayed[0] and abs(heard_now.delta[0] - plan.delta[0]) < 1e-6:
                steered += 1  # steering by a point heard now (not one whose announcer left its range)
                assert kept.heard_s[0] == t, (c, t, kept.heard_s[0])
            s += v
    assert steered > 300


def test_a_kept_point_on_the_other_side_is_not_taken_with_own_side() -> None:
    # relay_own_side: a robot in the lane takes only points in its own sweep direction, kept ones included
    world, att = _chain(6.02, [4.6, 5.31, 6.02, 6.73, 7.44])
    law = CaptureLaw(relay=True, relay_keep=True, relay_own_side=True, own_index=1)  # sweeps clockwise
    made = law.announce(world, att, RECT, TUGS)
    ccw_kept = KeptPoints(np.array([made.s_ccw[5]] + [0.0] * 5), np.array([True] + [False] * 5),
                          np.array([True] + [False] * 5), np.array([3.0] + [0.0] * 5), np.zeros(6), np.full(6, -np.inf))
    plan = law.plan(world, att, RECT, TUGS, announcements=Announcements.none(6), kept=ccw_kept, t_s=3.2)
    assert not plan.relayed[0] and plan.delta[0] == -1e300  # its own clockwise sweep, not the kept ccw point
    u, kept = law.steer_of_one(world[0], world[1:], att[1:], RECT, TUGS, _pairs(Announcements.none(6), range(1, 6)),
                               _kept_pair(ccw_kept), 3.2)
    np.testing.assert_allclose(u, law.steer(world, att, RECT, TUGS, announcements=Announcements.none(6),
                                            kept=ccw_kept, t_s=3.2)[0][0], rtol=0.0, atol=TOL)
    assert kept is None
    same = KEEP.plan(world, att, RECT, TUGS, announcements=Announcements.none(6), kept=ccw_kept, t_s=3.2)
    assert same.relayed[0]  # without relay_own_side it is kept


def test_with_the_value_pick_a_robot_takes_the_more_valuable_of_two_heard_points() -> None:
    """fleet6's barge (2.2 x 0.8). Robot 1 holds at the top-right corner, robot 2 in the middle of the top
    edge; robot 0 comes down over robot 2, blocked, and verifies neither free end itself. It hears the point D
    beyond robot 2 along the top edge (x = -0.654, |rbar| 0.77, 0.75 of arc away) and the one round the corner
    below robot 1 (1.1, -0.304), |rbar| 1.14, 1.70 away. ``relay_pick = "nearest"`` takes the first,
    ``"value"`` the second (worth more than 10 % more); both forms agree."""
    hull = Hull.rectangle(2.2, 0.8)
    params = FieldParams(ds=1.5, dmin=0.2, nu=5000.0, kappa=2.0, k=0.15, workspace_radius=8.0, robot_radius=0.25)
    found = {}
    for pick in ("nearest", "value"):
        law = CaptureLaw(relay=True, relay_pick=pick)
        world = np.array([[0.1, 1.55], [1.1 + 0.18, 0.4 + 0.18], [0.05, 0.4 + 0.3]])
        att = np.array([False, True, True])
        ann = law.announce(world, att, hull, params)
        plan = law.plan(world, att, hull, params, announcements=ann)
        assert plan.relayed[0] and not (plan.verified_right[0] or plan.verified_left[0])
        found[pick] = float(plan.delta[0])
        trace: dict = {}
        capture_velocity_of_one(law, world[0], world[1:], att[1:], hull, params, trace, announcements=_pairs(ann, (1, 2)))
        assert trace["delta"] == plan.delta[0]
    s0 = float(plan.s[0])
    x_near, _, _ = boundary_at(hull, np.array([s0 + found["nearest"]]))
    x_best, _, _ = boundary_at(hull, np.array([s0 + found["value"]]))
    assert np.hypot(*x_best[0]) > 1.4 * np.hypot(*x_near[0])
    assert abs(found["value"]) > abs(found["nearest"])


def test_the_agreement_reaches_robots_that_the_value_pick_turns() -> None:
    """The forms' agreement with ``relay_pick = "value"`` means something only if robots in its worlds are
    sent elsewhere than the nearest heard point: find such worlds and check the forms on them, and check that
    kept points are steered by too."""
    value = LAWS["value-0"]
    nearest = dataclasses.replace(value, relay_pick="nearest")
    turned = 0
    for hull in HULLS.values():
        for params in PARAMS.values():
            for seed in range(40):
                world, att = _world(seed, hull, params, value)
                heard = value.announce(world, att, hull, params)
                for i in np.flatnonzero(~att):
                    order = np.concatenate(([i], np.delete(np.arange(len(world)), i)))
                    a = value.plan(world[order], att[order], hull, params, announcements=heard.take(order))
                    b = nearest.plan(world[order], att[order], hull, params, announcements=heard.take(order))
                    if a.relayed[0] and a.delta[0] != b.delta[0]:
                        turned += 1
                        _agree(seed, hull, params, value)
    assert turned >= 8, turned
    kept = sum(_agree_kept(seed, RECT, TUGS, 0.3, KEEPS["value-0"], hearing) for seed in range(30)
               for hearing in ("heard", "nothing"))
    assert kept >= 10, kept


def test_a_blind_robot_sweeps_on_the_way_its_dropped_point_lay() -> None:
    # sweep_memory: robot 0 numbered 1 (its parity sweeps clockwise) over the chain, hearing nothing, kept a
    # counter-clockwise point last heard 2 s ago (older than relay_keep_s: dropped) and remembers its way:
    # it sweeps on counter-clockwise; without the memory it turns back clockwise (the bow-cone cycle)
    world, att = _chain(6.02, [4.6, 5.31, 6.02, 6.73, 7.44])
    law = CaptureLaw(own_index=1)
    old = KeptPoints(np.array([7.8] + [0.0] * 5), np.array([True] + [False] * 5), np.array([True] + [False] * 5),
                     np.array([1.0] + [0.0] * 5), np.array([1.0] + [0.0] * 5), np.full(6, -np.inf))
    for memory, way in ((True, 1e300), (False, -1e300)):
        numbered = dataclasses.replace(law, sweep_memory=memory)
        plan = numbered.plan(world, att, RECT, TUGS, announcements=Announcements.none(6), kept=old, t_s=3.0)
        assert not plan.relayed[0] and plan.delta[0] == way
        assert plan.kept.sweep[0] == (1.0 if memory else 0.0) and not plan.kept.ok[0] and plan.kept.sweep[1:].tolist() == [0.0] * 5
        u, kept = numbered.steer_of_one(world[0], world[1:], att[1:], RECT, TUGS, _pairs(Announcements.none(6), range(1, 6)),
                                        _kept_pair(old), 3.0)
        np.testing.assert_allclose(u, numbered.steer(world, att, RECT, TUGS, announcements=Announcements.none(6),
                                                     kept=old, t_s=3.0)[0][0], rtol=0.0, atol=TOL)
        assert (kept is None) == (not memory) and (kept is None or (math.isnan(kept[0]) and kept[3] == 1.0))


def test_a_blind_robot_keeps_its_way_while_the_chain_s_hint_that_way_blinks() -> None:
    # hint_hold_s: robot 0 swept clockwise towards a hint last heard at t = 2 s; now the chain below it passes
    # on only a counter-clockwise hint (the clockwise one vanished for a round, as when the far gap is being
    # filled). Within 3 s it sweeps on clockwise; later, or without the hold, it turns; and a clockwise hint
    # heard but farther is an answer, not a blink: it turns for the nearer one at once
    world, att = _chain(6.02, [4.6, 5.31, 6.02, 6.73, 7.44])
    none, yes = np.zeros(6, dtype=bool), np.array([False] + [True] * 5)
    only_ccw = Announcements(np.zeros(6), np.zeros(6), none, none, np.full(6, 8.5), np.zeros(6), yes, none)
    both = Announcements(np.zeros(6), np.zeros(6), none, none, np.full(6, 8.5), np.full(6, 3.0), yes, yes)
    cw_way = KeptPoints(np.zeros(6), none, none, np.zeros(6), np.array([-1.0] + [0.0] * 5), np.array([2.0] + [-np.inf] * 5))
    law = CaptureLaw()
    for heard, hold, t, way in ((only_ccw, 3.0, 3.0, -1e300), (only_ccw, 3.0, 4.9, -1e300), (only_ccw, 3.0, 5.0, 1e300),
                                (only_ccw, None, 3.0, 1e300), (both, 3.0, 3.0, 1e300)):
        held = dataclasses.replace(law, hint_hold_s=hold)
        plan = held.plan(world, att, RECT, TUGS, announcements=heard, kept=cw_way, t_s=t)
        assert not plan.relayed[0] and plan.delta[0] == way, (hold, t)
        assert plan.kept.sweep[0] == np.sign(way) and plan.kept.sweep_s[0] == (t if way > 0 else 2.0)
        u, kept = held.steer_of_one(world[0], world[1:], att[1:], RECT, TUGS, _pairs(heard, range(1, 6)),
                                    _kept_pair(cw_way), t)
        np.testing.assert_allclose(u, held.steer(world, att, RECT, TUGS, announcements=heard, kept=cw_way,
                                                 t_s=t)[0][0], rtol=0.0, atol=TOL)
        assert kept == _kept_pair(plan.kept)


def test_the_ship_trial_of_seed_2_that_left_a_robot_circling_in_the_bow_cone_grasps() -> None:
    # ship, seed 2, trial 300 of 1000 (docs/capture.md §5.5, §5.6): with the law of session 7 one robot swept
    # clockwise in the bow's vertex cone, heard a better point counter-clockwise at the cone's end, turned,
    # lost it before it crossed the cone and swept clockwise again, for the whole horizon. The sweep memory
    # alone ends it (the robot sweeps on the way the point lay), and so do the gap hints alone
    from tugswarm.config import load_config
    from tugswarm.study import start_positions, swarm_params

    cfg = load_config("configs/scenarios/ship.toml")
    starts = start_positions(cfg, 1000, 2)[[300]]
    sim = dataclasses.replace(swarm_params(cfg), horizon_s=40.0)
    law = cfg.controller.build_law("capture")
    for options, grasps in (({"sweep_memory": False, "gap_hints": False}, False), ({"gap_hints": False}, True),
                            ({"sweep_memory": False}, True), ({}, True)):
        res = simulate(starts, cfg.hull, cfg.field, dataclasses.replace(law, **options), sim)
        assert bool(res.attached.all()) == grasps, options
        assert np.isfinite(res.time_to_grasp_s[0]) == grasps and (not grasps or res.time_to_grasp_s[0] < 25.0)
