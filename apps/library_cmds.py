"""Library sub-commands: ``demo``, ``fit``, ``rollout`` (local files, no server)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from meshdmp.demonstration import read_demo_csv
from meshdmp.errors import SkillError


def mesh_from_arg(spec: str, repair: bool = False):
    """A mesh from a file path, or a built-in surface name (``paper_surface``, ``plane``, ...)."""
    from meshdmp import load_mesh, surfaces

    name = spec[len("builtin:"):] if spec.startswith("builtin:") else spec
    if name in surfaces.BUILTIN and not Path(spec).exists():
        return surfaces.builtin(name)
    return load_mesh(spec, repair=repair)


def parse_point(text: str | None, what: str):
    if text is None:
        return None
    try:
        p = np.array([float(v) for v in text.split(",")])
    except ValueError:
        raise SkillError(f"--{what} must be three numbers x,y,z separated by commas, got {text!r}") from None
    if p.shape != (3,) or not np.isfinite(p).all():
        raise SkillError(f"--{what} must be three finite numbers x,y,z, got {text!r}")
    return p


# ----------------------------------------------------------------- commands
def cmd_fit(args) -> int:
    if getattr(args, "connect", None):
        from .client_cmds import remote_fit

        return remote_fit(args)
    from meshdmp.dmp import MeshDMP

    if not args.out:
        raise SkillError("--out skill.json is required for a local fit (or pass --connect to fit on a server)")
    mesh = mesh_from_arg(args.mesh, args.repair)
    if args.demo == "figure8":  # the planning service's built-in demonstration, made here
        from meshdmp import surfaces

        period = args.period or 2.0
        amp = args.amplitude if args.amplitude is not None else \
            surfaces.builtin_demo_amplitude(mesh, period)
        t, X = surfaces.figure8_demo(mesh, period=period, amplitude=amp)
    else:
        t, X = read_demo_csv(args.demo)
    skill = MeshDMP(n_basis=args.n_basis, alpha=args.alpha, beta=args.beta, frame=args.frame)
    skill.fit(mesh, t, X, centre=parse_point(args.centre, "centre"),
              period=period if args.demo == "figure8" else args.period)
    skill.save(args.out)
    print(f"fitted {len(t)} samples on {mesh.name} ({len(mesh.vertices)} vertices): period {skill.period_:.4f} s, "
          f"reproduction RMSE {skill.rmse_:.3g}, reference radius {skill.reference_radius_:.4g}")
    if skill.fit_report_ is not None:  # fit() sets it
        print(skill.fit_report_.summary())
    print(f"wrote {args.out}")
    return 0


def cmd_rollout(args) -> int:
    from meshdmp.dmp import MeshDMP

    skill = MeshDMP.load(args.skill)
    mesh = mesh_from_arg(args.mesh, args.repair)
    traj = skill.rollout(
        mesh,
        start=parse_point(args.start, "start"),
        centre=parse_point(args.centre, "centre"),
        duration=args.duration,
        dt=args.dt,
        period=args.period,
    )
    traj.to_csv(args.out)
    hits = int(traj.hit_boundary.sum())
    print(f"{len(traj)} samples over {traj.t[-1]:.3f} s on {mesh.name}; scale {traj.info['scale']:.3g}; "
          f"{hits} boundary hits; wrote {args.out}")
    if args.plot:
        from .plots import plot_rollout

        plot_rollout(mesh, traj, args.plot, skill=skill)
        print(f"wrote {args.plot}")
    return 0


def local_demo(args) -> int:
    """The library demo: operators and a skill on the built-in paper surface."""
    from meshdmp import surfaces
    from meshdmp.dmp import MeshDMP

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    mesh = surfaces.paper_surface()
    print(f"{mesh}: the paper's §IV-A surface, generated in code")
    p, q = mesh.project([-1.2, -0.8, -0.44]), mesh.project([1.3, 0.9, 0.92])
    poly = mesh.geodesic(p, q)
    L = mesh.log(p, q)
    print(f"geodesic {np.round(p.position, 3)} -> {np.round(q.position, 3)}: {len(poly)} points, length "
          f"{np.linalg.norm(np.diff(poly, axis=0), axis=1).sum():.4f} (chord {np.linalg.norm(q.position - p.position):.4f})")
    print(f"log map Log_p(q) = {np.round(L, 4)}; exp(p, log) lands {np.linalg.norm(mesh.exp(p, L).position - q.position):.1e} from q")
    t, X = surfaces.figure8_demo(mesh)
    skill = MeshDMP(n_basis=20, alpha=22.0).fit(mesh, t, X)
    print(f"figure-8 skill: N=20, alpha=22, period {skill.period_:.1f} s, reproduction RMSE {skill.rmse_:.2e} (paper: 8e-2)")
    traj = skill.rollout(mesh, duration=4 * skill.period_)
    n = len(t)
    drift = np.sqrt(np.mean(np.sum((traj.positions[3 * n: 4 * n] - traj.positions[:n]) ** 2, axis=1)))
    print(f"rollout 4 cycles at 1 kHz: cycle 4 vs cycle 1 RMS {drift:.1e}")
    traj.to_csv(out / "demo_rollout.csv")
    from .plots import plot_rollout

    plot_rollout(mesh, traj, out / "demo_rollout.png", skill=skill, demo=X,
                 title="figure-8 on the paper surface")
    print(f"wrote {out / 'demo_rollout.csv'} and {out / 'demo_rollout.png'}")
    return 0


def cmd_demo(args) -> int:
    if not args.local:
        from .demo import main as service_demo

        return int(service_demo(args) or 0)
    return local_demo(args)


def register(sub: Any) -> None:
    p = sub.add_parser(
        "demo",
        description="Run MeshDMP end to end on the built-in fender (a 0.5 m x 0.3 m doubly curved "
        "part with a crest; the paper's §IV-B): start a planning server on loopback, fit the fender "
        "ellipse (diameter ratio 4 across the crest, 2.5 s period; alpha 10, N 20) through a query, "
        "plan one period (with the iiwa14: check its reach), and stream --duration s of 1 kHz "
        "set-points to the robot-side bridge driving the simulated robot (--robot: the KUKA LBR "
        "iiwa 14 in pybullet pressing ~10 N on the part, or a free 6-DoF impedance mass); record "
        "MCAP files, draw PNG pictures (in --out) and print a summary (stream, bridge, dwell, "
        "tracking). With --local, only the numerics, no zenoh: a geodesic, the log/exp maps and "
        "a figure-8 skill on the paper's §IV-A surface.",
    )
    p.add_argument("--local", action="store_true", help="library demo only (no zenoh)")
    p.add_argument("--out", default="out", help="folder for the files the demo writes (default: out)")
    p.add_argument("--duration", type=float, default=15.0, help="seconds of motion to stream (default 15)")
    p.add_argument("--robot", choices=("iiwa14", "point-mass"), default="iiwa14",
                   help="simulated robot: the KUKA LBR iiwa 14 in pybullet (default) or a free "
                        "6-DoF impedance mass")
    p.set_defaults(func=cmd_demo)

    p = sub.add_parser(
        "fit",
        description="Fit a MeshDMP to a recording of one or several cycles (timestamps need not be uniform). "
        "The period is estimated from the recording unless --period is given; noise is smoothed; a tool hovering "
        "within the mesh's offset tolerance is projected onto the part. Prints what it found (period, cycles, "
        "noise, hover, gaps). The centre defaults to the projection of the samples' mean. Writes a versioned "
        "JSON skill that records how it was fitted.",
    )
    p.add_argument("--mesh", required=True, help="mesh file (STL/OBJ/PLY/OFF/GLB) or built-in name (paper_surface, plane, ...)")
    p.add_argument("--demo", required=True, help="CSV with header t,x,y,z: one or several "
                   "cycles; or 'figure8', the built-in demonstration (--amplitude, --period)")
    p.add_argument("--period", type=float, default=None,
                   help="cycle period in s, if known (default: estimated from the recording); "
                   "with --demo figure8: its period (default 2)")
    p.add_argument("--out", help="skill JSON to write")
    p.add_argument("--centre", metavar="X,Y,Z",
                   help="centre (default: projection of the samples' mean)")
    p.add_argument("--n-basis", type=int, default=20, help="number of basis functions N (default 20)")
    p.add_argument("--alpha", type=float, default=22.0, help="gain alpha (default 22)")
    p.add_argument("--beta", type=float, default=None, help="gain beta (default alpha/4)")
    p.add_argument("--frame", choices=("centre", "velocity"), default="centre", help="forcing frame (default centre)")
    p.add_argument("--repair", action="store_true", help="apply the documented mesh repairs")
    p.add_argument("--connect", metavar="ENDPOINT",
                   help="fit on a planning server instead (zenoh endpoint); --demo may then be 'figure8', "
                   "the server's built-in demonstration")
    p.add_argument("--zenoh-config", metavar="JSON5",
                   help="with --connect: this client's zenoh configuration (credentials, TLS)")
    p.add_argument("--timeout", type=float, default=30.0, help="with --connect: seconds allowed (default 30)")
    p.add_argument("--amplitude", type=float,
                   help="with --demo figure8: its size, m (default: peaking at 0.15 m/s, at most "
                   "15 %% of the mesh diagonal)")
    p.set_defaults(func=cmd_fit)

    p = sub.add_parser(
        "rollout",
        description="Integrate a fitted skill on any mesh. The pattern is scaled by the start's geodesic "
        "distance to the centre relative to the demonstration's.",
    )
    p.add_argument("--skill", required=True, help="skill JSON from `meshdmp fit`")
    p.add_argument("--mesh", required=True, help="mesh file or built-in name")
    p.add_argument("--start", metavar="X,Y,Z", help="start (default: the demonstration's start)")
    p.add_argument("--centre", metavar="X,Y,Z", help="centre (default: the learned centre)")
    p.add_argument("--duration", type=float, default=None, help="seconds (default one period)")
    p.add_argument("--dt", type=float, default=0.001, help="time step in s (default 0.001)")
    p.add_argument("--period", type=float, default=None, help="cycle period in s (default the demonstration's)")
    p.add_argument("--out", required=True, help="trajectory CSV to write (t,x,y,z,...)")
    p.add_argument("--plot", help="PNG to write (3-D path and time series)")
    p.add_argument("--repair", action="store_true", help="apply the documented mesh repairs")
    p.set_defaults(func=cmd_rollout)

