"""Client sub-commands: ``meshes``, ``skills``, ``plan``, ``stream``, ``warmup``.

``meshdmp fit --connect ENDPOINT ...`` (registered by the library CLI) is routed to
:func:`remote_fit`. Everything here imports zenoh only inside the command.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

COMMON_EPILOG = """\
Servers are found through zenoh: --connect points at a server's (or a router's) endpoint,
default tcp/127.0.0.1:7447. "no reply" errors mean no server serves that key OR access
control refused this session: zenoh cannot tell them apart. Protocol: protocol/README.md.
"""


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--connect", action="append", metavar="ENDPOINT",
                   help="zenoh endpoint of a server or router (default tcp/127.0.0.1:7447; "
                   "repeatable)")
    p.add_argument("--timeout", type=float, default=30.0,
                   help="seconds allowed per request (default 30)")
    p.add_argument("--wait", type=float, default=0.0, metavar="SECONDS",
                   help="keep retrying this long while no server answers (e.g. during a "
                   "restart; default 0: fail at once)")
    p.add_argument("--zenoh-config", metavar="JSON5",
                   help="zenoh configuration of this client (credentials, TLS)")
    p.add_argument("--json", action="store_true", help="print the raw JSON replies")


def _parser(sub: Any, name: str, description: str) -> argparse.ArgumentParser:
    p = sub.add_parser(name, description=description, epilog=COMMON_EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    _common(p)
    return p


def _plan_args(p: argparse.ArgumentParser, required: bool = True) -> None:
    p.add_argument("--mesh", required=required,
                   help="mesh name on the server (see `meshdmp meshes`)")
    p.add_argument("--skill", required=required,
                   help="skill id (see `meshdmp skills`), or 'latest' for the newest skill")
    p.add_argument("--start", metavar="X,Y,Z", help="start point (default: the skill's)")
    p.add_argument("--centre", metavar="X,Y,Z", help="centre point (default: the skill's)")
    p.add_argument("--duration", type=float, default=15.0, help="seconds (default 15)")
    p.add_argument("--cutoff-hz", type=float, default=5.0,
                   help="orientation low-pass cut-off, Hz (default 5)")
    p.add_argument("--time-scaling", action="store_true",
                   help="slow the motion down until it fits the robot's limits (default: a "
                        "plan over them is refused, naming the limit and the sample)")


def register(subparsers: Any) -> None:
    p = _parser(subparsers, "meshes",
                "List every mesh served by every reachable server, with its size and extent.")
    p.set_defaults(func=cmd_meshes)

    p = _parser(subparsers, "skills",
                "List the skills stored on the servers (fit them with `meshdmp fit --connect`). "
                "--get prints or saves one skill's parameters; --delete removes it (admin key).")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--get", metavar="ID", help="show one skill (its parameters)")
    g.add_argument("--delete", metavar="ID", help="delete one skill")
    p.add_argument("--out", metavar="JSON", help="with --get: save the skill as a JSON file "
                   "usable by `meshdmp rollout --skill`")
    p.set_defaults(func=cmd_skills)

    p = _parser(subparsers, "plan",
                "Ask a server to roll a stored skill out on a mesh; prints a summary and "
                "optionally writes the trajectory CSV (t, position, velocity, normal, "
                "quaternion xyzw, hit_boundary).")
    _plan_args(p)
    p.add_argument("--dt", type=float, default=0.001, help="time step, s (default 0.001)")
    p.add_argument("--out", metavar="CSV", help="write the trajectory here")
    p.set_defaults(func=cmd_plan)

    p = _parser(subparsers, "stream",
                "Subscribe to a new stream, ask a server to plan and stream it, receive every "
                "chunk and report counts, gaps, send lateness and latency. --stop ID stops a "
                "running stream instead ('*' stops all).")
    _plan_args(p, required=False)
    p.add_argument("--rate", type=float, default=None, help="set-points per second "
                   "(default: the server's, 1000)")
    p.add_argument("--chunk", type=int, default=None,
                   help="set-points per message (default: the server's, 10)")
    p.add_argument("--stream-id", help="stream id (default: a fresh one)")
    p.add_argument("--stop", metavar="ID", help="stop the running stream ID instead "
                   "('*': every stream of every server)")
    p.set_defaults(func=cmd_stream)

    p = _parser(subparsers, "warmup",
                "Build the geodesic structures of centres (or along a path) ahead of planning, "
                "on every server serving the mesh; prints progress and cache statistics.")
    p.add_argument("--mesh", required=True, help="mesh name on the server")
    p.add_argument("--centre", action="append", metavar="X,Y,Z", help="a centre (repeatable)")
    p.add_argument("--path", metavar="CSV", help="a polyline x,y,z per line, warmed every "
                   "--spacing metres")
    p.add_argument("--spacing", type=float, help="spacing along --path, m "
                   "(default 2%% of the mesh diagonal)")
    p.set_defaults(func=cmd_warmup)


# -- helpers ------------------------------------------------------------------------------------

def _client(args: argparse.Namespace) -> Any:
    from meshdmp.client.client import Client

    connect = args.connect
    if isinstance(connect, str):  # `meshdmp fit --connect ENDPOINT` passes one string
        connect = [connect]
    return Client(connect, timeout=getattr(args, "timeout", 30.0) or 30.0,
                  wait=getattr(args, "wait", 0.0) or 0.0,
                  config_file=getattr(args, "zenoh_config", None))


def _point(text: str | None, what: str) -> list[float] | None:
    from meshdmp.errors import MeshDMPError

    if text is None:
        return None
    try:
        p = [float(v) for v in text.split(",")]
    except ValueError:
        p = []
    if len(p) != 3:
        raise MeshDMPError(f"--{what} {text!r}: expected X,Y,Z (three numbers, commas)")
    return p


def _skill_id(client: Any, skill: str, mesh: str) -> str:
    from meshdmp.errors import NotFoundError

    if skill != "latest":
        return skill
    skills = client.skills()
    if not skills:
        raise NotFoundError("no skills stored on the servers; fit one with "
                            "`meshdmp fit --connect ENDPOINT --mesh MESH --demo figure8`")
    same = [s for s in skills if s["mesh"] == mesh] or skills
    return same[-1]["id"]


def _print_json(obj: Any) -> None:
    print(json.dumps(obj, indent=2))


# -- commands -----------------------------------------------------------------------------------

def cmd_meshes(args: argparse.Namespace) -> int:
    with _client(args) as c:
        meshes = c.meshes()
    if args.json:
        _print_json(meshes)
        return 0
    print(f"{'mesh':<20} {'server':<24} {'vertices':>9} {'faces':>9} {'diagonal':>9} "
          f"{'boundary':>9}  source")
    for m in meshes:
        print(f"{m['name']:<20} {m['server']:<24} {m['n_vertices']:>9} {m['n_faces']:>9} "
              f"{m['diagonal']:>9.4g} {m['n_boundary_edges']:>9}  {m.get('source', '')}")
    return 0


def cmd_skills(args: argparse.Namespace) -> int:
    with _client(args) as c:
        if args.get:
            rep = c.skill(args.get)
            if args.out:
                with open(args.out, "w", encoding="utf-8") as f:
                    json.dump(rep["params"], f)
                print(f"wrote {args.out}")
            else:
                _print_json(rep if args.json else {"skill": rep["skill"], "params": rep["params"]})
            return 0
        if args.delete:
            rep = c.delete_skill(args.delete)
            print(json.dumps(rep) if args.json else f"deleted {rep['deleted']['id']}")
            return 0
        skills = c.skills()
    if args.json:
        _print_json(skills)
        return 0
    if not skills:
        print("no skills stored; fit one with `meshdmp fit --connect ENDPOINT --mesh MESH "
              "--demo figure8`")
        return 0
    print(f"{'id':<20} {'mesh':<16} {'name':<16} {'rmse (m)':>10} {'period (s)':>10}  servers")
    for s in skills:
        rmse = "-" if s["rmse"] is None else f"{s['rmse']:.3g}"
        period = "-" if s["period"] is None else f"{s['period']:.3f}"
        print(f"{s['id']:<20} {s['mesh']:<16} {s['name'][:16]:<16} {rmse:>10} {period:>10}  "
              f"{','.join(s['servers'])}")
    return 0


def cmd_plan(args: argparse.Namespace) -> int:
    import numpy as np

    with _client(args) as c:
        skill = _skill_id(c, args.skill, args.mesh)
        traj = c.plan(args.mesh, skill, start=_point(args.start, "start"),
                      centre=_point(args.centre, "centre"), duration=args.duration, dt=args.dt,
                      cutoff_hz=args.cutoff_hz, time_scaling=args.time_scaling)
    speed = np.linalg.norm(traj.velocities, axis=1)
    print(f"planned {len(traj)} samples ({traj.t[-1]:.3f} s at dt {traj.dt:g}) of skill {skill} "
          f"on {traj.mesh} by {traj.server}; speed mean {speed.mean():.3g} m/s, max "
          f"{speed.max():.3g} m/s; {int(traj.hit_boundary.sum())} boundary hits")
    peaks, scaling = traj.report.get("peaks"), traj.report.get("time_scaling")
    if peaks:
        print(f"  peaks: {peaks['speed']['value']:.3g} m/s, "
              f"{peaks['angular_speed']['value']:.3g} rad/s, "
              f"{peaks['acceleration']['value']:.3g} m/s^2")
    if scaling:
        print(f"  time-scaled: {scaling['what']}")
    if args.out:
        cols = [traj.t[:, None], traj.positions, traj.velocities, traj.normals]
        header = "t,x,y,z,vx,vy,vz,nx,ny,nz"
        if traj.orientations is not None:
            cols.append(traj.orientations)
            header += ",qx,qy,qz,qw"
        cols.append(traj.hit_boundary[:, None].astype(float))
        np.savetxt(args.out, np.hstack(cols), delimiter=",", header=header + ",hit_boundary",
                   comments="", fmt="%.9g")
        print(f"wrote {args.out}")
    return 0


def print_stream_report(summary: dict[str, Any], out: Any = None) -> None:
    """Human-readable lines for a :meth:`StreamReport.summary` (to ``out``, default stdout)."""
    out = out if out is not None else sys.stdout
    lat, one_way = summary["send_lateness_ms"], summary["latency_ms"]
    print(f"stream {summary['stream_id']}: {summary['received']} of {summary['expected']} "
          f"set-points in {summary['chunks']} chunks; gaps {summary['gaps']}, out of order "
          f"{summary['out_of_order']}; end: {summary['end']}"
          f"{' (SERVER WENT AWAY)' if summary['server_gone'] else ''}", file=out)
    if lat:
        print(f"  send lateness (server clock): p50 {lat['p50']:.3f} ms, p99 {lat['p99']:.3f} "
              f"ms, max {lat['max']:.3f} ms", file=out)
    if one_way:
        print(f"  one-way latency: p50 {one_way['p50']:.3f} ms, p99 {one_way['p99']:.3f} ms, "
              f"max {one_way['max']:.3f} ms", file=out)
    b = summary.get("bridge")
    if b is not None:
        rej = sum(b["rejected"].values())
        print(f"  robot (bridge): {b['outcome'] or b['state']}; {b['accepted']} of "
              f"{b['received']} set-points accepted, {rej} rejected "
              f"{b['rejected'] or ''}, {b['played']} played, {b['missing']} missing, "
              f"{b['control_refused']} control messages refused", file=out)
    if summary.get("failure"):
        print(f"  FAILED: {summary['failure']}", file=out)


def cmd_stream(args: argparse.Namespace) -> int:
    from meshdmp.errors import MeshDMPError

    if args.stop:
        return cmd_stop(args)
    if not args.mesh or not args.skill:
        raise MeshDMPError("stream needs --mesh and --skill (or --stop ID)")
    with _client(args) as c:
        skill = _skill_id(c, args.skill, args.mesh)
        print(f"planning {args.duration:g} s of skill {skill} on {args.mesh} ...", flush=True)
        report = c.stream(args.mesh, skill, stream_id=args.stream_id,
                          start=_point(args.start, "start"),
                          centre=_point(args.centre, "centre"), duration=args.duration,
                          rate_hz=args.rate, chunk_size=args.chunk, cutoff_hz=args.cutoff_hz,
                          time_scaling=args.time_scaling, timeout=args.timeout)
    summary = report.summary()
    if args.json:
        _print_json(summary)
    else:
        print_stream_report(summary)
    return 0 if report.complete else 1


def cmd_stop(args: argparse.Namespace) -> int:
    with _client(args) as c:
        stopped = c.stop_stream(args.stop)
    for s in stopped:
        print(f"stopped {s['stream_id']} after seq {s['last_seq']}")
    if not stopped:
        print("no stream was running")
    return 0


def cmd_warmup(args: argparse.Namespace) -> int:
    import numpy as np

    from meshdmp.errors import MeshDMPError

    centres = [_point(c, "centre") for c in args.centre or []] or None
    path = None
    if args.path:
        try:
            path = np.loadtxt(args.path, delimiter=",", ndmin=2)[:, :3]
        except (OSError, ValueError) as exc:
            raise MeshDMPError(f"--path {args.path}: {exc}") from None
    if centres is None and path is None:
        raise MeshDMPError("give --centre X,Y,Z (repeatable) or --path CSV")

    def progress(rep: dict[str, Any]) -> None:
        print(f"  {rep['server']}: {rep['done']}/{rep['total']} centres", flush=True)

    with _client(args) as c:
        results = c.warmup(args.mesh, centres, path=path, spacing=args.spacing,
                           progress=None if args.json else progress)
    if args.json:
        _print_json(results)
        return 0
    for r in results:
        st = r["stats"]
        print(f"{r['server']}: warmed {r['centres']} centres on {r['mesh']} in "
              f"{r['seconds']:.2f} s ({r.get('workers', 1)} worker(s)); cache: {st['entries']} "
              f"entries, {st['bytes'] / 2**20:.1f} MiB, {st['builds']} builds, {st['hits']} "
              f"hits, {st['misses']} misses")
    return 0


def remote_fit(args: argparse.Namespace) -> int:
    """``meshdmp fit --connect ENDPOINT --mesh NAME --demo CSV|figure8 [--out skill.json]``.

    Fits on the server (the skill is stored there); ``--out`` also saves it locally.
    """
    with _client(args) as c:
        if args.demo == "figure8":
            rep = c.fit(args.mesh, n_basis=getattr(args, "n_basis", None),
                        alpha=getattr(args, "alpha", None),
                        amplitude=getattr(args, "amplitude", None),
                        period=getattr(args, "period", None) or 2.0)
        else:
            if getattr(args, "amplitude", None) is not None:
                from meshdmp.errors import MeshDMPError

                raise MeshDMPError("--amplitude sizes the built-in demonstration: use it "
                                   "with --demo figure8")
            from meshdmp.demonstration import read_demo_csv

            t, X = read_demo_csv(args.demo)
            rep = c.fit(args.mesh, t, X, n_basis=getattr(args, "n_basis", None),
                        alpha=getattr(args, "alpha", None), period=getattr(args, "period", None))
        skill = rep["skill"]
        print(f"fitted skill {skill['id']} on {skill['mesh']} at {rep['server']}: period "
              f"{rep['period']:.4f} s, reproduction RMSE {rep['rmse']:.3g} m "
              f"({rep['seconds']:.2f} s)")
        if rep.get("demo"):
            from meshdmp.demonstration import FitReport

            try:
                print(FitReport.from_dict(rep["demo"]).summary())
            except (KeyError, TypeError, ValueError):  # a server of another version
                print(json.dumps(rep["demo"]))
        if getattr(args, "out", None):
            params = c.skill(skill["id"])["params"]
            with open(args.out, "w", encoding="utf-8") as f:
                json.dump(params, f)
            print(f"wrote {args.out}")
    return 0
