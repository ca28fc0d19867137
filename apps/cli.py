"""The ``meshdmp`` command: a dispatcher that imports a command's module only when it runs.

:data:`COMMANDS` names every command, the module that implements it and its one-line help;
``meshdmp --help`` is printed from that table alone. ``meshdmp CMD ...`` imports the one
module of ``CMD`` and lets its ``register(subparsers)`` add the command's parser (with its
description and arguments; a module may register several commands, e.g. ``demo``, ``fit``
and ``rollout``); the one-line help stays in the table only.

Values with a leading minus are taken as typed: argparse reads ``--centre -0.002,1.797,0.907``
as an option ``-0.002,...`` and fails ("expected one argument"), since only a single negative
number passes its own check. :func:`negative_values` rewrites such a pair to
``--centre=-0.002,1.797,0.907`` before parsing, for every option of every command that takes
one value (coordinates ``X,Y,Z``, a part pose, ``MESH=X,Y,Z``, a number ``-1e-3``).
"""

from __future__ import annotations

import argparse
import importlib
import re
import sys
from typing import Any, NamedTuple


class Command(NamedTuple):
    """One row of the command table."""

    module: str
    help: str


#: every command, in the order ``meshdmp --help`` lists them: name -> (module, one-line help)
COMMANDS: dict[str, Command] = {
    "demo": Command("meshdmp.apps.library_cmds",
                    "run the main job on built-in defaults (service demo; --local for the "
                    "library demo)"),
    "fit": Command("meshdmp.apps.library_cmds",
                   "learn a skill from a demonstration CSV (t,x,y,z) on a mesh"),
    "rollout": Command("meshdmp.apps.library_cmds",
                       "run a skill on a mesh and write the trajectory CSV (and a plot)"),
    "inspect": Command("meshdmp.apps.inspect_cmd",
                       "summarise an MCAP recording (topics, counts, time span) and plot it"),
    "serve": Command("meshdmp.apps.serve",
                     "run the planning server (zenoh): meshes, skills, plans, 1 kHz set-point "
                     "streams"),
    "router": Command("meshdmp.apps.serve",
                      "run a zenoh router (scale-out: several servers behind one endpoint)"),
    "store": Command("meshdmp.apps.serve",
                     "admin: copy a skill store (SQLite -> PostgreSQL, bit for bit), check one"),
    "meshes": Command("meshdmp.apps.client_cmds", "list the meshes the servers serve"),
    "skills": Command("meshdmp.apps.client_cmds", "list, show or delete stored skills"),
    "plan": Command("meshdmp.apps.client_cmds", "plan a trajectory on a server"),
    "stream": Command("meshdmp.apps.client_cmds",
                      "stream 1 kHz set-points from a server and report"),
    "warmup": Command("meshdmp.apps.client_cmds", "admin: warm a server's geodesic cache"),
    "bridge": Command("meshdmp.apps.bridge_cmd",
                      "robot side: play a set-point stream out at 1 kHz to a robot backend"),
    "gui": Command("meshdmp.apps.gui_cmd",
                   "the operator's page: pick centre and start on the part, preview, run"),
    "paper": Command("meshdmp.apps.paper_cmd",
                     "reproduce the paper's experiments (numbers + PNG figures)"),
}

DESCRIPTION = (
    "MeshDMP: learn rhythmic motions (polishing, grinding, cleaning) from one "
    "demonstration and run them on any triangle mesh; plan them through a Zenoh "
    "service and stream 1 kHz set-points to a robot."
)


def _parser() -> tuple[argparse.ArgumentParser, Any]:
    parser = argparse.ArgumentParser(prog="meshdmp", description=DESCRIPTION)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    return parser, sub


def table_parser() -> argparse.ArgumentParser:
    """The parser of ``meshdmp --help``: every command with its help, no module imported."""
    parser, sub = _parser()
    for name, command in COMMANDS.items():
        p = sub.add_parser(name, help=command.help, add_help=False)
        p.add_argument("rest", nargs=argparse.REMAINDER)
    return parser


def command_parser(name: str) -> argparse.ArgumentParser:
    """The full parser of command ``name``: imports its module and lets it register.

    Raises
    ------
    KeyError
        ``name`` is not in :data:`COMMANDS`.
    """
    parser, sub = _parser()
    importlib.import_module(COMMANDS[name].module).register(sub)
    return parser


#: a value with a leading minus that is a number or a comma-separated list of numbers
_NEGATIVE = re.compile(r"-(\d|\.\d)[\d.eE+-]*(,\s*[-+]?(\d|\.\d)[\d.eE+-]*)*")


def _one_value_options(parser: argparse.ArgumentParser) -> dict[str, argparse.Action]:
    """Option string -> action, for the options of ``parser`` that take exactly one value."""
    return {s: a for a in parser._actions for s in a.option_strings if a.nargs is None}


def negative_values(parser: argparse.ArgumentParser, argv: list[str]) -> list[str]:
    """``argv`` with ``OPTION -VALUE`` joined into ``OPTION=-VALUE`` wherever ``OPTION`` (of the
    command ``argv[0]`` of ``parser``, or an unambiguous prefix of it) takes one value and
    ``-VALUE`` is a number or a list of numbers (``-0.002,1.797,0.907``); the rest unchanged."""
    sub = next((a for a in parser._actions if isinstance(a, argparse._SubParsersAction)), None)
    if sub is None or not argv or argv[0] not in sub.choices:
        return list(argv)
    options = _one_value_options(sub.choices[argv[0]])
    out, i = [argv[0]], 1
    while i < len(argv):
        arg = argv[i]
        if arg == "--":
            return out + argv[i:]
        name = arg if arg in options else None
        if name is None and arg.startswith("--") and "=" not in arg:
            prefixed = {options[o] for o in options if o.startswith(arg)}
            name = arg if len(prefixed) == 1 else None
        if name is not None and i + 1 < len(argv) and _NEGATIVE.fullmatch(argv[i + 1]):
            out.append(f"{arg}={argv[i + 1]}")
            i += 2
            continue
        out.append(arg)
        i += 1
    return out


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] not in COMMANDS:  # --help, no command, or an unknown one
        table = table_parser()
        table.parse_args(argv)  # exits on --help or an unknown command
        table.print_help()
        return 2
    parser = command_parser(argv[0])
    args = parser.parse_args(negative_values(parser, argv))
    from meshdmp.errors import MeshDMPError

    try:
        return int(args.func(args) or 0)
    except MeshDMPError as exc:
        print(f"meshdmp {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
