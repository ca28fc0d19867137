"""Tool clearance along a plan (python-fcl), and a fast point-to-surface distance.

The tool is a cylinder along the tool axis (z into the surface, as the
orientation set-points of :mod:`meshdmp.orientation`), its end face at the
set-point: the polishing pad touches the surface there.  Along a plan, at each
checked sample:

* **gouging**: the *tip* part of the body (the first ``tip_length`` behind the
  end face) intersects the mesh.  On a flat or convex patch a flat pad only
  touches; on a concave patch tighter than the pad, or with the pad tilted against
  the surface, its rim digs in.  The reported depth is how far the tool would
  have to retract along its axis to clear the mesh (bisection on fcl collision
  queries), i.e. the interference at the contact;
* **collision**: the rest of the body (the *shaft*) intersects the mesh, e.g. a
  wall of the workpiece next to the path.

``tolerance`` is the interference accepted as contact (the end face is placed
that far above the set-point for the queries).  :func:`check_plan` returns a
:class:`ClearanceReport` and raises :class:`~meshdmp.errors.ToolClearanceError`
when the plan gouges or collides, unless the caller allows it.

:class:`SurfaceDistance` is the exact unsigned distance from points to the mesh within a
radius, by the faces' bounding-box tree (:mod:`meshdmp._bvh`, the package's one
closest-point routine): a few microseconds per point, for checking every 1 kHz set-point.
python-fcl serves the tool body only.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import _bvh
from .errors import ToolClearanceError
from .rotations import quat_to_matrix_many

__all__ = [
    "ClearanceReport",
    "SurfaceDistance",
    "ToolBody",
    "check_plan",
]


# --------------------------------------------------------------------------------------
# point-to-surface distance


class SurfaceDistance:
    """Exact unsigned distance from points to a triangle mesh, for a bounded radius.

    A thin wrapper over the faces' bounding-box tree (:mod:`meshdmp._bvh`, the one
    closest-point routine of the package, also behind :meth:`meshdmp.Mesh.project`),
    built once here.

    Parameters
    ----------
    vertices : array, shape (n, 3)
    faces : array, shape (m, 3)
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray) -> None:
        self.V = np.ascontiguousarray(vertices, dtype=np.float64)
        self.F = np.ascontiguousarray(faces, dtype=np.int64)
        #: the tree: (nodes, tris, order), see :func:`meshdmp._bvh.pack`
        self.tree: tuple[np.ndarray, np.ndarray, np.ndarray] = _bvh.pack(self.V, self.F, *_bvh.build(self.V, self.F))
        self.distance(self.V[0], 0.0)  # load the compiled query now, not in the first check

    def distance(self, x, within: float) -> float:
        """Distance from ``x`` (3,) to the surface if it is at most ``within``, else ``inf``."""
        x = np.asarray(x, dtype=np.float64)
        return float(_bvh.distance_within(*self.tree, x, float(within)))


# --------------------------------------------------------------------------------------
# tool clearance


@dataclass(frozen=True)
class ToolBody:
    """A cylindrical tool along the tool axis.

    Attributes
    ----------
    radius : float
        Pad / tool radius (m).
    length : float
        From the end face (at the set-point) back along the axis (m).
    tip_length : float
        The part next to the end face whose interference counts as gouging (m);
        the rest is the shaft (collisions).
    tolerance : float
        Interference accepted as contact (m).
    """

    radius: float = 0.02
    length: float = 0.15
    tip_length: float = 0.01
    tolerance: float = 2e-4

    def __post_init__(self) -> None:
        if not (self.radius > 0 and self.length > 0 and 0 < self.tip_length <= self.length
                and self.tolerance >= 0):
            raise ValueError(f"tool body needs radius > 0, length > 0, 0 < tip_length <= length "
                             f"and tolerance >= 0, got {self}")


@dataclass
class ClearanceReport:
    """Per-sample outcome of :func:`check_plan`.

    Attributes
    ----------
    indices : array, shape (k,)
        Samples checked (indices into the plan).
    gouge_depth : array, shape (k,)
        Interference of the tip with the mesh (m); 0 where it only touches.
    collides : array, shape (k,) bool
        The shaft intersects the mesh.
    tool : ToolBody
    """

    indices: np.ndarray
    gouge_depth: np.ndarray
    collides: np.ndarray
    tool: ToolBody
    n_samples: int = 0
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def gouging(self) -> np.ndarray:
        """Indices (into the plan) of gouging samples."""
        return self.indices[self.gouge_depth > 0]

    @property
    def collisions(self) -> np.ndarray:
        """Indices (into the plan) of samples whose shaft collides."""
        return self.indices[self.collides]

    @property
    def ok(self) -> bool:
        """No gouging and no collision."""
        return not (self.gouging.size or self.collisions.size)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able summary (counts, worst depth, first offending samples)."""
        g = self.gouge_depth
        return {"n_samples": self.n_samples, "n_checked": int(len(self.indices)),
                "tool": {"radius": self.tool.radius, "length": self.tool.length,
                         "tip_length": self.tool.tip_length, "tolerance": self.tool.tolerance},
                "n_gouging": int(self.gouging.size), "max_gouge_depth": float(g.max()) if g.size else 0.0,
                "first_gouging": self.gouging[:10].tolist(),
                "n_collisions": int(self.collisions.size),
                "first_collisions": self.collisions[:10].tolist(), "ok": self.ok}


def _fcl_mesh(mesh):
    import fcl

    V = np.ascontiguousarray(mesh.vertices, dtype=np.float64)
    F = np.ascontiguousarray(mesh.faces, dtype=np.int64)
    m = fcl.BVHModel()
    m.beginModel(len(V), len(F))
    m.addSubModel(V, F)
    m.endModel()
    return fcl.CollisionObject(m, fcl.Transform())


def _frames(normals, orientations) -> np.ndarray:
    """Rotation matrices whose z axis is the tool axis (into the surface)."""
    if orientations is not None:
        return quat_to_matrix_many(np.asarray(orientations, dtype=np.float64))
    z = -np.asarray(normals, dtype=np.float64)
    z /= np.linalg.norm(z, axis=1, keepdims=True)
    e = np.eye(3)[np.argmin(np.abs(z), axis=1)]
    x = e - np.einsum("ij,ij->i", e, z)[:, None] * z
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    return np.stack([x, np.cross(z, x), z], axis=2)


class _Tool:
    def __init__(self, tool: ToolBody):
        import fcl

        self.fcl = fcl
        self.tool = tool
        self.tip = fcl.CollisionObject(fcl.Cylinder(tool.radius, tool.tip_length), fcl.Transform())
        shaft_len = tool.length - tool.tip_length
        self.shaft = None if shaft_len <= 0 else \
            fcl.CollisionObject(fcl.Cylinder(tool.radius, shaft_len), fcl.Transform())
        self.req = fcl.CollisionRequest()

    def _hits(self, obj, mesh_obj, R, centre) -> bool:
        obj.setTransform(self.fcl.Transform(R, centre))
        return self.fcl.collide(obj, mesh_obj, self.req, self.fcl.CollisionResult()) > 0

    def check(self, mesh_obj, p, R, depth_resolution: float) -> tuple[float, bool]:
        t = self.tool
        z = R[:, 2]
        face = p - z * t.tolerance  # end face centre, backed off by the tolerance
        gouge = 0.0
        if self._hits(self.tip, mesh_obj, R, face - z * (t.tip_length / 2)):
            lo, hi = 0.0, t.tip_length  # retraction that clears it: bisection
            while self._hits(self.tip, mesh_obj, R, face - z * (hi + t.tip_length / 2)):
                lo, hi = hi, 2 * hi
                if hi > 10 * t.length:
                    break
            while hi - lo > depth_resolution:
                mid = 0.5 * (lo + hi)
                if self._hits(self.tip, mesh_obj, R, face - z * (mid + t.tip_length / 2)):
                    lo = mid
                else:
                    hi = mid
            gouge = hi + t.tolerance
        collides = False
        if self.shaft is not None:
            shaft_len = t.length - t.tip_length
            collides = self._hits(self.shaft, mesh_obj, R,
                                  face - z * (t.tip_length + shaft_len / 2))
        return gouge, collides


def check_plan(mesh, plan=None, *, positions=None, normals=None, orientations=None,
               tool: ToolBody | None = None, every: int = 1, allow_gouging: bool = False,
               allow_collisions: bool = False, depth_resolution: float = 1e-5) -> ClearanceReport:
    """Check a tool body against the mesh along a plan.

    Parameters
    ----------
    mesh : Mesh
        Anything with ``vertices`` (n, 3) and ``faces`` (m, 3).
    plan : Trajectory, optional
        Uses ``plan.positions`` and ``plan.normals`` (tool axis = -normal) and, if
        present, ``plan.orientations`` (the filtered set-point orientation).
    positions, normals : array, shape (n, 3), optional
        Instead of ``plan``.
    orientations : array, shape (n, 4), optional
        Tool orientations (x y z w); their z axis is the tool axis.
    tool : ToolBody, optional
    every : int
        Check every n-th sample (and the last).
    allow_gouging, allow_collisions : bool
        Return the report instead of raising.
    depth_resolution : float
        Resolution of the gouge depth (m).

    Returns
    -------
    ClearanceReport

    Raises
    ------
    ToolClearanceError
        The plan gouges (or collides) and that is not allowed; the message names the
        first samples and the worst depth.
    """
    tool = tool or ToolBody()
    if plan is not None:
        positions = plan.positions if positions is None else positions
        normals = plan.normals if normals is None else normals
        if orientations is None:
            orientations = getattr(plan, "orientations", None)
    if positions is None or (normals is None and orientations is None):
        raise ValueError("check_plan needs a plan, or positions with normals or orientations")
    P = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    R = _frames(normals, orientations)
    if len(R) != len(P):
        raise ValueError(f"{len(P)} positions but {len(R)} normals/orientations")
    if every < 1:
        raise ValueError(f"every must be >= 1, got {every}")
    idx = np.arange(0, len(P), every)
    if len(P) and idx[-1] != len(P) - 1:
        idx = np.append(idx, len(P) - 1)
    mesh_obj = _fcl_mesh(mesh)
    checker = _Tool(tool)
    depth = np.zeros(len(idx))
    coll = np.zeros(len(idx), dtype=bool)
    for j, i in enumerate(idx):
        depth[j], coll[j] = checker.check(mesh_obj, P[i], np.ascontiguousarray(R[i]),
                                          depth_resolution)
    report = ClearanceReport(idx, depth, coll, tool, n_samples=len(P))
    problems = []
    if report.gouging.size and not allow_gouging:
        problems.append(f"gouges the surface at {report.gouging.size} of {len(idx)} checked samples "
                        f"(first {report.gouging[:5].tolist()}; up to {depth.max() * 1e3:.2f} mm deep)")
    if report.collisions.size and not allow_collisions:
        problems.append(f"the tool shaft hits the mesh at {report.collisions.size} samples "
                        f"(first {report.collisions[:5].tolist()})")
    if problems:
        raise ToolClearanceError(
            f"plan refused: a {tool.radius * 1e3:.1f} mm radius tool " + "; ".join(problems)
            + ": use a smaller tool, move the path away from concave regions and walls, or pass "
              "allow_gouging=True / allow_collisions=True to accept it", report=report)
    return report
