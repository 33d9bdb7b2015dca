"""laws.velocity_of_one: a law's one-robot form, or its batch with the own robot as row 0."""

from __future__ import annotations

import numpy as np
import pytest

from tests.helpers import make_config
from tugswarm.core.field import potential
from tugswarm.core.laws import OneRobotLaw, PaperLaw, velocity_of_one

CFG = make_config()
HULL, FIELD = CFG.hull, CFG.field


def _scenes(n: int = 30):  # noqa: ANN202
    rng = np.random.default_rng(21)
    for _ in range(n):
        pts = rng.uniform(-4, 4, size=(9, 2))
        pts = pts[np.abs(HULL.signed_distance(pts)) > 0.3]
        if len(pts) >= 2:
            yield pts, rng.random(len(pts) - 1) < 0.3


@pytest.mark.parametrize("limit", [None, 0.3, 0.01])
def test_the_paper_laws_one_robot_form_is_row_0_of_its_batch(limit: float | None) -> None:
    law = PaperLaw(speed_limit_mps=limit)
    assert isinstance(law, OneRobotLaw)
    for pts, attached_n in _scenes():
        batch = law.velocities(pts, np.concatenate([[False], attached_n]), HULL, FIELD)[0]
        one = law.velocity_of_one(pts[0], pts[1:], attached_n, HULL, FIELD)
        np.testing.assert_allclose(one, batch, rtol=1e-9, atol=1e-12)
        # with the field handed in (what control.py does): the same numbers, bit for bit
        given = law.velocity_of_one(pts[0], pts[1:], attached_n, HULL, FIELD, potential(pts[0], pts[1:], HULL, FIELD))
        np.testing.assert_array_equal(given, one)
        np.testing.assert_array_equal(velocity_of_one(law, pts[0], pts[1:], attached_n, HULL, FIELD), one)


class _BatchOnly:
    """A law with the batch form only (the `ControlLaw` protocol and nothing else)."""

    name = "batch-only"

    def __init__(self) -> None:
        self.calls: list[tuple[np.ndarray, np.ndarray]] = []

    def velocities(self, positions, attached, hull, params, groups=None):  # noqa: ANN001, ANN201
        self.calls.append((positions.copy(), attached.copy()))
        return PaperLaw().velocities(positions, attached, hull, params) + np.arange(len(positions))[:, None]


def test_a_law_without_the_one_robot_form_runs_as_a_batch_with_the_own_robot_first() -> None:
    law = _BatchOnly()
    assert not isinstance(law, OneRobotLaw)
    pts, attached_n = next(_scenes())
    u = velocity_of_one(law, pts[0], pts[1:], attached_n, HULL, FIELD)
    positions, attached = law.calls[-1]
    np.testing.assert_array_equal(positions, pts)
    assert attached.tolist() == [False, *attached_n.tolist()]
    np.testing.assert_array_equal(u, law.velocities(pts, attached, HULL, FIELD)[0])
    velocity_of_one(law, pts[0], np.zeros((0, 2)), None, HULL, FIELD)  # alone, no flags: one row, not attached
    positions, attached = law.calls[-1]
    assert positions.shape == (1, 2) and attached.tolist() == [False]
