"""Real MAVLink 2 frames for the record tests, encoded by pymavlink itself (not hand-made bytes)."""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as ml

__all__ = ["autopilot_frames", "daemon_frames"]


def autopilot_frames(n: int, sysid: int = 7) -> list[bytes]:
    """``n`` frames an ArduPilot Rover autopilot (compid 1) could send, a mix of message types."""
    mav = ml.MAVLink(None, srcSystem=sysid, srcComponent=1)
    out: list[bytes] = []
    for i in range(n):
        kind = i % 4
        if kind == 0:
            msg = mav.heartbeat_encode(ml.MAV_TYPE_SURFACE_BOAT, ml.MAV_AUTOPILOT_ARDUPILOTMEGA, 217, 15, 4)
        elif kind == 1:
            msg = mav.global_position_int_encode(100 * i, 515000000 + i, -1000000 + 2 * i, 1000, 0, 10 * i, -5, 0, 9000)
        elif kind == 2:
            msg = mav.attitude_encode(100 * i, 0.01, -0.02, 1.0 + 0.001 * i, 0.0, 0.0, 0.1)
        else:
            msg = mav.named_value_int_encode(100 * i, b"TS_ATTACH", i % 2)
        out.append(bytes(msg.pack(mav)))
        mav.seq = (mav.seq + 1) % 256
    return out


def daemon_frames(n: int, sysid: int = 7) -> list[bytes]:
    """``n`` frames a tug daemon (compid 191) sends: heartbeats and velocity setpoints."""
    mav = ml.MAVLink(None, srcSystem=sysid, srcComponent=191)
    out: list[bytes] = []
    for i in range(n):
        if i % 5 == 0:
            msg = mav.heartbeat_encode(ml.MAV_TYPE_ONBOARD_CONTROLLER, ml.MAV_AUTOPILOT_INVALID, 0, 0, 4)
        else:
            msg = mav.set_position_target_global_int_encode(
                100 * i, sysid, 1, ml.MAV_FRAME_GLOBAL_INT, 2535, 0, 0, 0.0, 0.1 * i, -0.05, 0.0, 0, 0, 0, 0.5, 0
            )
        out.append(bytes(msg.pack(mav)))
        mav.seq = (mav.seq + 1) % 256
    return out


# --------------------------------------------------------------------------------------------
# A closed-loop mission in memory: the SITL (sitl.sim.Sim) and real tug cores through loop.pump,
# each core recorded by a MissionRecorder into a run directory. This is a test/bench harness, not
# the product's lock-step fleet (tugswarm/fleet/lockstep.py): barge poses are the world's truth
# (no barge bridge EKF) and zenoh is an in-memory broadcast with no latency or loss.
# --------------------------------------------------------------------------------------------

from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

EPOCH_S = 1_700_000_000.0
"""UNIX time of sim time 0 in these missions (fixed, so the logs are reproducible byte for byte)."""


def sitl_mission(run_dir: Path, config: Any, seconds: float, *, tug_ids: list[str] | None = None,
                 start_at_s: float = 2.0, events: Any = None) -> dict[str, Any]:
    """Run ``seconds`` of sim time; record every core in ``tug_ids`` (default: all) under ``run_dir``.

    ``events(t, k, inject)`` may inject extra inbound records: ``inject(tug_id, record)``.
    Returns ``{tug_id: core}`` after the run.
    """
    from sitl.sim import Sim

    from tugswarm import __version__
    from tugswarm.codec import payloads
    from tugswarm.config import config_to_table
    from tugswarm.core.messages import BargePose, FleetCommand, FleetCommandKind
    from tugswarm.loop import build, pump
    from tugswarm.record import LogHeader, MavlinkIn, MavlinkOut, MissionRecorder, TickIn, ZenohIn, ZenohOut, git_describe

    sim = Sim.from_config(config)
    all_ids = [t.id for t in config.tugs]
    ids = all_ids if tug_ids is None else tug_ids
    fleet = config.fleet.name
    table = config_to_table(config)
    cores, recorders, inbox = {}, {}, {i: [] for i in ids}
    for i in ids:
        cores[i] = build(config, i)
        header = LogHeader(tug_id=i, config=table, seed=config.fleet.seed, tugswarm_version=__version__,
                           git_describe=git_describe(), epoch_offset_s=EPOCH_S, extra={"harness": "sitl_mission"})
        recorders[i] = MissionRecorder.in_run_dir(run_dir, header)
    dt = sim.world.dt
    tick_every = max(1, round(1.0 / (config.rates.control_hz * dt)))
    start_k = round(start_at_s / dt)
    barge_seq = 0
    try:
        for k in range(round(seconds / dt)):
            sim.step()
            t = round(sim.t, 9)
            for n, i in enumerate(all_ids):
                for _client, data in sim.poll(n):
                    if i in inbox:
                        inbox[i].append(MavlinkIn(t, data))
            if k == 0:
                for i in ids:
                    inbox[i] += [ZenohIn(t, payloads.alive_key(fleet, "tug", j), b"") for j in all_ids if j != i]
            if k % tick_every == 0:
                b = sim.world.barge_state()
                barge_seq += 1
                pose = BargePose(seq=barge_seq, t=t, x_m=float(b.position_m[0]), y_m=float(b.position_m[1]),
                                 yaw_rad=float(b.yaw_rad), vx_mps=float(b.velocity_world_mps[0]),
                                 vy_mps=float(b.velocity_world_mps[1]), yaw_rate_radps=0.0, cov_xx_m2=1e-4,
                                 cov_xy_m2=0.0, cov_yy_m2=1e-4, var_yaw_rad2=1e-4)
                for i in ids:
                    inbox[i].append(ZenohIn(t, payloads.barge_pose_key(fleet), payloads.encode(pose)))
            if k == start_k:
                cmd = FleetCommand(kind=FleetCommandKind.START, seq=1, t=t, issuer="launcher", target="")
                for i in ids:
                    inbox[i].append(ZenohIn(t, payloads.cmd_key(fleet), payloads.encode(cmd)))
            if events is not None:
                events(t, k, lambda i, rec: inbox[i].append(rec))
            if k % tick_every == 0:
                for i in ids:
                    inbox[i].append(TickIn(t))
            for n, i in enumerate(all_ids):
                if i not in inbox:
                    continue
                records, inbox[i] = inbox[i], []
                core, codecs = cores[i]
                for step in pump(core, codecs, records, sink=recorders[i]):
                    for out in step.to_send:
                        if isinstance(out, MavlinkOut):
                            sim.receive(n, out.data, "daemon")
                        elif isinstance(out, ZenohOut):
                            for j in ids:
                                if j != i:
                                    inbox[j].append(ZenohIn(t, out.key, out.data))
    finally:
        for rec in recorders.values():
            rec.close()
    return {i: cores[i][0] for i in ids}


def demo_config(*overrides: str) -> Any:
    """The shipped default demo (three tugs around the Fig. 1 barge), with ``section.key=value`` overrides."""
    from tugswarm.config import apply_overrides, load_config

    cfg = load_config(Path(__file__).resolve().parents[1] / "configs" / "demo.toml")
    return apply_overrides(cfg, list(overrides)) if overrides else cfg


PAPER_LAW = ('controller.law="paper"', "controller.law_options={}")
"""The paper's law (``u = -k grad phi``), whose setpoints depend on every field parameter: the
replay and what-if tests use it whatever law the demo ships with (``demo_config(*PAPER_LAW)``; the
demo's ``[controller.law_options]`` are the capture law's, so they go too)."""
