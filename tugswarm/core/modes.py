"""The tug's state machine: phases, triggers, and the ONE table of transitions between them.

Rules (h11 style):

1. Everything that changes the phase lives in this file. `TugCore` (node.py) *computes* triggers
   from its inputs and feeds them here; it never assigns a phase itself.
2. This file knows nothing about MAVLink, zenoh, estimates or time. A trigger is a fact the node
   has established ("the own position is stale"), and what the node *does* in a phase (which mode
   it asks the autopilot for, whether it sends setpoints) is keyed on the phase in node.py.
3. `TRANSITIONS` is complete: a (phase, trigger) pair that is not in it leaves the phase unchanged.
   That is deliberate, not an omission: e.g. FAULT in HOLD changes nothing (the tug is already
   holding, and the status says why it could not resume).
4. OVERRIDDEN has no way out. A human changed the vehicle's mode (or disarmed it) while we were in
   command; the core never takes the vehicle back (it keeps publishing its state so the others
   still avoid it). Restarting the daemon is the deliberate act that hands control back.

Theory of operation. The node evaluates, on every control tick, the conditions below in the fixed
order of `Trigger` and applies each true one in turn (`step`), so one tick can go WAITING ->
APPROACH -> ATTACHED when a tug starts in contact. Phases:

- CONNECTING: no autopilot heartbeat (yet, or any more while nothing was commanded).
- WAITING: link up, waiting for an own fix, a barge pose and the fleet's start command; also where
  an abort leaves the tug (vehicle in HOLD and disarmed) until the next start.
- APPROACH: GUIDED and armed, velocity setpoints at the control rate.
- ATTACHED: in contact (attachment report, or within the capture tolerance); vehicle in HOLD.
- HOLD: the operator said hold; vehicle in HOLD until resume.
- FAULT: something the controller needs is missing or wrong (own position, barge pose, autopilot
  link, a silent neighbour that was within ds, an invalid output): vehicle in HOLD, the reason in
  the status. Left automatically when every condition clears (HEALTHY), or by operator hold/abort.
- OVERRIDDEN: see rule 4.
"""

from __future__ import annotations

from enum import Enum

__all__ = ["Phase", "Trigger", "TRANSITIONS", "apply", "step", "CONTROLLING", "reachable", "diagram"]


class Phase(Enum):
    """Where the tug is in its mission."""

    CONNECTING = "connecting"
    WAITING = "waiting"
    APPROACH = "approach"
    ATTACHED = "attached"
    HOLD = "hold"
    OVERRIDDEN = "overridden"
    FAULT = "fault"


class Trigger(Enum):
    """Facts the node establishes; their declaration order is the order a tick applies them in."""

    OVERRIDE = "override"
    """The vehicle's mode or arming changed and we did not ask for it."""
    LINK_LOST = "link_lost"
    """No autopilot heartbeat for ``timeouts.link_s``."""
    LINK_UP = "link_up"
    """A recent autopilot heartbeat."""
    ABORT_CMD = "abort"
    """The fleet's abort command: stop, HOLD, disarm; a new start is needed."""
    HOLD_CMD = "hold"
    """The fleet's hold command."""
    RESUME_CMD = "resume"
    """The fleet's resume command."""
    FAULT = "fault"
    """At least one fault condition holds (the node names it in the status)."""
    HEALTHY = "healthy"
    """No fault condition holds."""
    READY = "ready"
    """Started, own fix, barge pose, and no fault: the approach can begin."""
    CONTACT = "contact"
    """Attached to the barge (attachment report) or within the capture tolerance."""
    RELEASED = "released"
    """No longer attached and beyond the release tolerance."""


P, T = Phase, Trigger

TRANSITIONS: dict[Phase, dict[Trigger, Phase]] = {
    P.CONNECTING: {
        T.LINK_UP: P.WAITING,
    },
    P.WAITING: {
        T.LINK_LOST: P.CONNECTING,
        T.READY: P.APPROACH,
    },
    P.APPROACH: {
        T.OVERRIDE: P.OVERRIDDEN,
        T.LINK_LOST: P.FAULT,
        T.ABORT_CMD: P.WAITING,
        T.HOLD_CMD: P.HOLD,
        T.FAULT: P.FAULT,
        T.CONTACT: P.ATTACHED,
    },
    P.ATTACHED: {
        T.OVERRIDE: P.OVERRIDDEN,
        T.ABORT_CMD: P.WAITING,
        T.HOLD_CMD: P.HOLD,
        T.RELEASED: P.APPROACH,
    },
    P.HOLD: {
        T.OVERRIDE: P.OVERRIDDEN,
        T.ABORT_CMD: P.WAITING,
        T.RESUME_CMD: P.APPROACH,
    },
    P.FAULT: {
        T.OVERRIDE: P.OVERRIDDEN,
        T.ABORT_CMD: P.WAITING,
        T.HOLD_CMD: P.HOLD,
        T.HEALTHY: P.APPROACH,
    },
    P.OVERRIDDEN: {},
}
"""phase -> trigger -> next phase. Pairs not listed leave the phase unchanged (rule 3)."""

del P, T

CONTROLLING = frozenset({Phase.APPROACH, Phase.ATTACHED, Phase.HOLD, Phase.FAULT})
"""Phases in which the core is in command of the vehicle (and so watches for a human override)."""


def apply(phase: Phase, trigger: Trigger) -> Phase:
    """The phase after ``trigger`` (unchanged if the table has no entry)."""
    return TRANSITIONS[phase].get(trigger, phase)


_RANK = {trigger: rank for rank, trigger in enumerate(Trigger)}


def step(phase: Phase, triggers: frozenset[Trigger] | set[Trigger]) -> tuple[Phase, list[tuple[Phase, Trigger, Phase]]]:
    """Apply every true trigger in `Trigger` declaration order.

    Returns:
        The final phase and the transitions taken ``(from, trigger, to)``, in order.
    """
    taken: list[tuple[Phase, Trigger, Phase]] = []
    # Declaration order: deterministic, independent of set iteration. Sorting the few true triggers
    # hashes each once (enum hashing is Python code); testing all of `Trigger` against the set, every
    # tick, hashed every member.
    for trigger in sorted(triggers, key=_RANK.__getitem__):
        nxt = apply(phase, trigger)
        if nxt is not phase:
            taken.append((phase, trigger, nxt))
            phase = nxt
    return phase, taken



def reachable(start: Phase = Phase.CONNECTING) -> list[Phase]:
    """Phases reachable from ``start`` through the table (breadth first, table order)."""
    seen = [start]
    for phase in seen:
        for nxt in TRANSITIONS[phase].values():
            if nxt not in seen:
                seen.append(nxt)
    return seen


def diagram() -> str:
    """The table as a Mermaid state diagram (for the docs; generated, never hand-drawn)."""
    lines = ["stateDiagram-v2", f"    [*] --> {Phase.CONNECTING.name}"]
    for phase, row in TRANSITIONS.items():
        for trigger, nxt in row.items():
            lines.append(f"    {phase.name} --> {nxt.name}: {trigger.value}")
    return "\n".join(lines) + "\n"
