"""Every subcommand's ``--help`` is plain text: the docstrings' reST markup stays in the source."""

from __future__ import annotations

import importlib

import pytest

from tugswarm.cli import SUBCOMMANDS, help_description


def test_help_description_takes_the_first_paragraph_without_rest_markup() -> None:
    doc = "``tugswarm x CONFIG``: runs :class:`Thing` on a `Hull`,\n  twice.\n\nMore detail."
    assert help_description(doc) == "tugswarm x CONFIG: runs Thing on a Hull, twice."
    assert help_description(None) == ""


@pytest.mark.parametrize("name", sorted(SUBCOMMANDS))
def test_every_subcommand_help_is_plain_text(name: str, capsys: pytest.CaptureFixture[str]) -> None:
    module, func = SUBCOMMANDS[name][0].split(":")
    with pytest.raises(SystemExit) as done:
        getattr(importlib.import_module(module), func)(["--help"])
    assert done.value.code == 0
    out = capsys.readouterr().out
    assert "usage:" in out and "`" not in out, out
