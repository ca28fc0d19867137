"""``meshdmp serve``: run a planning server (cheap to import: zenoh loads in the command)."""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
from typing import Any

EPILOG = """\
examples:
  meshdmp serve                               every built-in surface on tcp/127.0.0.1:7447
  meshdmp serve --mesh paper_surface --mesh torus=../shared/meshes/small/torus_1k.obj
  meshdmp serve --listen tls/0.0.0.0:7447 --zenoh-config zenoh/server-standalone.json5
                                              on every interface, TLS + access control
  meshdmp serve --warm paper_surface=0.5,0.5,0.6   warm a centre before answering
  meshdmp serve --mesh panel --record-dir recordings   MCAP of every fit, plan and stream
  meshdmp serve --mesh hood=hood.stl --units mm --cell robot1=cell.toml
                                              a CAD export in millimetres, and a robot cell:
                                              plans naming "robot": "robot1" (and streams to
                                              stream id robot1) are checked against its arm
  meshdmp serve --db postgresql://meshdmp@db.cell/meshdmp --db-password-file /run/secrets/db
                                              skills in PostgreSQL, shared by every server

Off loopback the server needs TLS (tls/ endpoints; over tcp/ set-points travel unencrypted
and can be altered) and access control (an `access_control` section in --zenoh-config):
`python -m meshdmp.server.acl DIR` writes the certificates, credentials and rules
(--insecure: go on without, on a network you trust).
The TOML file format is documented in meshdmp/server/config.py; flags override it.
Keys and messages: protocol/README.md. Stop with Ctrl-C (streams end with reason "stopped").
"""


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "serve",
        description="Run a MeshDMP planning server. It preloads meshes, warms geodesic caches, "
        "answers zenoh queries for fitting and planning (in worker processes) and streams "
        "set-points. Skills are kept in SQLite (default) or PostgreSQL and survive restarts.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", metavar="TOML", help="server configuration file")
    p.add_argument("--mesh", action="append", metavar="[NAME=]SOURCE",
                   help="mesh to serve: a built-in name (paper_surface, panel, fender, plane, cylinder, "
                   "sphere, torus) or a mesh file; repeat for more (replaces the file's meshes; "
                   "default: every built-in)")
    p.add_argument("--warm", action="append", metavar="MESH=X,Y,Z",
                   help="a centre to warm at start-up (repeatable)")
    p.add_argument("--repair", action="store_true",
                   help="apply the documented repairs to mesh files given with --mesh")
    p.add_argument("--units", choices=("m", "cm", "mm", "in"),
                   help="length unit of the mesh files given with --mesh (default m); they "
                   "are converted to metres (everything inside is SI)")
    p.add_argument("--cell", action="append", metavar="ROBOT_ID=CELL_FILE",
                   help="a robot cell (TOML: robot model, tool, part poses; docs/robot.md, 'Robot "
                   "cells'): plans naming that robot, and streams to that stream id, are "
                   "checked against its arm before they are accepted (repeatable)")
    p.add_argument("--listen", action="append", metavar="ENDPOINT",
                   help="zenoh endpoint to listen on (default tcp/127.0.0.1:7447; repeatable; "
                   "'none' to listen nowhere, e.g. behind a router)")
    p.add_argument("--connect", action="append", metavar="ENDPOINT",
                   help="zenoh endpoint to connect to, e.g. a router (repeatable)")
    p.add_argument("--mode", choices=("peer", "client", "router"),
                   help="zenoh session mode (default peer)")
    p.add_argument("--multicast", action="store_true", default=None,
                   help="enable zenoh multicast scouting (off by default)")
    p.add_argument("--zenoh-config", metavar="JSON5",
                   help="base zenoh configuration (access control, TLS, users)")
    _insecure_flag(p)
    p.add_argument("--id", dest="server_id", help="server id (liveliness token "
                   "meshdmp/v1/servers/ID; default srv-<host>-<random>)")
    p.add_argument("--workers", type=int, help="planning worker processes (default 1)")
    p.add_argument("--db", dest="skills_db", metavar="PATH|URL",
                   help="skill store: an SQLite file (default skills.sqlite; also "
                   "sqlite:///PATH), shared by the servers of one machine, or "
                   "postgresql://USER@HOST[:PORT]/DB, shared by every server that reaches it "
                   "(password: --db-password-file, [database] in --config, or PGPASSWORD; "
                   "never in the URL)")
    p.add_argument("--db-password-file", dest="db_password_file", metavar="FILE",
                   help="file whose first line is the PostgreSQL password")
    p.add_argument("--record-dir", metavar="DIR",
                   help="record demonstrations, plans and streamed set-points as MCAP files "
                   "in DIR (open in Foxglove; `meshdmp inspect FILE`); default: no recording")
    p.set_defaults(func=cmd_serve)

    p = subparsers.add_parser(
        "store",
        description="Skill store administration. `copy` copies every skill of one store into "
        "another with its id, record and exact parameter bytes (each checked by its SHA-256 on "
        "both sides; skills already there with the same hash are skipped), e.g. an SQLite file "
        "into the PostgreSQL database a fleet of servers will share. `check` opens a store "
        "(applying its migrations), reads every skill and checks its hash.",
        epilog="examples:\n"
        "  meshdmp store copy skills.sqlite postgresql://meshdmp@db.cell/meshdmp "
        "--db-password-file db-password\n"
        "  meshdmp store check postgresql://meshdmp@db.cell/meshdmp --config server.toml\n",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("action", metavar="{copy,check}", help="what to do")
    p.add_argument("stores", nargs="+", metavar="PATH|URL",
                   help="copy: SOURCE TARGET; check: STORE")
    p.add_argument("--config", metavar="TOML",
                   help="server configuration whose [database] table says how to reach "
                   "PostgreSQL (password file, TLS)")
    p.add_argument("--db-password-file", metavar="FILE",
                   help="file whose first line is the PostgreSQL password")
    p.set_defaults(func=cmd_store)

    p = subparsers.add_parser(
        "router",
        description="Run a zenoh router: a Python zenoh session in router mode (no zenohd "
        "binary needed). Start servers with `meshdmp serve --mode client --listen none "
        "--connect ENDPOINT` and point clients at the router; zenoh routes each query to a "
        "server that serves the mesh it names.",
        epilog="example:\n  meshdmp router --listen tcp/127.0.0.1:7446\n",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--listen", action="append", metavar="ENDPOINT",
                   help="endpoint to listen on (default tcp/127.0.0.1:7446; repeatable)")
    p.add_argument("--connect", action="append", metavar="ENDPOINT",
                   help="other routers to connect to (repeatable)")
    p.add_argument("--multicast", action="store_true", help="enable multicast scouting")
    p.add_argument("--zenoh-config", metavar="JSON5",
                   help="base zenoh configuration (access control, TLS, users)")
    _insecure_flag(p)
    p.set_defaults(func=cmd_router)


def _insecure_flag(p: argparse.ArgumentParser) -> None:
    p.add_argument("--insecure", action="store_true",
                   help="listen or connect off loopback without TLS (tcp/: set-points travel "
                   "unencrypted and unauthenticated and can be altered in flight), or listen "
                   "off loopback without access control (anyone who reaches it may plan, "
                   "stream to a robot and delete skills)")


def check_security(conf: Any, command: str, insecure: bool) -> list[str]:
    """:func:`~meshdmp.protocol.zconfig.check_link_security` (TLS off loopback) and, for a
    listening command, :func:`check_access_control`: the lines to print (raises
    ConfigError where ``--insecure`` is needed)."""
    from meshdmp.protocol.zconfig import check_link_security

    notes = [check_link_security(conf, command, insecure)]
    if command in ("serve", "router"):
        notes.append(check_access_control(conf, command, insecure))
    return [n for n in notes if n]


def check_access_control(conf: Any, command: str, insecure: bool) -> str | None:
    """Refuse to accept sessions from other hosts without access control.

    Parameters
    ----------
    conf : zenoh.Config
        The session's configuration (nothing is opened).
    command : str
        ``"serve"`` or ``"router"`` (for the messages).
    insecure : bool
        ``--insecure``: listen anyway.

    Returns
    -------
    str or None
        The line to print: access control is off (on loopback, or with ``insecure``);
        None when access control is on or the session listens nowhere.

    Raises
    ------
    ConfigError
        A non-loopback listen endpoint without access control, and not ``insecure``.
    """
    from meshdmp.errors import ConfigError
    from meshdmp.protocol.zconfig import is_loopback

    mode = json.loads(conf.get_json("mode"))
    listen = json.loads(conf.get_json("listen/endpoints"))
    if isinstance(listen, dict):  # zenoh's per-mode form
        listen = listen.get(mode, [])
    if mode == "client" or not listen or json.loads(conf.get_json("access_control/enabled")):
        return None
    exposed = [e for e in listen if not is_loopback(e)]
    standalone = "router.json5" if command == "router" else "server-standalone.json5"
    if exposed and not insecure:
        raise ConfigError(
            f"refusing to listen on {', '.join(exposed)} without access control: any host "
            "that reaches it could plan, stream set-points to a robot and delete skills. "
            "Write credentials and rules with `python -m meshdmp.server.acl DIR` and pass "
            f"--zenoh-config DIR/{standalone}; or listen on loopback (tcp/127.0.0.1:PORT); "
            "or pass --insecure on a network you trust")
    if exposed:
        return (f"meshdmp {command}: WARNING: access control is off and listening on "
                f"{', '.join(exposed)} (--insecure): anyone who reaches it is served")
    return (f"meshdmp {command}: access control is off (loopback only; "
            "`python -m meshdmp.server.acl` writes credentials and rules)")


def _warm_specs(config: Any, warm: list[str] | None) -> None:
    from meshdmp.server.config import ConfigError

    by_name = {m.name: m for m in config.meshes}
    for item in warm or []:
        name, sep, xyz = item.partition("=")
        try:
            point = [float(v) for v in xyz.split(",")]
        except ValueError:
            point = []
        if not sep or len(point) != 3:
            raise ConfigError(f"--warm {item!r}: expected MESH=X,Y,Z")
        if name not in by_name:
            raise ConfigError(f"--warm {item!r}: mesh {name!r} is not served "
                              f"({', '.join(by_name)})")
        by_name[name].warm.append(point)


def build_config(args: argparse.Namespace) -> Any:
    """The ServerConfig for parsed ``serve`` arguments."""
    from meshdmp.errors import ConfigError
    from meshdmp.server.config import cell_spec, load_config, mesh_spec

    meshes = None
    if args.mesh:
        meshes = [mesh_spec(m) for m in args.mesh]
        for m in meshes:
            m.repair = bool(args.repair)
            if m.file:   # built-in surfaces are generated in metres
                m.units = args.units or "m"
    elif args.units:
        raise ConfigError("--units applies to the mesh files given with --mesh; in a TOML "
                          "file give units = \"mm\" in the [[mesh]] table")
    cells = dict(cell_spec(c) for c in args.cell or [])
    listen = [] if args.listen == ["none"] else args.listen
    config = load_config(args.config, meshes=meshes, listen=listen, connect=args.connect,
                         mode=args.mode, multicast=args.multicast,
                         zenoh_config=args.zenoh_config, server_id=args.server_id,
                         workers=args.workers, skills_db=args.skills_db,
                         db_password_file=args.db_password_file, record_dir=args.record_dir,
                         cells=cells or None)
    _warm_specs(config, args.warm)
    return config


def _stop_on_signals(stop: threading.Event) -> dict[int, Any]:
    """SIGINT/SIGTERM set ``stop`` (no KeyboardInterrupt: a second Ctrl-C cannot break the
    orderly shutdown); returns the previous handlers."""
    previous: dict[int, Any] = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        previous[sig] = signal.signal(sig, lambda *_: stop.set())
    return previous


def cmd_serve(args: argparse.Namespace) -> int:
    import faulthandler

    from meshdmp.realtime import probe

    from meshdmp.server.service import Server

    config = build_config(args)
    from meshdmp.server.service import zenoh_config

    for notice in check_security(zenoh_config(config), "serve", args.insecure):
        print(notice, file=sys.stderr, flush=True)
    if hasattr(signal, "SIGUSR1"):  # `kill -USR1 PID` prints every thread's stack to stderr
        faulthandler.register(signal.SIGUSR1, all_threads=True)
    stop = threading.Event()
    previous = _stop_on_signals(stop)
    print(f"meshdmp serve: starting {config.server_id} ({config.workers} worker(s); meshes "
          f"{', '.join(m.name for m in config.meshes)}) ...", file=sys.stderr, flush=True)
    try:
        with Server(config) as server:
            where = ", ".join(config.listen or []) or "no listen endpoint"
            print(f"meshdmp serve: {server.id} ready on {where} (mode {config.mode}); skills "
                  f"in {config.skills_db}"
                  + (f"; recording to {config.record_dir}" if config.record_dir else "")
                  + ". Ctrl-C to stop.", file=sys.stderr, flush=True)
            print(f"meshdmp serve: streamer threads get {probe(config.realtime_priority)[1]}",
                  file=sys.stderr, flush=True)
            for name, info in sorted(server.mesh_infos.items()):
                if info.get("warning"):
                    print(f"meshdmp serve: WARNING: {info['warning']}", file=sys.stderr,
                          flush=True)
            from meshdmp.cell import load_cell

            for robot, path in sorted(config.cells.items()):
                parts = sorted(load_cell(path).parts)
                served = [p for p in parts if p in server.mesh_infos]
                print(f"meshdmp serve: robot {robot}: cell {path} places "
                      f"{', '.join(parts) or 'no parts'} (plans naming \"robot\": "
                      f"\"{robot}\" and streams to {robot} are checked)",
                      file=sys.stderr, flush=True)
                if not served:
                    print(f"meshdmp serve: WARNING: the cell of {robot} places no served mesh "
                          f"(served: {', '.join(sorted(server.mesh_infos))}); name its "
                          "[parts.NAME] like the mesh (--mesh NAME=FILE)", file=sys.stderr,
                          flush=True)
            if config.warm_kernels:
                print(f"meshdmp serve: fit, plan and stream kernels compiled (or loaded from "
                      f"numba's cache) in {server.pool.warm_seconds:.1f} s per worker, before "
                      "the liveliness token", file=sys.stderr, flush=True)
            server.serve_forever(stop)
            print("meshdmp serve: stopping (streams end with reason 'stopped') ...",
                  file=sys.stderr, flush=True)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    print("meshdmp serve: stopped", file=sys.stderr)
    return 0


def cmd_store(args: argparse.Namespace) -> int:
    from meshdmp.errors import ConfigError
    from meshdmp.server.config import load_config
    from meshdmp.server.store_backends import copy_store, open_store

    if args.action not in ("copy", "check"):
        raise ConfigError(f"unknown action {args.action!r}; use `meshdmp store copy SOURCE "
                          "TARGET` or `meshdmp store check STORE`")
    want = 2 if args.action == "copy" else 1
    if len(args.stores) != want:
        raise ConfigError(f"meshdmp store {args.action} takes {want} store(s) "
                          f"({'SOURCE TARGET' if want == 2 else 'STORE'}), got "
                          f"{len(args.stores)}")
    config = load_config(args.config, skills_db=args.stores[0],
                         db_password_file=args.db_password_file)
    options = config.database_options()
    stores = [open_store(s, options, monitor=False) for s in args.stores]
    try:
        if args.action == "copy":
            copied, same = copy_store(stores[0], stores[1])
            print(f"meshdmp store: {copied} skill(s) copied from {stores[0].url} to "
                  f"{stores[1].url}; {same} already there (same hash); {len(stores[1])} in "
                  "the target now")
        else:
            records = stores[0].list()
            for rec in records:
                stores[0].get_text(rec.id)  # SkillError if its hash does not match
            print(f"meshdmp store: {stores[0].url}: schema version {stores[0].schema_version()}"
                  f" (found {stores[0].found_version}); {len(records)} skill(s), every hash "
                  "checked")
    finally:
        for st in stores:
            st.close()
    return 0


#: where `meshdmp router` listens by default
ROUTER_ENDPOINT = "tcp/127.0.0.1:7446"


def cmd_router(args: argparse.Namespace) -> int:
    from meshdmp.protocol.zconfig import make_config, open_session

    listen = args.listen or [ROUTER_ENDPOINT]
    conf = make_config(mode="router", listen=listen, connect=args.connect or [],
                       multicast=bool(args.multicast), config_file=args.zenoh_config)
    for notice in check_security(conf, "router", args.insecure):
        print(notice, file=sys.stderr, flush=True)
    stop = threading.Event()
    previous = _stop_on_signals(stop)
    try:
        session = open_session(conf)
        try:
            print(f"meshdmp router: ready on {', '.join(listen)}. Ctrl-C to stop.",
                  file=sys.stderr, flush=True)
            while not stop.wait(0.5):
                pass
        finally:
            session.close()
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return 0
