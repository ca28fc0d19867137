"""The ``meshdmp`` command.

Sub-commands live beside the code they drive; each module below exposes
``register(subparsers)`` and must be cheap to import (no zenoh at module top),
so ``meshdmp --help`` stays fast and lists everything.
"""

from __future__ import annotations

import argparse
import importlib
import sys

#: modules that add sub-commands, in the order they appear in ``--help``
COMMAND_MODULES = (
    "meshdmp.apps.library_cmds",             # demo, fit, rollout (library; local files)
    "meshdmp.apps.inspect_cmd",    # inspect
    "meshdmp.apps.serve",       # serve
    "meshdmp.apps.client_cmds",       # meshes, skills, plan, stream, warmup
    "meshdmp.apps.bridge_cmd",  # bridge (robot side)
    "meshdmp.apps.gui_cmd",   # gui (the operator's page; viser imported when it runs)
    "meshdmp.apps.paper_cmd",        # paper (reproduce the experiments)
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="meshdmp",
        description=(
            "MeshDMP: learn rhythmic motions (polishing, grinding, cleaning) from one "
            "demonstration and run them on any triangle mesh; plan them through a Zenoh "
            "service and stream 1 kHz set-points to a robot."
        ),
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:  # a part not built yet
            if exc.name != name:
                raise
            continue
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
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
