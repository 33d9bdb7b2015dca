"""The world: barge + attached tugs as one body, capture, collisions, workspace, release, reproducibility."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from sitl.barge import BargeParams
from sitl.contact import ContactParams
from sitl.dynamics import TugModelParams, mass_matrices, tug_outline
from sitl.environment import EnvironmentParams
from sitl.sensors import BARGE, GpsReading
from sitl.world import World, WorldSpec

TUG = TugModelParams()
BARGE_P = BargeParams()
HALF = TUG.length_m / 2
STERN = -1.0  # the default 2.0 m x 0.7 m hull spans x in [-1, 1], y in [-0.35, 0.35]


def no_damping(p):
    names = [f.name for f in dataclasses.fields(p) if f.name.endswith(("_lin_nspm", "_quad_ns2pm2", "_lin_nms", "_quad_nms2"))]
    return dataclasses.replace(p, **{n: 0.0 for n in names})


def pusher_world(**kw):
    """One tug whose bow sits 2 mm behind the barge's stern, heading +x: captured at construction."""
    return World.create(tug_start_poses=[[STERN - HALF - 0.002, 0.0, 0.0]], **kw)


def quad_root(lin, quad, force):
    return (-lin + math.sqrt(lin * lin + 4.0 * quad * force)) / (2.0 * quad)


def test_a_tug_touching_at_rest_is_captured_at_its_bow():
    w = pusher_world()
    assert w.attached.tolist() == [True]
    np.testing.assert_allclose(w.attach_points[0], (STERN, 0.0), atol=1e-12)
    np.testing.assert_allclose(w.attach_poses[0], (STERN - HALF, 0.0, 0.0), atol=1e-12)


def test_attached_tug_accelerates_the_combined_body_as_f_over_m_total():
    tug, barge = no_damping(TUG), no_damping(BARGE_P)
    w = pusher_world(tug_params=tug, barge_params=barge)
    m_total = (mass_matrices(tug)[0] + mass_matrices(tug)[1])[0, 0] + barge.mass_kg + barge.added_mass_surge_kg
    assert w.composite_mass_matrix[0, 0] == pytest.approx(m_total)
    f = 2.0 * tug.thrust_forward_max_n
    alpha = 1.0 - math.exp(-w.dt / tug.thruster_time_constant_s)
    lag_sum = 0.0
    for k in range(1, 101):
        w.step(np.ones((1, 2)))
        lag_sum += 1.0 - (1.0 - alpha) ** k  # thrust fraction held over step k
    u = w.barge_state().body_velocity
    assert u[0] == pytest.approx(f / m_total * w.dt * lag_sum, rel=1e-9)
    assert abs(u[1]) < 1e-12 and abs(u[2]) < 1e-12
    # once the lag has died out the acceleration is F / m_total
    before = u[0]
    w.step()
    assert (w.barge_state().body_velocity[0] - before) / w.dt == pytest.approx(f / m_total, rel=1e-6)
    tug_u = w.tug_state().body_velocity[0]
    np.testing.assert_allclose(tug_u, w.barge_state().body_velocity, atol=1e-12)  # rides along


def test_attached_tug_reaches_the_combined_terminal_speed():
    w = pusher_world(physics_hz=10.0)
    for _ in range(10 * 60):
        w.step(np.ones((1, 2)))
    lin = BARGE_P.surge_lin_nspm + TUG.surge_lin_nspm
    quad = BARGE_P.surge_quad_ns2pm2 + TUG.surge_quad_ns2pm2
    expected = quad_root(lin, quad, 2.0 * TUG.thrust_forward_max_n)
    assert w.barge_state().velocity_world_mps[0] == pytest.approx(expected, rel=1e-4)
    assert w.attached.all() and not w.incidents


def test_slow_arrival_attaches_and_conserves_momentum():
    tug, barge = no_damping(TUG), no_damping(BARGE_P)
    w = World.create(tug_start_poses=[[STERN - HALF - 0.3, 0.0, 0.0]], tug_params=tug, barge_params=barge)
    for _ in range(50):
        w.step(np.full((1, 2), 0.07))
    w.step(np.zeros((1, 2)))
    for _ in range(60):  # let the thrust lag die out: the tug then coasts at constant speed
        w.step()
    u_before = None
    for _ in range(1000):
        u_before = w.tug_state().body_velocity[0, 0]
        w.step()
        if w.attached[0]:
            break
    assert w.attached[0] and not w.incidents
    assert 0.05 < u_before < ContactParams().capture_speed_mps
    m_t = (mass_matrices(tug)[0] + mass_matrices(tug)[1])[0, 0]
    m_b = barge.mass_kg + barge.added_mass_surge_kg
    assert w.barge_state().body_velocity[0] == pytest.approx(m_t * u_before / (m_t + m_b), rel=1e-9)


def test_fast_impact_is_an_incident_and_does_not_attach():
    w = World.create(tug_start_poses=[[STERN - HALF - 0.6, 0.0, 0.0]])
    speed = None
    for _ in range(400):
        speed = w.tug_state().body_velocity[0, 0]
        w.step(np.full((1, 2), 0.4))
        if w.incidents:
            break
    (inc,) = w.incidents
    assert inc.kind == "barge_impact" and inc.who == (0,)
    assert speed > ContactParams().capture_speed_mps
    assert inc.severity == pytest.approx(speed, rel=0.05)
    assert w.tug_state().body_velocity[0, 0] < 0.0  # bounced
    for _ in range(300):
        w.step(np.zeros((1, 2)))
        assert not w.attached[0]


def test_attached_tugs_ride_rigidly_while_the_barge_turns():
    # two tugs push the stern off-centre (one each side of the centreline, different thrust)
    w = World.create(tug_start_poses=[[STERN - HALF - 0.002, 0.25, 0.0], [STERN - HALF - 0.002, -0.25, 0.0]])
    assert w.attached.all()
    poses = w.attach_poses
    for _ in range(300):
        w.step(np.array([[1.0, 1.0], [0.2, 0.2]]))
    b = w.barge_state()
    assert b.body_velocity[2] < -0.01  # pushed harder on the port side: turns clockwise
    np.testing.assert_array_equal(w.attach_poses, poses)
    st = w.tug_state()
    c, s = math.cos(b.yaw_rad), math.sin(b.yaw_rad)
    expect = b.position_m + poses[:, :2] @ np.array([[c, s], [-s, c]])
    np.testing.assert_allclose(st.position_m, expect, atol=1e-12)
    # each tug's world velocity is the barge's rigid-body velocity at its origin
    lever = st.position_m - b.position_m
    rigid = b.velocity_world_mps + b.body_velocity[2] * np.column_stack((-lever[:, 1], lever[:, 0]))
    np.testing.assert_allclose(st.velocity_world_mps, rigid, atol=1e-12)


def test_tug_tug_overlap_is_recorded_per_contact_episode_and_resolved():
    rho = ContactParams().tug_collision_radius_m
    w = World.create(tug_start_poses=[[-2.0, 5.0, 0.0], [2.0, 5.0, math.pi]])
    bounced = False
    for _ in range(500):
        w.step(np.ones((2, 2)))
        p = w.tug_state().position_m
        assert np.hypot(*(p[1] - p[0])) >= 2.0 * rho - 1e-9  # never inside each other after a step
        if w.incidents and not bounced:
            v = w.tug_state().velocity_world_mps
            bounced = v[0, 0] < 0.0 < v[1, 0]  # the first, fast impact bounces them apart
    collisions = [i for i in w.incidents if i.kind == "tug_collision"]
    assert bounced and collisions and all(i.who == (0, 1) for i in collisions)
    assert 0.0 < collisions[0].severity < 0.05  # overlap depth at onset: under one step of travel
    # they come back and end up pressing bow to bow: one resting episode, no new incidents
    n = len(w.incidents)
    for _ in range(200):
        w.step(np.ones((2, 2)))
    assert len(w.incidents) == n
    assert np.all(np.abs(w.tug_state().velocity_world_mps) < 1e-3)


def test_tugs_never_pass_through_the_barge():
    hull = BARGE_P.hull
    outline = tug_outline(TUG)
    a, b = TUG.length_m / 2, TUG.beam_m / 2
    starts = [[-2.0, 0.0, 0.0], [0.3, 1.5, -math.pi / 4], [-0.4, -1.2, math.pi / 2 + 0.9], [2.0, 0.6, math.pi]]
    w = World.create(tug_start_poses=starts)
    cmds = np.array([[1.0, 1.0], [1.0, 1.0], [1.0, 0.6], [0.8, 1.0]])
    for _ in range(300):
        w.step(cmds)
        st, bs = w.tug_state(), w.barge_state()
        free = ~st.attached
        cb, sb = math.cos(bs.yaw_rad), math.sin(bs.yaw_rad)
        d = st.position_m[free] - bs.position_m
        centre = d @ np.array([[cb, -sb], [sb, cb]])  # tug origins in the barge frame
        rel = st.yaw_rad[free] - bs.yaw_rad
        c, s = np.cos(rel)[:, None], np.sin(rel)[:, None]
        pts = np.stack((c * outline[:, 0] - s * outline[:, 1], s * outline[:, 0] + c * outline[:, 1]), -1)
        pts = (pts + centre[:, None, :]).reshape(-1, 2)
        assert np.min(hull.signed_distance(pts), initial=1.0) >= -1e-9  # no outline vertex inside the hull
        qx = hull.vertices[:, 0] - centre[:, 0:1]
        qy = hull.vertices[:, 1] - centre[:, 1:2]
        ex, ey = c * qx + s * qy, c * qy - s * qx  # hull corners in each tug's frame
        assert np.min((ex / a) ** 2 + (ey / b) ** 2, initial=2.0) >= 1.0 - 1e-9  # no corner inside a tug
    assert any(i.kind == "barge_impact" for i in w.incidents)


def test_leaving_the_workspace_is_recorded_once():
    radius = ContactParams().workspace_radius_m
    w = World.create(tug_start_poses=[[radius - 0.5, 0.0, 0.0]])
    for _ in range(300):
        w.step(np.ones((1, 2)))
    exits = [i for i in w.incidents if i.kind == "workspace_exit"]
    assert len(exits) == 1 and exits[0].who == (0,)
    assert 0.0 < exits[0].severity < 0.02
    assert w.tug_state().position_m[0, 0] > radius + 1.0  # no wall: it kept going


def test_release_detaches_keeps_velocities_and_rearms_once_clear():
    w = pusher_world()
    for _ in range(100):
        w.step(np.ones((1, 2)))
    nu_b = w.barge_state().body_velocity.copy()
    w.release(0)
    assert not w.attached[0] and np.isnan(w.attach_points[0]).all()
    np.testing.assert_array_equal(w.barge_state().body_velocity, nu_b)
    w.step(np.zeros((1, 2)))
    assert not w.attached[0]  # at rest on the hull, but the magnet is off until it is clear
    for _ in range(150):
        w.step(np.full((1, 2), -0.5))
    assert not w.attached[0]
    for _ in range(1500):
        w.step(np.full((1, 2), 0.05))
        if w.attached[0]:
            break
    assert w.attached[0] and not w.incidents


def test_barge_drifts_with_the_current():
    current = EnvironmentParams(current_speed_mps=0.1, current_direction_rad=1.0)
    w = World.create(tug_start_poses=np.zeros((0, 3)), env_params=current, physics_hz=10.0)
    for _ in range(10 * 300):  # the barge's drift time constant is ~22 s (its linear damping is weak)
        w.step()
    np.testing.assert_allclose(w.barge_state().velocity_world_mps, (0.1 * math.cos(1.0), 0.1 * math.sin(1.0)), atol=1e-5)
    assert w.barge_sensor_readings()


def test_wind_pushes_the_barge_downwind():
    wind = EnvironmentParams(wind_speed_mps=8.0, wind_direction_rad=math.pi / 2)
    w = World.create(tug_start_poses=np.zeros((0, 3)), env_params=wind, physics_hz=20.0)
    for _ in range(200):
        w.step()
    v = w.barge_state().velocity_world_mps
    assert v[1] > 0.005 and abs(v[0]) < 1e-9


def test_set_motor_commands_updates_only_the_given_tugs():
    w = World.create(tug_start_poses=[[-5.0, 3.0, 0.0], [-5.0, -3.0, 0.0]])
    w.set_motor_commands([1], [[1.0, 1.0]])
    for _ in range(50):
        w.step()
    u = w.tug_state().body_velocity[:, 0]
    assert u[0] == 0.0 and u[1] > 0.3
    with pytest.raises(ValueError, match="motor_commands"):
        w.step(np.ones((3, 2)))


def test_overlapping_start_poses_are_separated():
    rho = ContactParams().tug_collision_radius_m
    w = World.create(tug_start_poses=[[4.0, 4.0, 0.0], [4.1, 4.0, 0.0]])
    p = w.tug_state().position_m
    assert np.hypot(*(p[1] - p[0])) == pytest.approx(2.0 * rho)
    assert [i.kind for i in w.incidents] == ["tug_collision"]


def scenario(seed):
    env = EnvironmentParams(current_speed_mps=0.05, current_tau_s=20.0, current_speed_sigma_mps=0.02,
                            current_direction_sigma_rad=0.2, wind_speed_mps=3.0, wind_tau_s=5.0,
                            wind_speed_sigma_mps=1.0)
    w = World.create(tug_start_poses=[[-3.0, 0.0, 0.0], [3.0, 0.5, math.pi], [0.0, 3.0, -1.5]], env_params=env,
                     seed=seed)
    readings = []
    for k in range(250):
        w.step(np.array([[0.3, 0.32], [0.3, 0.25], [0.2 + 0.1 * math.sin(k / 30), 0.3]]))
        readings += w.sensor_readings() + w.barge_sensor_readings()
    return w, readings


def test_same_seed_same_trajectory_bit_for_bit():
    w1, r1 = scenario(5)
    w2, r2 = scenario(5)
    np.testing.assert_array_equal(w1._s, w2._s)
    np.testing.assert_array_equal(w1.barge_state().position_m, w2.barge_state().position_m)
    assert r1 == r2 and len(r1) > 100
    w3, r3 = scenario(6)
    assert r3 != r1
    assert not np.array_equal(w3._s, w1._s)  # the current and wind differ too


def test_sensor_readings_come_after_their_latency_and_at_the_rate():
    w = World.create(tug_start_poses=[[-4.0, 0.0, 0.0], [4.0, 0.0, math.pi]], seed=3)
    latency = w.spec.gps.latency_s
    gps = []
    for _ in range(1000):
        w.step(np.full((2, 2), 0.1))
        new = w.sensor_readings()
        for r in new:
            assert w.t - w.dt < r.available_t_s <= w.t + 1e-9
        gps += [r for r in new if isinstance(r, GpsReading)]
    for r in gps:
        assert r.available_t_s == pytest.approx(r.t_s + latency)
    per_tug = [sum(1 for r in gps if r.source == i) for i in range(2)]
    expected = (w.t - latency) * w.spec.gps.rate_hz
    assert all(abs(n - expected) <= 1 for n in per_tug)
    b = w.barge_sensor_readings()
    assert {r.source for r in b} == {BARGE}


def test_truth_record_is_a_plain_row():
    w = pusher_world()
    w.step(np.ones((1, 2)))
    row = w.truth_record().to_row()
    json.dumps(row)
    assert row["tug_attached"] == [True] and row["t"] == pytest.approx(0.01)


def test_spec_validation_names_the_field():
    with pytest.raises(ValueError, match="physics_hz"):
        WorldSpec(tug_start_poses=((0.0, 0.0, 0.0),), physics_hz=5.0)
    with pytest.raises(ValueError, match="integrator"):
        WorldSpec(tug_start_poses=((0.0, 0.0, 0.0),), integrator="euler")
    with pytest.raises(ValueError, match="seed"):
        WorldSpec(tug_start_poses=(), seed=-1)
    with pytest.raises(ValueError, match="tug_start_poses"):
        WorldSpec(tug_start_poses=((0.0, float("nan"), 0.0),))


def test_composite_coriolis_does_no_work_with_asymmetric_attachments():
    # the general Kirchhoff form C(nu) nu = [-r h2, r h1, u h2 - v h1], h = M nu, with a full symmetric M
    from sitl.barge import Composite

    comp = Composite(no_damping(BARGE_P), no_damping(TUG))
    comp.set_attached(np.array([[-1.25, 0.2, 0.3], [0.4, 0.6, -1.7]]))
    m = comp.mass_matrix
    assert abs(m[0, 1]) > 0.01 and abs(m[0, 2]) > 0.01  # really coupled
    s = np.array([0.0, 0.0, 0.0, 0.3, -0.1, 0.4])
    e0 = 0.5 * s[3:] @ m @ s[3:]
    for _ in range(300):
        s = comp.rk4(s, np.zeros(3), np.zeros(2), 0.02)
    assert 0.5 * s[3:] @ m @ s[3:] == pytest.approx(e0, rel=1e-8)
    # and the generalized momentum, expressed in the world frame, is constant (no external force)
    h = m @ s[3:]
    c, sn = math.cos(s[2]), math.sin(s[2])
    h0 = m @ np.array([0.3, -0.1, 0.4])
    np.testing.assert_allclose((c * h[0] - sn * h[1], sn * h[0] + c * h[1]), h0[:2], rtol=1e-8, atol=1e-12)
