"""MeshDMP: rhythmic Dynamic Movement Primitives on triangle meshes.

The numerics of the project (no network I/O): meshes as discrete manifolds with
their logarithmic/exponential maps and parallel transport, the geodesic-structure
cache, and the MeshDMP skill itself.
"""

from . import surfaces
from .dmp import MeshDMP, Trajectory
from .errors import (
    DegenerateMeshError,
    DisconnectedMeshError,
    GeodesicError,
    InvalidMeshError,
    MeshDMPError,
    MeshTooLargeError,
    NonManifoldError,
    NonOrientableError,
    OffSurfaceError,
    ProtocolError,
    SkillError,
)
from .geodesic import CacheStats, GeodesicCache, GeodesicStructure, build_structure
from .io import load_mesh
from .mesh import Mesh
from .surface_point import SurfacePoint

__all__ = [
    "CacheStats",
    "DegenerateMeshError",
    "DisconnectedMeshError",
    "GeodesicCache",
    "GeodesicError",
    "GeodesicStructure",
    "InvalidMeshError",
    "Mesh",
    "MeshDMP",
    "MeshDMPError",
    "MeshTooLargeError",
    "NonManifoldError",
    "NonOrientableError",
    "OffSurfaceError",
    "ProtocolError",
    "SkillError",
    "SurfacePoint",
    "Trajectory",
    "build_structure",
    "load_mesh",
    "surfaces",
]
