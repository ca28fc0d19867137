"""MeshDMP: rhythmic Dynamic Movement Primitives on triangle meshes.

The numerics of the project (no network I/O): meshes as discrete manifolds with
their logarithmic/exponential maps and parallel transport, the geodesic-structure
cache, and the MeshDMP skill itself.
"""

from .errors import (
    DegenerateMeshError,
    DisconnectedMeshError,
    InvalidMeshError,
    MeshDMPError,
    MeshTooLargeError,
    NonManifoldError,
    NonOrientableError,
    GeodesicError,
    OffSurfaceError,
    ProtocolError,
    SkillError,
)
from .geodesic import CacheStats, GeodesicCache, GeodesicStructure, build_structure
from .mesh import Mesh, SurfacePoint
from . import surfaces


def load_mesh(path, *, repair: bool = False, **kwargs) -> Mesh:
    """Load a mesh file (STL, OBJ, PLY, OFF, GLB) as a validated :class:`Mesh`."""
    from .io import load_mesh as _load

    return _load(path, repair=repair, **kwargs)


def __getattr__(name):
    # the skill classes import lazily so that `import meshdmp` stays light
    if name in ("MeshDMP", "Trajectory"):
        from . import dmp

        return getattr(dmp, name)
    raise AttributeError(f"module 'meshdmp' has no attribute {name!r}")


__all__ = sorted(
    [
        "CacheStats",
        "DegenerateMeshError",
        "DisconnectedMeshError",
        "GeodesicCache",
        "GeodesicStructure",
        "InvalidMeshError",
        "Mesh",
        "MeshDMP",
        "MeshDMPError",
        "MeshTooLargeError",
        "NonManifoldError",
        "NonOrientableError",
        "GeodesicError",
        "OffSurfaceError",
        "ProtocolError",
        "SkillError",
        "SurfacePoint",
        "Trajectory",
        "build_structure",
        "load_mesh",
        "surfaces",
    ]
)
