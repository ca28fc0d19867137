"""Errors raised by meshdmp.

One hierarchy, so a caller (or the server) can catch everything that is a
user's mistake with one ``except MeshDMPError``::

    MeshDMPError                      base of everything below
    ├── InvalidMeshError (ValueError) a mesh that MeshDMP cannot work on
    │   ├── NonManifoldError          edge in >2 faces, or pinched vertex
    │   ├── NonOrientableError        no consistent normal field (Moebius strip)
    │   ├── DegenerateMeshError       empty, non-finite, too few faces after cleaning
    │   ├── DisconnectedMeshError     more than one connected component
    │   ├── MeshTooLargeError         over the configured size limit
    │   └── MeshFileError             missing, unknown format, unreadable, no triangles
    ├── OffSurfaceError (ValueError)  a point too far from the surface to be projected
    ├── SkillError (ValueError)       a bad demonstration, skill file or rollout request
    └── ProtocolError (ValueError)    a malformed or unsupported wire message

Each message says what is wrong, how many, where (first offending indices) and
what to do about it.
"""

from __future__ import annotations


class MeshDMPError(Exception):
    """Base class of every error meshdmp raises on purpose."""


class InvalidMeshError(MeshDMPError, ValueError):
    """The mesh violates a requirement of the paper (§II) or a limit."""


class NonManifoldError(InvalidMeshError):
    """An edge is shared by more than two faces, or a vertex is pinched."""


class NonOrientableError(InvalidMeshError):
    """The faces cannot be oriented consistently (e.g. a Moebius strip)."""


class DegenerateMeshError(InvalidMeshError):
    """Empty mesh, non-finite coordinates, or nothing left after cleaning."""


class DisconnectedMeshError(InvalidMeshError):
    """The mesh has more than one connected component."""


class MeshTooLargeError(InvalidMeshError):
    """The mesh exceeds the configured vertex/face limit."""


class MeshFileError(InvalidMeshError):
    """A mesh file that is missing, of an unsupported format, unreadable, or holds no triangles."""


class OffSurfaceError(MeshDMPError, ValueError):
    """A query point lies farther from the surface than the allowed tolerance."""


class SkillError(MeshDMPError, ValueError):
    """A demonstration, skill file or rollout request that cannot be used."""


class ProtocolError(MeshDMPError, ValueError):
    """A wire message that is malformed, too large, or of an unknown version."""


__all__ = [
    "DegenerateMeshError",
    "DisconnectedMeshError",
    "InvalidMeshError",
    "MeshDMPError",
    "MeshFileError",
    "MeshTooLargeError",
    "NonManifoldError",
    "NonOrientableError",
    "OffSurfaceError",
    "ProtocolError",
    "SkillError",
]
