"""``meshdmp gui``: the operator's page (see :mod:`meshdmp.client.gui`; viser is imported only
when the command runs)."""

from __future__ import annotations

import argparse
import sys


def register(subparsers) -> None:
    """Add the ``gui`` sub-command."""
    p = subparsers.add_parser(
        "gui",
        description="Serve a web page (viser) that is a client of the planning service: choose "
                    "a mesh and a skill (or fit one), click the centre and the start on the "
                    "part, preview the plan coloured by boundary hits, tool clearance and "
                    "speed against the bridge's limits, run it on a robot's bridge and watch "
                    "the commanded pose. Open the printed address in a browser; several "
                    "browsers may watch one page.")
    p.add_argument("--connect", action="append", metavar="ENDPOINT",
                   help="zenoh endpoint of a server or router (default tcp/127.0.0.1:7447; "
                   "repeatable)")
    p.add_argument("--zenoh-config", metavar="FILE",
                   help="zenoh JSON5 config of the page's session (the operator's credentials)")
    p.add_argument("--insecure", action="store_true",
                   help="connect off loopback without TLS (tcp/: plans and set-points travel "
                   "unencrypted and unauthenticated, and can be altered in flight)")
    p.add_argument("--host", default="127.0.0.1",
                   help="address the page is served on (default 127.0.0.1: this machine only)")
    p.add_argument("--port", type=int, default=8080,
                   help="port (default 8080; a busy port moves to the next free one)")
    p.add_argument("--robot", default="robot1", help="default robot (bridge) id to run on")
    p.add_argument("--mesh-file", action="append", metavar="NAME=PATH", default=[],
                   help="draw a served mesh from this local file instead of the server's "
                   "geometry (refused unless its content hash is the server's; repeatable)")
    p.add_argument("--units", choices=("m", "cm", "mm", "in"), default="m",
                   help="length unit of the --mesh-file files (as the server's --units; "
                   "default m)")
    p.add_argument("--timeout", type=float, default=60.0,
                   help="seconds allowed per request (default 60)")
    p.set_defaults(func=_main)


def _main(args: argparse.Namespace) -> int:
    from meshdmp.errors import MeshDMPError

    from meshdmp.client.gui import main
    from meshdmp.protocol.zconfig import DEFAULT_ENDPOINT, check_link_security, client_config

    files = {}
    for item in args.mesh_file:
        name, sep, path = item.partition("=")
        if not sep or not name or not path:
            raise MeshDMPError(f"--mesh-file {item!r}: expected NAME=PATH")
        files[name] = path
    connect = args.connect or [DEFAULT_ENDPOINT]
    notice = check_link_security(client_config(connect, config_file=args.zenoh_config), "gui",
                                 args.insecure)
    if notice:
        print(notice, file=sys.stderr, flush=True)
    return main(connect, zenoh_config=args.zenoh_config,
                host=args.host, port=args.port, mesh_files=files, robot=args.robot,
                timeout=args.timeout, units=args.units)
