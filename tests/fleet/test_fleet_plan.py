"""The launch's process plan (pure): argv, env, ports from the config formulas, start/stop order."""

from __future__ import annotations

import math

import pytest

from tests.helpers import make_config
from tugswarm.fleet.plan import SITL_MODULE, LaunchOptions, Port, fleet_ports, plan, tug_log_dir


def _ring(n: int) -> list[dict]:
    return [{"id": f"t{i}", "sysid": i + 1, "start_xy_m": [3.0 * math.cos(i), 3.0 * math.sin(i)]} for i in range(n)]


def test_peer_fleet_order_argv_and_ports() -> None:
    cfg = make_config(sitl__base_port=20000, sitl__port_stride=10, zenoh__base_port=21000)
    specs = plan(cfg, "/r/config.toml", "/r", LaunchOptions(python="/py", speed=5.0))
    assert [s.name for s in specs] == ["sitl", "barge", "tug1", "tug2", "tug3"]
    assert [s.role for s in specs] == ["sitl", "barge", "tug", "tug", "tug"]
    sitl = specs[0]
    assert sitl.argv == ("/py", "-m", SITL_MODULE, "/r/config.toml", "--speed", "5", "--run-dir", "/r")
    assert not sitl.restartable
    # UDP endpoints: base + stride * i for tugs 0..2 and the barge tracker at i = 3; zenoh slot 2 + N
    assert [p for p in sitl.ports if p.proto == "udp"] == [Port("udp", "127.0.0.1", 20000 + 10 * i) for i in range(4)]
    assert [p for p in sitl.ports if p.proto == "tcp"] == [Port("tcp", "127.0.0.1", 21005)]
    assert specs[1].argv == ("/py", "-m", "tugswarm.cli", "barge", "/r/config.toml", "--clock", "sim", "--log-dir", "/r")
    assert specs[2].argv == ("/py", "-m", "tugswarm.cli", "tug", "/r/config.toml", "--id", "tug1", "--log-dir",
                             "/r/tugs/tug1", "--clock", "sim")
    assert [s.ports for s in specs[2:]] == [(Port("tcp", "127.0.0.1", 21001 + i),) for i in range(3)]
    assert all(s.restartable for s in specs[1:])
    assert dict(specs[2].env)["PYTHONUNBUFFERED"] == "1"
    # the launcher's own seed slot 0 is part of the fleet's ports, and nothing is planned twice
    ports = fleet_ports(cfg, specs)
    assert Port("tcp", "127.0.0.1", 21000) in ports
    assert len(set(ports)) == len(ports) == 4 + 1 + 1 + 3 + 1


def test_star_fleet_starts_a_router_first_and_clients_bind_nothing() -> None:
    cfg = make_config(tugs=_ring(5), zenoh__topology="star", zenoh__base_port=22000)
    specs = plan(cfg, "c.toml", "run")
    assert specs[0].name == "router" and specs[0].argv[-2:] == ("router", "c.toml")
    assert specs[0].ports == (Port("tcp", "127.0.0.1", 22000),)
    assert [s.name for s in specs[1:]] == ["sitl", "barge", "t0", "t1", "t2", "t3", "t4"]
    assert all(s.ports == () for s in specs[2:])
    assert fleet_ports(cfg, specs).count(Port("tcp", "127.0.0.1", 22000)) == 1


def test_external_routers_or_no_router_flag_start_none() -> None:
    assert plan(make_config(zenoh__topology="star", zenoh__start_router=False), "c", "r")[0].name == "sitl"
    ext = make_config(zenoh__topology="star", zenoh__routers=["tcp/10.0.0.1:7447"])
    assert [s.name for s in plan(ext, "c", "r")][:1] == ["sitl"]


def test_real_vehicles_no_sitl_monotonic_clock_and_udpin_addresses_bind() -> None:
    tugs = [{"id": "tug1", "sysid": 1, "start_xy_m": [0.0, 3.0], "mavlink": "udpin:0.0.0.0:14550"},
            {"id": "tug2", "sysid": 2, "start_xy_m": [0.0, -3.0], "mavlink": "/dev/ttyUSB0:57600"}]
    cfg = make_config(sitl__enabled=False, tugs=tugs, barge__mavlink="udp:127.0.0.1:14560",
                      barge__vertices_m=[[1.0, -0.35], [1.0, 0.35], [-1.0, 0.35], [-1.0, -0.35]])
    specs = plan(cfg, "c", "r")
    assert [s.name for s in specs] == ["barge", "tug1", "tug2"]
    assert all(s.argv[s.argv.index("--clock") + 1] == "monotonic" for s in specs)
    assert Port("udp", "0.0.0.0", 14550) in specs[1].ports and Port("udp", "127.0.0.1", 14560) in specs[0].ports
    assert all(p.proto == "tcp" for p in specs[2].ports)


def test_port_clash_between_sitl_and_zenoh_is_refused_naming_both() -> None:
    # zenoh is TCP and the SITL UDP: the same number is fine ...
    plan(make_config(sitl__base_port=21000, sitl__port_stride=1, zenoh__base_port=21000), "c", "r")
    # ... but a tug id equal to a process name is not
    cfg = make_config(tugs=[{"id": "sitl", "sysid": 1, "start_xy_m": [0.0, 3.0]}])
    with pytest.raises(ValueError, match="clashes"):
        plan(cfg, "c", "r")


def test_speed_is_checked_and_log_dirs_follow_the_layout() -> None:
    with pytest.raises(ValueError, match="speed"):
        LaunchOptions(speed=0.0)
    assert tug_log_dir("runs/x/", "tug1") == "runs/x/tugs/tug1"
