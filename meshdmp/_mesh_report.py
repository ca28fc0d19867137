"""What cleaning says: :class:`MeshReport` (what :func:`~meshdmp._cleaning.clean_mesh` did to
a mesh and what it saw) and the helpers that write the lists and counts of its messages.

Used by every module of the cleaning (:mod:`meshdmp._cleaning` and the steps it runs from
:mod:`._weld`, :mod:`._manifold`, :mod:`._winding`, :mod:`._hole_filling`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["CREASE_NOTE", "N_LISTED", "MeshReport", "counted", "listed"]

#: how many offending indices an error message lists
N_LISTED = 5

CREASE_NOTE = (
    "adjacent faces whose normals have dot <= 0 violate eq. (1) of the paper; they are "
    "kept: log/exp maps and transport unfold across them, but the normal (tool z axis, "
    "tangent plane of the forcing) turns by 90 degrees or more there"
)


def listed(idx, k: int = N_LISTED) -> str:
    """``[3, 7, 9, ...]``: the first ``k`` entries of ``idx``."""
    idx = np.asarray(idx).tolist()
    more = ", ..." if len(idx) > k else ""
    return "[" + ", ".join(str(i) for i in idx[:k]) + more + "]"


def counted(k: int, one: str, many: str) -> str:
    """``"1 hole"``, ``"3 holes"``."""
    return f"{k} {one if k == 1 else many}"


@dataclass(frozen=True, eq=False)
class MeshReport:
    """What :func:`clean_mesh` did to a mesh and what it saw.

    Attributes
    ----------
    repairs : tuple of str
        One human-readable line per change made, in order
        (``"welded 26100 -> 4350 vertices ..."``). Empty for a clean mesh.
    n_boundary_loops : int
        Number of closed boundary curves (holes and outer rims) of the result.
    n_components : int
        Connected components seen before ``repair=True`` kept the largest one
        (the result always has one).
    creases : array of int64, shape (k, 2)
        Pairs of adjacent faces (indices into the *returned* faces) whose unit
        normals have ``dot <= 0``: violations of the paper's eq. (1). Read-only.
    source : str
        Where the arrays came from (a file name or ``"<arrays>"``).
    n_vertices_in, n_faces_in : int
        Sizes as given.
    n_vertices, n_faces : int
        Sizes of the result.
    n_boundary_edges : int
        Edges of the result with one face.
    n_flipped : int
        Faces whose winding differs from the input.
    euler_characteristic : int
        ``V - E + F`` of the result (2 for a sphere, 0 for a torus, 1 for a disc).
    bbox_diagonal : float
        Length of the bounding-box diagonal (mesh units).
    weld_tolerance : float
        Absolute welding distance used (mesh units).
    steps : tuple of (str, str)
        ``repairs`` with the pipeline step that made each change (a name of
        :data:`CLEANING_STEPS`): ``("weld", "welded 26100 -> 4350 vertices ...")``.
    """

    repairs: tuple[str, ...]
    n_boundary_loops: int
    n_components: int
    creases: np.ndarray
    source: str
    n_vertices_in: int
    n_faces_in: int
    n_vertices: int
    n_faces: int
    n_boundary_edges: int
    n_flipped: int
    euler_characteristic: int
    bbox_diagonal: float
    weld_tolerance: float
    steps: tuple[tuple[str, str], ...] = ()

    @property
    def closed(self) -> bool:
        """True when every edge has two faces (no boundary)."""
        return self.n_boundary_edges == 0

    @property
    def n_creases(self) -> int:
        """Number of adjacent face pairs violating eq. (1)."""
        return int(len(self.creases))

    def to_dict(self) -> dict:
        """JSON-able summary; creases as a count and the first pairs."""
        return {
            "source": self.source,
            "n_vertices_in": int(self.n_vertices_in),
            "n_faces_in": int(self.n_faces_in),
            "n_vertices": int(self.n_vertices),
            "n_faces": int(self.n_faces),
            "repairs": list(self.repairs),
            "n_components": int(self.n_components),
            "n_boundary_loops": int(self.n_boundary_loops),
            "n_boundary_edges": int(self.n_boundary_edges),
            "closed": bool(self.closed),
            "euler_characteristic": int(self.euler_characteristic),
            "n_flipped": int(self.n_flipped),
            "n_creases": self.n_creases,
            "creases_first": self.creases[:N_LISTED].tolist(),
            "bbox_diagonal": float(self.bbox_diagonal),
            "weld_tolerance": float(self.weld_tolerance),
            "steps": [list(s) for s in self.steps],
        }

    def summary(self) -> str:
        """A few lines for a person: sizes, topology, repairs, creases."""
        shape = "closed" if self.closed else f"open, {self.n_boundary_loops} boundary loop(s)"
        lines = [
            f"{self.source}: {self.n_vertices_in} -> {self.n_vertices} vertices, "
            f"{self.n_faces_in} -> {self.n_faces} faces; {shape}, "
            f"Euler characteristic {self.euler_characteristic}"
        ]
        if self.repairs:
            lines.append("repairs:")
            lines.extend(f"  - {r}" for r in self.repairs)
        else:
            lines.append("repairs: none needed")
        if self.n_creases:
            first = ", ".join(f"({a}, {b})" for a, b in self.creases[:N_LISTED].tolist())
            more = ", ..." if self.n_creases > N_LISTED else ""
            lines.append(
                f"creases: {self.n_creases} face pair(s) with normals 90 degrees or more "
                f"apart (faces {first}{more}); {CREASE_NOTE}"
            )
        else:
            lines.append("creases: none (eq. (1) of the paper holds)")
        return "\n".join(lines)
