"""The capture law's sweep parity comes from the tug's identity (its index in the fleet config's [[tugs]]),
fed config -> TugCore -> law, not from its row in the daemon's batch (where the own tug is always row 0)."""

from __future__ import annotations

import numpy as np
import pytest

from tests.helpers import make_config
from tugswarm.core.control import law_velocity
from tugswarm.core.law_capture import CaptureLaw
from tugswarm.core.laws import PaperLaw
from tugswarm.core.node import TugCore

CFG = make_config(controller__law="capture")


def _blind_lane_scene(law: CaptureLaw) -> tuple[np.ndarray, np.ndarray]:
    """The own tug in the lane over the barge's top edge, every landing point it could verify taken by
    attached tugs (a chain along the top edge and one round each top corner): it must search blind."""
    lane = law.spacing(CFG.field)[2]
    y = 0.35 + 0.25 + 0.01
    chain = [[x, y] for x in np.arange(-1.0, 1.01, 0.704)] + [[1.26, 0.55], [-1.26, 0.55]]
    return np.array([0.0, 0.6 + lane]), np.array(chain)


def test_each_daemon_core_numbers_its_law_by_the_tugs_index_in_the_config() -> None:
    cores = [TugCore(CFG, tug.id) for tug in CFG.tugs]
    assert [c.law.own_index for c in cores] == [CFG.tug_index(t.id) for t in CFG.tugs] == [0, 1, 2]
    assert all(isinstance(c.law, CaptureLaw) for c in cores)
    # a law without identity (the paper's) is built as before
    assert isinstance(TugCore(make_config(), "tug2").law, PaperLaw)


def test_daemon_tugs_sweep_by_the_parity_of_their_fleet_index() -> None:
    """The daemon's own evaluation (control.law_velocity: own tug as row 0): before this, every tug got row 0's
    even parity and circulated counter-clockwise; now tug2 (index 1) goes clockwise, tug1 and tug3 counter-clockwise."""
    directions = {}
    for tug in CFG.tugs:
        core = TugCore(CFG, tug.id)
        own, nbrs = _blind_lane_scene(core.law)
        plan = core.law.plan(np.vstack([own, nbrs]), np.array([False] + [True] * len(nbrs)), CFG.hull, CFG.field)
        assert not (plan.verified_right[0] or plan.verified_left[0])  # really blind
        u, _ = law_velocity(core.law, own, nbrs, CFG.hull, CFG.field, np.ones(len(nbrs), dtype=bool))
        assert abs(u[0]) > 10 * abs(u[1])  # along the lane over the top edge
        directions[tug.id] = "ccw" if u[0] < 0.0 else "cw"  # counter-clockwise over the top edge is -x
    assert directions == {"tug1": "ccw", "tug2": "cw", "tug3": "ccw"}


def test_own_index_renumbers_row_0_only() -> None:
    law = CaptureLaw()
    assert law.robot_numbers(4).tolist() == [0, 1, 2, 3]
    assert law.for_robot(7).robot_numbers(4).tolist() == [7, 1, 2, 3]
    assert law.for_robot(7).robot_numbers(4, np.array([0, 0, 1, 1])).tolist() == [7, 1, 0, 1]
    assert law.for_robot(3) == CaptureLaw(own_index=3) and law.for_robot(3).own_index == 3
    with pytest.raises(ValueError, match="own_index"):
        CaptureLaw(own_index=-1)


@pytest.mark.parametrize("index", [0, 1, 4, 7])
def test_the_one_robot_form_follows_own_index_like_the_batch_row_0(index: int) -> None:
    """What the daemon evaluates (CaptureLaw.velocity_of_one, law_capture_one.py) is the batch's row 0 for
    any own_index, in the blind scene (where the parity decides) and in random scenes round the barge."""
    law = CaptureLaw().for_robot(index)
    own, nbrs = _blind_lane_scene(law)
    scenes = [(own, nbrs, np.ones(len(nbrs), dtype=bool))]
    rng = np.random.default_rng(index)
    while len(scenes) < 40:
        pts = rng.uniform(-3.0, 3.0, size=(7, 2))
        pts = pts[CFG.hull.signed_distance(pts) > CFG.field.robot_radius + 0.01]
        if len(pts) >= 2:
            scenes.append((pts[0], pts[1:], rng.random(len(pts) - 1) < 0.4))
    for own, nbrs, att in scenes:
        batch = law.velocities(np.vstack([own, nbrs]), np.concatenate([[False], att]), CFG.hull, CFG.field)[0]
        one = law.velocity_of_one(own, nbrs, att, CFG.hull, CFG.field)
        np.testing.assert_allclose(one, batch, rtol=1e-9, atol=1e-12)
