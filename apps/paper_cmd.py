"""The ``meshdmp paper`` command: reproduce the paper's experiments (see :mod:`meshdmp.apps.paper`)."""

from __future__ import annotations

import argparse
from typing import Any


def cmd_paper(args: argparse.Namespace) -> int:
    from . import paper
    from meshdmp.errors import SkillError

    try:
        results = paper.run(args.out, args.only, shared=args.shared, quick=args.quick,
                            echo=lambda text: print(text, flush=True))
    except ValueError as exc:  # an unknown experiment name
        raise SkillError(str(exc)) from None
    print(f"wrote {args.out}/results.json and {sum(len(r.figures) for r in results)} PNG files")
    return 0


def register(sub: Any) -> None:
    from_names = "paper_surface, frames, fig2, fender, iiwa_fender"
    p = sub.add_parser(
        "paper",
        description="Run the paper's experiments and print a table of numbers for each: §IV-A (the generated "
        "surface, Fig. 1), the forcing frames' stability, Fig. 2 (a plane-learned figure-8 on tori and the "
        "bunny), the fender stand-in (ellipse on a scanned car panel, fixed and moving centre) and the fender "
        "experiments on a simulated KUKA LBR iiwa 14 (iiwa_fender: tracking, contact force, joint limits). "
        "Real meshes "
        "are read from ../shared/meshes (or --shared); cases whose mesh is absent are skipped and said so.",
    )
    p.add_argument("--out", default="out/paper", help="folder for PNGs and results.json (default out/paper)")
    p.add_argument("--only", nargs="+", metavar="NAME", help=f"run only these experiments ({from_names})")
    p.add_argument("--shared", default=None, help="folder of the shared meshes (default ../shared/meshes)")
    p.add_argument("--quick", action="store_true",
                   help="dt = 2 ms, fender runs of 6 s / 20 s instead of 15 s / 65 s (iiwa: 3 s / 6 s), "
                        "no 24k-vertex torus")
    p.set_defaults(func=cmd_paper)
