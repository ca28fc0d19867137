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
    │   ├── MeshFileError             missing, unknown format, unreadable, no triangles
    │   └── UnitsError                an unknown length unit (``units="mmm"``)
    ├── OffSurfaceError (ValueError)  a point too far from the surface to be projected
    ├── GeodesicError                 no exact geodesic where one was expected (a defect, never silent)
    ├── SkillError (ValueError)       a bad demonstration, skill file or rollout request
    ├── ProtocolError (ValueError)    a malformed or unsupported wire message
    │   ├── UnsupportedVersionError   a message of a protocol version this side does not speak
    │   └── MessageTooLargeError      over a documented size limit
    ├── NotFoundError (LookupError)   unknown skill, mesh or stream named in a request
    ├── ToolClearanceError (ValueError) a plan whose tool body gouges or hits the mesh
    ├── LimitExceededError (ValueError) a plan over the robot's speed/acceleration limits
    ├── RecordingError (OSError)      an MCAP recording that cannot be written or read
    ├── ConfigError (ValueError)      a server configuration file or flag that cannot be used
    │   └── CellError                 a robot cell file that cannot be used (names file and key)
    ├── UnreachableError (ValueError) a plan the arm of a cell cannot execute (reach, joint
    │                                 position or speed limits; ``report`` says where)
    ├── CollisionError (ValueError)   a plan along which a link of the arm hits the part
    ├── StoreUnavailableError         the skill store (database) cannot be reached now: retry
    └── ServiceError                  talking to the planning service failed (client side)
        ├── NoServerError             no reply at all: no server, or access control refused
        ├── RequestRefusedError       the server answered with a structured error
        │   └── BadRequestError       ... because the request itself is malformed
        └── ServiceTimeoutError       a server started answering but did not finish in time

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


class UnitsError(InvalidMeshError):
    """An unknown length unit for a mesh file."""


class OffSurfaceError(MeshDMPError, ValueError):
    """A query point lies farther from the surface than the allowed tolerance."""


class GeodesicError(MeshDMPError):
    """A geodesic structure could not answer a query it covers (reported, never a silent guess)."""


class SkillError(MeshDMPError, ValueError):
    """A demonstration, skill file or rollout request that cannot be used."""


class ProtocolError(MeshDMPError, ValueError):
    """A wire message that is malformed, too large, or of an unknown version."""


class UnsupportedVersionError(ProtocolError):
    """A message whose ``"version"`` this side does not speak."""


class MessageTooLargeError(ProtocolError):
    """A message (or an array in it) over a documented size limit."""


class NotFoundError(MeshDMPError, LookupError):
    """A request names a skill, mesh or stream that does not exist."""


class ToolClearanceError(MeshDMPError, ValueError):
    """A plan was refused because the tool body gouges or collides (``report`` says where)."""

    def __init__(self, message: str, report=None):
        super().__init__(message)
        self.report = report


class LimitExceededError(MeshDMPError, ValueError):
    """A plan was refused because it exceeds motion limits (``violations`` says which, where;
    ``peaks`` are the plan's :class:`~meshdmp.limits.MotionPeaks`, ``limits`` the limits)."""

    def __init__(self, message: str, violations=(), peaks=None, limits=None):
        super().__init__(message)
        self.violations = list(violations)
        self.peaks = peaks
        self.limits = limits


class RecordingError(MeshDMPError, OSError):
    """A recording that cannot be written or read (path busy, not an MCAP file, ...)."""


class ConfigError(MeshDMPError, ValueError):
    """A server configuration file or command-line flag that cannot be used."""


class CellError(ConfigError):
    """A robot cell file (TOML) that cannot be used; the message names the file and the key."""


class UnreachableError(MeshDMPError, ValueError):
    """A plan the arm of a robot cell cannot execute: out of reach, a joint at its position
    limit (inside the cell's margin) or over its speed limit.  ``report`` is the JSON-able
    pre-flight report (:meth:`meshdmp.preflight.CellReport.to_dict`) with the failing
    ``sample``, its ``t``, the ``joint`` and the ``margin``."""

    def __init__(self, message: str, report: dict | None = None):
        super().__init__(message)
        self.report = dict(report or {})


class CollisionError(MeshDMPError, ValueError):
    """A plan along which a link of the arm (or its approach from home) comes closer to the
    part than the cell's clearance; ``report`` as for :class:`UnreachableError`, naming the
    ``link``."""

    def __init__(self, message: str, report: dict | None = None):
        super().__init__(message)
        self.report = dict(report or {})


class StoreUnavailableError(MeshDMPError):
    """The skill store (a PostgreSQL server, say) cannot be reached now; the request may
    succeed when retried after ``retry_after_s`` seconds (wire code ``unavailable``)."""

    def __init__(self, message: str, retry_after_s: float = 1.0):
        super().__init__(message)
        self.retry_after_s = float(retry_after_s)


class ServiceError(MeshDMPError):
    """Talking to the MeshDMP planning service failed (raised by ``meshdmp.client``)."""


class NoServerError(ServiceError):
    """No reply at all: no server serves the key, or access control refused the query.

    Zenoh gives the same empty answer in both cases, so the message names both."""


class RequestRefusedError(ServiceError):
    """The server answered with a structured error (``code``, ``message``; ``details``: the
    whole ``error`` object, e.g. the ``clearance`` summary of a ``gouging`` refusal)."""

    def __init__(self, message: str, code: str = "refused", server_message: str = "",
                 details: dict | None = None):
        super().__init__(message)
        self.code = code
        self.server_message = server_message
        self.details = dict(details or {})


class BadRequestError(RequestRefusedError):
    """The server refused the request as malformed (``bad_request``, ``unsupported_version``,
    ``too_large``): fix the request, retrying will not help."""


class ServiceTimeoutError(ServiceError):
    """A query timed out before its reply was complete."""


__all__ = [
    "BadRequestError",
    "CellError",
    "CollisionError",
    "ConfigError",
    "DegenerateMeshError",
    "DisconnectedMeshError",
    "InvalidMeshError",
    "LimitExceededError",
    "MeshDMPError",
    "MeshFileError",
    "MeshTooLargeError",
    "MessageTooLargeError",
    "NoServerError",
    "NonManifoldError",
    "NonOrientableError",
    "NotFoundError",
    "OffSurfaceError",
    "ProtocolError",
    "RecordingError",
    "RequestRefusedError",
    "ServiceError",
    "StoreUnavailableError",
    "ServiceTimeoutError",
    "SkillError",
    "ToolClearanceError",
    "UnitsError",
    "UnreachableError",
    "UnsupportedVersionError",
]
