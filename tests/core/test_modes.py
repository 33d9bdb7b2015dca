"""The tug state machine: the table is walked, not trusted."""

from __future__ import annotations

import pytest

from tugswarm.core.modes import CONTROLLING, TRANSITIONS, Phase, Trigger, apply, diagram, reachable, step


def test_every_phase_has_a_row_and_is_reachable_from_connecting() -> None:
    assert set(TRANSITIONS) == set(Phase)
    assert set(reachable()) == set(Phase)


def test_overridden_is_absorbing() -> None:
    for trigger in Trigger:
        assert apply(Phase.OVERRIDDEN, trigger) is Phase.OVERRIDDEN


@pytest.mark.parametrize("phase", sorted(CONTROLLING, key=lambda p: p.value), ids=lambda p: p.value)
def test_every_controlling_phase_yields_to_a_human_and_to_abort(phase: Phase) -> None:
    assert apply(phase, Trigger.OVERRIDE) is Phase.OVERRIDDEN
    assert apply(phase, Trigger.ABORT_CMD) is Phase.WAITING


def test_override_means_nothing_when_we_are_not_in_command() -> None:
    for phase in set(Phase) - CONTROLLING:
        assert apply(phase, Trigger.OVERRIDE) is phase


def test_every_non_terminal_phase_can_leave() -> None:
    for phase in set(Phase) - {Phase.OVERRIDDEN}:
        assert TRANSITIONS[phase], phase


def test_approach_stops_on_every_kind_of_trouble() -> None:
    assert apply(Phase.APPROACH, Trigger.FAULT) is Phase.FAULT
    assert apply(Phase.APPROACH, Trigger.LINK_LOST) is Phase.FAULT
    assert apply(Phase.APPROACH, Trigger.HOLD_CMD) is Phase.HOLD


def test_fault_recovers_only_when_healthy_and_hold_needs_resume() -> None:
    assert apply(Phase.FAULT, Trigger.HEALTHY) is Phase.APPROACH
    assert apply(Phase.FAULT, Trigger.READY) is Phase.FAULT
    assert apply(Phase.HOLD, Trigger.HEALTHY) is Phase.HOLD
    assert apply(Phase.HOLD, Trigger.RESUME_CMD) is Phase.APPROACH


def test_only_ready_starts_an_approach() -> None:
    into_approach = {
        (phase, trigger) for phase, row in TRANSITIONS.items() for trigger, nxt in row.items() if nxt is Phase.APPROACH
    }
    assert into_approach == {
        (Phase.WAITING, Trigger.READY),
        (Phase.ATTACHED, Trigger.RELEASED),
        (Phase.HOLD, Trigger.RESUME_CMD),
        (Phase.FAULT, Trigger.HEALTHY),
    }


def test_step_applies_triggers_in_declaration_order_within_one_tick() -> None:
    phase, taken = step(Phase.CONNECTING, {Trigger.CONTACT, Trigger.READY, Trigger.LINK_UP})
    assert phase is Phase.ATTACHED
    assert [t for _, t, _ in taken] == [Trigger.LINK_UP, Trigger.READY, Trigger.CONTACT]


def test_step_a_resume_into_a_fault_lands_in_fault() -> None:
    phase, taken = step(Phase.HOLD, {Trigger.FAULT, Trigger.RESUME_CMD})
    assert phase is Phase.FAULT
    assert taken == [(Phase.HOLD, Trigger.RESUME_CMD, Phase.APPROACH), (Phase.APPROACH, Trigger.FAULT, Phase.FAULT)]


def test_unlisted_pairs_change_nothing() -> None:
    for phase, row in TRANSITIONS.items():
        for trigger in set(Trigger) - set(row):
            assert step(phase, {trigger}) == (phase, [])


def test_diagram_has_one_edge_per_table_entry() -> None:
    text = diagram()
    assert text.count("-->") == 1 + sum(len(row) for row in TRANSITIONS.values())
    assert "APPROACH --> FAULT: fault" in text
