"""Reproduce the paper's experiments (§IV-A/B) with numbers and PNG pictures.

Each experiment is a function ``run_<name>(out, *, shared=None, quick=False)``
returning an :class:`ExperimentResult` (table rows, figures written, notes);
:func:`run` runs a selection and ``meshdmp paper`` prints the tables.

==================  ===========================================================
``paper_surface``   §IV-A: the generated surface (28 x 28 grid), a figure-8
                    demonstration, alpha = 22, beta = alpha / 4, N = 20; the
                    reproduction RMSE (paper: 8e-2) and Fig. 1(a)/(b)
``frames``          the forcing frames on a flat plane: ``"centre"`` against the
                    paper's velocity frame ``T(y, z)``, error growth per cycle
                    for alpha = 22, 10, 2 (DESIGN-NOTES §4)
``fig2``            Fig. 2: a figure-8 learned on a plane, run on the two tori
                    and the simplified bunny (``../shared/meshes``) and on the
                    built-in torus, from two starts at different distances
``fender``          §IV-B stand-in: an ellipse (diameter ratio 4, alpha = 10)
                    on the scanned car panel ``noether_raw_mesh.ply``, with a
                    fixed centre (15 s) and a centre shifted at constant speed (65 s)
``iiwa_fender``     §IV-B/C on the paper's robot: the built-in ``fender`` in front
                    of a simulated KUKA LBR iiwa 14 (pybullet, Cartesian impedance,
                    ~10 N press); the ellipse (ratio 4, alpha = 10, beta = alpha / 4,
                    N = 20) 15 s at a fixed centre on the crest and a circle 65 s with
                    the centre moving at constant speed; tracking, contact force and
                    joint-limit margins; Fig. 3(b), 4 and 5(b)
==================  ===========================================================

The experiments live in ``paper_geometry.py`` (``paper_surface``, ``frames``, ``fig2``),
``paper_fender.py`` and ``paper_iiwa.py``; their set-ups and the conventions of the
measurements (cycles, orbit radius and extents, centres at face centroids) are the core's
:mod:`meshdmp.experiment`, shared with the tests; the pictures are :mod:`meshdmp.apps.plots`.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Callable

import numpy as np

from .paper_fender import run_fender
from .paper_geometry import run_fig2, run_frames, run_paper_surface
from .paper_iiwa import run_iiwa_fender
from .paper_result import ExperimentResult

__all__ = ["EXPERIMENTS", "ExperimentResult", "report", "run"]


EXPERIMENTS: dict[str, Callable[..., ExperimentResult]] = {
    "paper_surface": run_paper_surface,
    "frames": run_frames,
    "fig2": run_fig2,
    "fender": run_fender,
    "iiwa_fender": run_iiwa_fender,
}


def run(out, only=None, *, shared=None, quick: bool = False, echo: Callable[[str], None] | None = None
        ) -> list[ExperimentResult]:
    """Run the experiments named in ``only`` (default all), write PNGs and ``results.json`` to ``out``.

    Parameters
    ----------
    out : path
        Folder for the pictures and ``results.json``.
    only : iterable of str, optional
        Names from :data:`EXPERIMENTS`.
    shared : path, optional
        The real-mesh folder (default :func:`default_shared`).
    quick : bool
        dt = 2 ms, shorter fender runs (and iiwa runs of 3 s / 6 s), no 24k-vertex torus.
    echo : callable, optional
        Called with each experiment's printed report as it finishes.
    """
    names = list(EXPERIMENTS) if not only else list(only)
    unknown = [n for n in names if n not in EXPERIMENTS]
    if unknown:
        raise ValueError(f"unknown experiment(s) {', '.join(unknown)}; choose from {', '.join(EXPERIMENTS)}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    results = []
    for name in names:
        r = EXPERIMENTS[name](out, shared=shared, quick=quick)
        results.append(r)
        if echo is not None:
            echo(report(r))
    (out / "results.json").write_text(json.dumps([r.to_dict() for r in results], indent=1, default=_json_default))
    return results


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


def report(r: ExperimentResult) -> str:
    """The printed form of one experiment: title, table, notes, figures, time."""
    lines = [f"== {r.name}: {r.title}", r.table()]
    if r.skipped:
        lines.append(f"SKIPPED: {r.skipped}")
    lines += [f"note: {n}" for n in r.notes]
    lines += [f"figure: {p}" for p in r.figures]
    lines.append(f"({r.seconds:.1f} s)")
    return "\n".join(lines) + "\n"
