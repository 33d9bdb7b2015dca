"""``tugswarm`` command line: one subcommand per job, each a ``main(argv) -> int`` in its own module.

Subcommands are imported only when run, so ``tugswarm tug`` on a companion computer never imports
matplotlib, and a broken optional part cannot break the others.
"""

from __future__ import annotations

import importlib
import re
import sys

__all__ = ["main", "SUBCOMMANDS", "help_description"]

# name -> ("module:function", one-line help)
SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "launch": ("tugswarm.launch:main", "run a whole fleet (SITL, barge bridge, one daemon per tug) from a config"),
    "sitl": ("sitl.__main__:main", "run the tug-and-barge simulator with one MAVLink endpoint per autopilot"),
    "tug": ("tugswarm.daemon:main", "run one tug's daemon (MAVLink to its autopilot, zenoh to the fleet)"),
    "barge": ("tugswarm.barge_bridge:main", "run the barge bridge (barge tracker MAVLink pose -> zenoh)"),
    "router": ("tugswarm.router:main", "run a zenoh router for a star topology"),
    "fleet": ("tugswarm.operator:main", "operator commands: hold | resume | abort | status | start"),
    "replay": ("tugswarm.replay:main", "re-execute logged tug cores and check their outputs"),
    "plot": ("tugswarm.runplots:main", "regenerate a run directory's figures"),
    "report": ("tugswarm.report:main", "print a run directory's summary"),
    "paper": ("tugswarm.paper:main", "reproduce the paper's figures (fig6, fig8)"),
    "study": ("tugswarm.study:main", "Monte Carlo study of the control laws over random starts"),
}


def help_description(doc: str | None) -> str:
    """A module docstring's first paragraph as ``--help`` text: the reST markup (````literal````, roles,
    `` `reference` ``) that reads well in the source and the docs, taken out for the terminal."""
    first = (doc or "").strip().split("\n\n")[0]
    first = re.sub(r":[a-z]+:`([^`]*)`", r"\1", first)
    first = re.sub(r"``([^`]*)``", r"\1", first)
    return " ".join(re.sub(r"`([^`]*)`", r"\1", first).split())


def _usage() -> str:
    width = max(map(len, SUBCOMMANDS))
    lines = ["usage: tugswarm <command> [options]", "", "commands:"]
    lines += [f"  {name:<{width}}  {help_}" for name, (_, help_) in SUBCOMMANDS.items()]
    lines += ["", "tugswarm <command> --help for a command's options"]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if not args or args[0] in ("-h", "--help"):
        print(_usage())
        return 0 if args else 2
    if args[0] == "--version":
        from tugswarm import __version__

        print(f"tugswarm {__version__}")
        return 0
    name, rest = args[0], args[1:]
    if name not in SUBCOMMANDS:
        print(f"tugswarm: unknown command {name!r}\n\n{_usage()}", file=sys.stderr)
        return 2
    module_name, _, function_name = SUBCOMMANDS[name][0].partition(":")
    module = importlib.import_module(module_name)
    return int(getattr(module, function_name)(rest) or 0)


if __name__ == "__main__":
    sys.exit(main())
