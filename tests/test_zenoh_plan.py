"""The zenoh topology plan (pure): peer mesh with explicit endpoints, star through routers."""

from __future__ import annotations

import itertools

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.helpers import make_config
from tugswarm.config import ConfigError
from tugswarm.zenoh_plan import ROLES, endpoint, listen_ports, peer_slot, plan, plan_tug, router_endpoints


def _tugs(n: int) -> list[dict]:
    # a ring well inside the workspace (radius 8 m), 0.5 m tugs
    import math

    return [{"id": f"t{i}", "sysid": i + 1, "start_xy_m": [3.0 * math.cos(i), 3.0 * math.sin(i)]} for i in range(n)]


def _long_lived(cfg) -> list[tuple[str, int]]:
    return [("launcher", 0), *(("tug", i) for i in range(len(cfg.tugs))), ("barge", 0), ("sitl", 0)]


def test_peer_mesh_slots_ports_and_one_connector_per_pair() -> None:
    cfg = make_config(zenoh__base_port=20000)
    plans = {(r, i): plan(cfg, r, i) for r, i in _long_lived(cfg)}
    assert plans["launcher", 0].listen == ("tcp/127.0.0.1:20000",)
    assert plans["tug", 0].listen == ("tcp/127.0.0.1:20001",)
    assert plans["tug", 2].listen == ("tcp/127.0.0.1:20003",)
    assert plans["barge", 0].listen == ("tcp/127.0.0.1:20004",)
    assert plans["sitl", 0].listen == ("tcp/127.0.0.1:20005",)
    assert listen_ports(cfg) == tuple(range(20000, 20006))
    listens = [p.listen[0] for p in plans.values()]
    assert len(set(listens)) == len(listens)
    for a, b in itertools.combinations(plans.values(), 2):
        connectors = int(b.listen[0] in a.connect) + int(a.listen[0] in b.connect)
        assert connectors == 1, (a, b)
    for p in plans.values():
        assert p.mode == "peer" and p.lease_ms == cfg.zenoh.lease_ms
        assert p.listen[0] not in p.connect


def test_operator_listens_nowhere_and_reaches_every_slot() -> None:
    cfg = make_config(zenoh__base_port=20000)
    op = plan(cfg, "operator")
    assert op.mode == "peer" and op.listen == ()
    assert set(op.connect) == {f"tcp/127.0.0.1:{p}" for p in listen_ports(cfg)}


def test_star_everyone_is_a_client_of_the_local_router() -> None:
    cfg = make_config(zenoh={"topology": "star", "base_port": 21000, "lease_ms": 1500})
    assert router_endpoints(cfg) == ("tcp/127.0.0.1:21000",)
    r = plan(cfg, "router")
    assert (r.mode, r.listen, r.connect, r.lease_ms) == ("router", ("tcp/127.0.0.1:21000",), (), 1500)
    for role, index in [("tug", 0), ("tug", 2), ("barge", 0), ("sitl", 0), ("operator", 0), ("launcher", 0)]:
        p = plan(cfg, role, index)
        assert (p.mode, p.listen, p.connect) == ("client", (), ("tcp/127.0.0.1:21000",))
    assert listen_ports(cfg) == (21000,)


def test_star_with_explicit_routers_chains_them_and_clients_fail_over() -> None:
    routers = ["tcp/10.0.0.1:7447", "tcp/10.0.0.2:7447", "tcp/10.0.0.3:7447"]
    cfg = make_config(zenoh={"topology": "star", "routers": routers})
    assert [plan(cfg, "router", i).connect for i in range(3)] == [(), tuple(routers[:1]), tuple(routers[:2])]
    assert [plan(cfg, "router", i).listen for i in range(3)] == [(r,) for r in routers]
    assert plan(cfg, "tug", 1).connect == tuple(routers)
    with pytest.raises(ValueError, match="index: router index must be in 0..2"):
        plan(cfg, "router", 3)


def test_errors_name_what_is_wrong() -> None:
    cfg = make_config()
    with pytest.raises(ValueError, match="role: a peer mesh has no router"):
        plan(cfg, "router")
    with pytest.raises(ValueError, match="role: must be one of"):
        plan(cfg, "gcs")
    with pytest.raises(ValueError, match="index: tug index must be in 0..2"):
        plan(cfg, "tug", 3)
    with pytest.raises(ValueError, match="operator"):
        peer_slot(cfg, "operator")
    with pytest.raises(ConfigError, match="no tug with id 'nope'"):
        plan_tug(cfg, "nope")
    with pytest.raises(ValueError, match="port: must be in 1..65535"):
        endpoint("127.0.0.1", 70000)
    assert endpoint("::1", 7447) == "tcp/[::1]:7447"


def test_plan_tug_uses_the_config_order() -> None:
    cfg = make_config(zenoh__base_port=20000)
    assert plan_tug(cfg, "tug2").listen == ("tcp/127.0.0.1:20002",)
    assert "tcp/127.0.0.1:20001" in plan_tug(cfg, "tug2").connect


@settings(derandomize=True, max_examples=30, deadline=None)
@given(n=st.integers(1, 12), base=st.integers(1024, 60000), star=st.booleans())
def test_every_plan_is_explicit_and_accepted_by_the_hermetic_config(n: int, base: int, star: bool) -> None:
    from tugswarm.transport.zenoh_bus import make_zenoh_config

    cfg = make_config(tugs=_tugs(n), zenoh={"topology": "star" if star else "peer", "base_port": base})
    roles = [(r, i) for r in ROLES for i in (range(n) if r == "tug" else [0]) if not (r == "router" and not star)]
    for role, index in roles:
        p = plan(cfg, role, index)
        assert p.listen or p.connect
        for ep in p.listen + p.connect:
            assert ep.startswith("tcp/127.0.0.1:")
            assert base <= int(ep.rsplit(":", 1)[1]) <= base + n + 2
        make_zenoh_config(p.mode, p.listen, p.connect, p.lease_ms)  # raises on anything non-hermetic


def test_the_shipped_fleets_use_the_topology_their_size_needs() -> None:
    from pathlib import Path

    from tugswarm.config import load_config

    root = Path(__file__).resolve().parents[1] / "configs"
    big = load_config(root / "fleet50.toml")
    assert big.zenoh.topology == "star" and plan(big, "tug", 49).mode == "client"
    demo = load_config(root / "demo.toml")
    assert demo.zenoh.topology == "peer" and len(plan(demo, "sitl").connect) == 1 + len(demo.tugs) + 1
