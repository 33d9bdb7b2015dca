"""Where the capture law lands disc robots (docs/capture.md §4): round a vertex to its best contact, and at a
free vertex seen on the landing stretch rather than at a much poorer chain end."""

from __future__ import annotations

import numpy as np

from tugswarm.config import load_config
from tugswarm.core.field_params import FieldParams
from tugswarm.core.geometry import Hull
from tugswarm.core.law_capture import CaptureLaw
from tugswarm.core.swarm import SwarmParams, simulate
from tugswarm.study import start_positions, swarm_params

TUGS = FieldParams(ds=1.5, dmin=0.2, nu=5000.0, kappa=2.0, k=0.15, workspace_radius=8.0, robot_radius=0.25)
BARGE = Hull.rectangle(2.2, 0.8)  # configs/scenarios/fleet6.toml
SIM = SwarmParams(dt_s=0.05, horizon_s=40.0, capture_tolerance_m=0.05, speed_limit_mps=0.3)


def _land(law: CaptureLaw, starts: list[list[float]], attached: int = 0, params: FieldParams = TUGS):  # noqa: ANN202
    """Simulate from ``starts``; the first ``attached`` robots start attached (they hold)."""
    p = np.array(starts, dtype=float)
    limits = np.where(np.arange(len(p)) < attached, 0.0, 0.3)
    return simulate(p, BARGE, params, law, SIM, speed_limit_mps=limits)


def test_a_lone_tug_landing_at_a_corner_turns_round_it_to_the_diagonal() -> None:
    """Arriving over the top edge, near the top-right corner: the landing point is the vertex. Without the turn
    the tug stops where it enters the vertex's normal cone (|r| 1.26-1.28); with it, near the diagonal
    (1.1, 0.4) + 0.25 (1.1, 0.4)/|.|, |r| = 1.42."""
    start = [[0.6, 1.9]]
    steered = _land(CaptureLaw(funnel=0.5), start)  # the narrow funnel of the law before session 7
    plain = _land(CaptureLaw(funnel=0.5, corner_steer=False), start)
    wide = _land(CaptureLaw(), start)  # the default funnel, 2.0: down earlier, 17 degrees short of the diagonal
    assert wide.attached.all() and np.hypot(*wide.final_positions[0, 0]) > 1.39
    assert steered.attached.all() and plain.attached.all()
    r_steered = np.hypot(*steered.final_positions[0, 0])
    r_plain = np.hypot(*plain.final_positions[0, 0])
    assert r_plain < 1.29
    assert r_steered > 1.39
    direction = steered.final_positions[0, 0] - np.array([1.1, 0.4])
    # within the landing dead band (0.25 dmin = 0.05 m of arc, 11.5 degrees at rho = 0.25) plus a little
    assert np.degrees(abs(np.arctan2(direction[1], direction[0]) - np.arctan2(0.4, 1.1))) < 16.0


def test_a_verified_free_vertex_on_the_landing_stretch_beats_a_chain_end_mid_edge() -> None:
    """Robot 0 holds at the top-right corner (its blocked arc reaches 0.7 along the top edge); robot 1 arrives
    over the middle of the top edge. Its nearest landing point is the end of that blocked arc (|rbar| 0.57);
    the top-left vertex (|rbar| 1.17) is free, and with a 3 m range the robot can verify it: it lands there.
    With fleet6's own 1.5 m range it cannot, and lands at the chain end as before."""
    starts = [[1.28, 0.58], [0.3, 1.8]]
    far = FieldParams(ds=3.0, dmin=0.2, nu=5000.0, kappa=2.0, k=0.15, workspace_radius=8.0, robot_radius=0.25)
    best = _land(CaptureLaw(), starts, attached=1, params=far)
    nearest = _land(CaptureLaw(vertex_gain=None), starts, attached=1, params=far)
    short = _land(CaptureLaw(), starts, attached=1)
    assert short.attached.all() and short.final_positions[0, 1, 0] > 0.0
    assert best.attached.all() and nearest.attached.all()
    assert nearest.final_positions[0, 1, 0] > 0.0  # by the chain end, right of the middle
    assert best.final_positions[0, 1, 0] < -1.0  # at the top-left corner
    assert np.hypot(*best.final_positions[0, 1]) > 1.39


def test_an_unverified_vertex_does_not_make_a_robot_chatter() -> None:
    """configs/scenarios/ship.toml, trial 89 of 1000 (seed 1): with the vertex taken on sight alone, robot 15
    shuttled between x = -0.040 and -0.025 over the top edge for the whole 120 s (a blocker 1.00 m away came
    into range and left it every other step). With verification it attaches with the rest."""
    cfg = load_config("configs/scenarios/ship.toml")
    start = start_positions(cfg, 1000, 1)[89]
    res = simulate(start, cfg.hull, cfg.field, CaptureLaw(), swarm_params(cfg))
    assert res.attached.all() and res.collisions.sum() == 0


def test_of_two_equal_free_vertices_the_robot_takes_the_nearer_one_it_verifies() -> None:
    """A rectangle's four vertices have the same |rbar|. Robot 0 holds on the top edge at x = 0.45; robot 1,
    arriving over the middle, escapes to the end of its blocked arc at x = -0.25 (|rbar| 0.47), beyond which
    the landing stretch holds the top-left vertex (0.85 of arc on) and, round it, the bottom-left one (1.65
    on). The better vertex is the nearer of the two, which the robot verifies as it comes down. (Before, the
    first of the equal vertices in the hull's order was taken, the bottom-left one here; it was never
    verified and the robot landed at the chain end, |r| 0.73: fleet6's trial 166 of 200 lost a corner so.)"""
    res = _land(CaptureLaw(), [[0.45, 0.66], [0.0, 1.6]], attached=1)
    assert res.attached.all()
    x, y = res.final_positions[0, 1]
    assert x < -1.1 and y > 0.4 and np.hypot(x, y) > 1.39  # round the top-left corner, near its diagonal
