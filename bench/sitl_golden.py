"""SITL golden run: one digest of everything the SITL emits, to check that a speed-up changed nothing.

Not a test (it hard-codes no result): run it on the code before and after a change and compare the
printed digests. Two scenarios, all on sim time, no sockets:

* ``demo``: configs/demo.toml (3 tugs), a GCS and a daemon per tug: HEARTBEAT, parameter list, DO_SET_MODE
  GUIDED, arm, SET_MESSAGE_INTERVAL, then 10 Hz setpoints that cycle through velocity only (3559),
  velocity + yaw (2535), yaw rate (1511) and a LOCAL_NED position target, pointed at the barge so
  the tugs touch it (captures, TS_ATTACH); then silence (Rover's 3 s timeout, loiter); a LOITER mode
  change, a disarm and RTL requests on the way;
* ``crowd``: 20 tugs packed around the barge, GUIDED and armed, driving in at full speed (tug-tug and
  hull contacts, captures, workspace checks), one client each.

The digest covers every datagram polled (endpoint, client, bytes), the world's incidents, the vehicles'
counters and the final world state (``repr`` of the floats, so any bit flip shows).

Usage: ``python bench/sitl_golden.py`` (prints one line per scenario and a combined digest). To compare
with the committed code: ``git archive HEAD sitl | tar -x -C /tmp/base`` and run with
``PYTHONPATH=/tmp/base``.
"""

from __future__ import annotations

import hashlib
import math
import os
import sys
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
ROOT = Path(__file__).resolve().parents[1]
if os.environ.get("PYTHONPATH") is None:
    sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink2  # noqa: E402

import sitl  # noqa: E402
from sitl.autopilot import Mode  # noqa: E402
from sitl.sim import Sim, SimOptions  # noqa: E402
from sitl.world import World  # noqa: E402
from tugswarm.config import load_config  # noqa: E402
from tugswarm.core.frames import GeoOrigin  # noqa: E402

from bench_sitl_world import crowd_poses  # noqa: E402  (this directory: one definition of the end-phase rings)


class _Digest:
    def __init__(self) -> None:
        self.h = hashlib.sha256()
        self.datagrams = 0
        self.bytes = 0

    def poll_all(self, sim: Sim) -> None:
        for i in range(len(sim.vehicles)):
            for client, data in sim.poll(i):
                self.h.update(f"{sim.world.step_count}|{i}|{client}|".encode())
                self.h.update(data)
                self.datagrams += 1
                self.bytes += len(data)

    def finish(self, sim: Sim) -> str:
        for inc in sim.world.incidents:
            self.h.update(repr(inc).encode())
        for v in sim.vehicles:
            self.h.update(repr(v.counters).encode())
        ts, bs = sim.world.tug_state(), sim.world.barge_state()
        for arr in (ts.position_m, ts.yaw_rad, ts.body_velocity, ts.attached, bs.position_m, bs.body_velocity):
            self.h.update(repr(np.asarray(arr).tolist()).encode())
        return self.h.hexdigest()


def _run(sim: Sim, digest: _Digest, seconds: float, inputs) -> None:
    end = sim.t + seconds
    while sim.t < end - 1e-9:
        inputs(sim.world.step_count)
        loop = sim.is_loop_step
        sim.step()
        if loop:
            digest.poll_all(sim)


def demo() -> tuple[str, _Digest, Sim]:
    cfg = load_config(ROOT / "configs" / "demo.toml")
    sim = Sim.from_config(cfg, seed=3, options=SimOptions(client_timeout_s=1e9))
    n = sim.n
    gcs = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
    daemons = [mavlink2.MAVLink(None, srcSystem=t.sysid, srcComponent=191) for t in cfg.tugs]
    d = _Digest()

    def send(i: int, mav: mavlink2.MAVLink, client: object, name: str, *args: object) -> None:
        sim.receive(i, bytes(getattr(mav, name + "_encode")(*args).pack(mav)), client)

    for i in range(n + 1):
        send(i, gcs, ("gcs", i), "heartbeat", 6, 8, 0, 0, 0)
    send(0, gcs, ("gcs", 0), "param_request_list", cfg.tugs[0].sysid, 1)
    _run(sim, d, 2.5, lambda k: None)
    for i, t in enumerate(cfg.tugs):
        send(i, daemons[i], ("daemon", i), "heartbeat", 18, 8, 0, 0, 0)
        send(i, daemons[i], ("daemon", i), "command_long", t.sysid, 1, 176, 0, 1, Mode.GUIDED, 0, 0, 0, 0, 0)
        send(i, daemons[i], ("daemon", i), "command_long", t.sysid, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
        send(i, daemons[i], ("daemon", i), "command_long", t.sysid, 1, 511, 0, 30, 100_000, 0, 0, 0, 0, 0)
    barge_ned = (0.0, 0.0)

    def inputs(k: int) -> None:
        if k % 10:
            return
        phase = (k // 400) % 4
        for i, t in enumerate(cfg.tugs):
            x, y = sim.world.tug_state().position_m[i]
            vn, ve = barge_ned[0] - y, barge_ned[1] - x  # toward the barge, NED
            norm = math.hypot(vn, ve) or 1.0
            vn, ve = 0.3 * vn / norm, 0.3 * ve / norm
            heading = math.atan2(ve, vn)
            mav = daemons[i]
            if phase == 0:
                args = (0, t.sysid, 1, 1, 3559, 0, 0, 0, vn, ve, 0, 0, 0, 0, 0, 0)
            elif phase == 1:
                args = (0, t.sysid, 1, 1, 2535, 0, 0, 0, vn, ve, 0, 0, 0, 0, heading, 0)
            elif phase == 2:
                args = (0, t.sysid, 1, 1, 1511, 0, 0, 0, vn, ve, 0, 0, 0, 0, 0, 0.2)
            else:
                args = (0, t.sysid, 1, 1, 3576, 0.5 * y, 0.5 * x, 0, 0, 0, 0, 0, 0, 0, 0, 0)
            send(i, mav, ("daemon", i), "set_position_target_local_ned", *args)

    _run(sim, d, 40.0, inputs)
    _run(sim, d, 5.0, lambda k: None)  # silence: the 3 s timeout, then loiter
    send(0, daemons[0], ("daemon", 0), "command_long", cfg.tugs[0].sysid, 1, 176, 0, 1, Mode.LOITER, 0, 0, 0, 0, 0)
    send(1, daemons[1], ("daemon", 1), "command_long", cfg.tugs[1].sysid, 1, 20, 0, 0, 0, 0, 0, 0, 0, 0)
    send(2, daemons[2], ("daemon", 2), "command_long", cfg.tugs[2].sysid, 1, 400, 0, 0, 21196, 0, 0, 0, 0, 0)
    _run(sim, d, 10.0, lambda k: None)
    return d.finish(sim), d, sim


def crowd() -> tuple[str, _Digest, Sim]:
    n = 20
    poses = crowd_poses(n)
    world = World.create(tug_start_poses=poses, barge_start_pose=(0.0, 0.0, 0.0), seed=5)
    sim = Sim(world, GeoOrigin(38.9829, -76.4841, 0.0), list(range(1, n + 1)) + [250],
              SimOptions(client_timeout_s=1e9))
    d = _Digest()
    clients = [mavlink2.MAVLink(None, srcSystem=i + 1, srcComponent=191) for i in range(n)]
    for i in range(n):
        sim.receive(i, bytes(clients[i].heartbeat_encode(18, 8, 0, 0, 0).pack(clients[i])), ("daemon", i))
    _run(sim, d, 2.0, lambda k: None)
    for ap in sim.autopilots[:n]:
        ap.set_mode(Mode.GUIDED)
        ap.arm(force=True)

    def inputs(k: int) -> None:
        if k % 10:
            return
        for i, c in enumerate(clients):
            yaw_enu = poses[i][2]
            vn, ve = 0.5 * math.sin(yaw_enu), 0.5 * math.cos(yaw_enu)
            sim.receive(i, bytes(c.set_position_target_local_ned_encode(
                0, i + 1, 1, 1, 3559, 0, 0, 0, vn, ve, 0, 0, 0, 0, 0, 0).pack(c)), ("daemon", i))

    _run(sim, d, 20.0, inputs)
    return d.finish(sim), d, sim


def main() -> None:
    print(f"sitl from {Path(sitl.__file__).parent}")
    total = hashlib.sha256()
    for name, fn in (("demo", demo), ("crowd", crowd)):
        digest, d, sim = fn()
        total.update(digest.encode())
        kinds = sorted({inc.kind for inc in sim.world.incidents})
        print(f"{name:>6}: {digest[:16]}  {d.datagrams} datagrams, {d.bytes} bytes, "
              f"{len(sim.world.incidents)} incidents {kinds}, attached {int(sim.world.attached.sum())}")
    print(f"golden: {total.hexdigest()[:16]}")


if __name__ == "__main__":
    main()
