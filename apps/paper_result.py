"""What one of the paper's experiments measured (:class:`ExperimentResult`), and what the
experiments share: where the real meshes are, a timer."""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

__all__ = ["ExperimentResult", "default_shared", "timed"]


@dataclass
class ExperimentResult:
    """What one experiment measured.

    Attributes
    ----------
    name : str
    title : str
    rows : list of dict
        One table row per case (JSON-able values).
    figures : list of Path
        PNG files written.
    notes : list of str
        Remarks printed under the table (choices made, paper figures beside ours).
    seconds : float
        Wall time of the whole experiment.
    skipped : str or None
        Why the experiment (or part of it) did not run, e.g. ``../shared`` absent.
    """

    name: str
    title: str
    rows: list = field(default_factory=list)
    figures: list = field(default_factory=list)
    notes: list = field(default_factory=list)
    seconds: float = 0.0
    skipped: str | None = None

    def table(self) -> str:
        """The rows as a fixed-width text table."""
        if not self.rows:
            return "(no rows)"
        cols: list[str] = []
        for r in self.rows:
            cols += [c for c in r if c not in cols]
        cells = [[_fmt(r.get(c, "")) for c in cols] for r in self.rows]
        w = [max(len(c), *(len(row[i]) for row in cells)) for i, c in enumerate(cols)]
        line = "  ".join(c.ljust(w[i]) for i, c in enumerate(cols))
        sep = "  ".join("-" * w[i] for i in range(len(cols)))
        body = ["  ".join(row[i].ljust(w[i]) for i in range(len(cols))) for row in cells]
        return "\n".join([line, sep, *body])

    def to_dict(self) -> dict:
        return {
            "name": self.name,
            "title": self.title,
            "rows": self.rows,
            "figures": [str(p) for p in self.figures],
            "notes": self.notes,
            "seconds": self.seconds,
            "skipped": self.skipped,
        }


def _fmt(v) -> str:
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        v = float(v)
        if v == 0.0:
            return "0"
        if not np.isfinite(v):
            return str(v)
        return f"{v:.3g}" if 1e-3 <= abs(v) < 1e5 else f"{v:.2e}"
    return str(v)


def default_shared() -> Path:
    """The shared real-mesh folder: ``$MESHDMP_SHARED_MESHES``, else ``../shared/meshes``
    beside the project root (the directory holding this package's ``apps/`` folder)."""
    env = os.environ.get("MESHDMP_SHARED_MESHES")
    if env:
        return Path(env)
    root = Path(__file__).resolve().parents[1]
    return root.parent / "shared" / "meshes"


def timed(fn: Callable, *a, **kw):
    t0 = time.perf_counter()
    out = fn(*a, **kw)
    return out, time.perf_counter() - t0
