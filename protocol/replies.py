"""Replies of the MeshDMP service: the envelope, the error codes and their builders.

Every reply is a JSON object with ``"version": 1`` and ``"ok"``:

* success: ``{"version": 1, "ok": true, "server": "...", ...result fields...}``
* error:   ``{"version": 1, "ok": false, "server": "...", "error": {"code": "...", "message": "..."}}``

A server builds them (:func:`ok_reply`, :func:`error_reply_for` maps an exception to its code
and details); a client decodes them (:func:`decode_reply`, which ignores unknown fields: later
servers may add fields within version 1). The error codes are listed in ``protocol/README.md``.
"""

from __future__ import annotations

from typing import Any

import msgspec

from meshdmp.errors import (
    CollisionError,
    LimitExceededError,
    MeshDMPError,
    MessageTooLargeError,
    NotFoundError,
    ProtocolError,
    StoreUnavailableError,
    ToolClearanceError,
    UnreachableError,
    UnsupportedVersionError,
)

from . import codec

__all__ = [
    "BAD_REQUEST", "BUSY", "CLIENT_FAULT_CODES", "COLLISION", "ERROR_CODES", "ErrorDetail",
    "GOUGING", "INTERNAL", "INVALID", "LIMITS", "NOT_FOUND", "ReplyEnvelope", "TOO_LARGE",
    "UNAVAILABLE", "UNREACHABLE", "UNSUPPORTED_VERSION", "decode_reply", "error_code",
    "error_reply", "error_reply_for", "limits_details", "ok_reply",
]

PROTOCOL_VERSION = codec.PROTOCOL_VERSION

#: the request is malformed: fix it, retrying will not help
BAD_REQUEST = "bad_request"
UNSUPPORTED_VERSION = "unsupported_version"
TOO_LARGE = "too_large"
#: a skill, mesh or stream named in the request does not exist
NOT_FOUND = "not_found"
#: well-formed, but cannot be done (point off the surface, bad demonstration, ...)
INVALID = "invalid"
#: the server is overloaded or shutting down: retry later
BUSY = "busy"
#: a resource the request needs (the skill store's database) cannot be reached now: retry
#: after ``error.retry_after_s`` seconds
UNAVAILABLE = "unavailable"
#: a server bug; the server stays up
INTERNAL = "internal"
#: the plan's tool body gouges or hits the mesh (the error carries a ``clearance`` summary)
GOUGING = "gouging"
#: the plan exceeds the motion limits (the error carries ``limits``: violations, peaks, limits)
LIMITS = "limits"
#: the robot named in the request cannot execute the plan: out of reach, a joint at its
#: position limit (inside the cell's margin) or over its speed limit (the error carries
#: ``cell``: the pre-flight report with ``refused``: what, sample, t, joint, margin)
UNREACHABLE = "unreachable"
#: a link of the robot named in the request would hit the part (``cell`` as above, naming
#: the link and its clearance)
COLLISION = "collision"
ERROR_CODES = (BAD_REQUEST, UNSUPPORTED_VERSION, TOO_LARGE, NOT_FOUND, INVALID, BUSY, INTERNAL,
               GOUGING, LIMITS, UNAVAILABLE, UNREACHABLE, COLLISION)
#: codes meaning "your request is wrong" (the client raises BadRequestError)
CLIENT_FAULT_CODES = (BAD_REQUEST, UNSUPPORTED_VERSION, TOO_LARGE)


#: the error code of an exception: the first class it is an instance of (subclasses before
#: their bases: MessageTooLargeError is a ProtocolError); any other MeshDMPError is
#: ``invalid``, anything else ``internal``
_CODE_OF_ERROR: tuple[tuple[type[BaseException], str], ...] = (
    (UnsupportedVersionError, UNSUPPORTED_VERSION),
    (MessageTooLargeError, TOO_LARGE),
    (ProtocolError, BAD_REQUEST),
    (NotFoundError, NOT_FOUND),
    (ToolClearanceError, GOUGING),
    (LimitExceededError, LIMITS),
    (UnreachableError, UNREACHABLE),
    (CollisionError, COLLISION),
    (StoreUnavailableError, UNAVAILABLE),
    (MeshDMPError, INVALID),
)


def error_code(exc: BaseException) -> str:
    """The wire error code for an exception raised while handling a request."""
    for cls, code in _CODE_OF_ERROR:
        if isinstance(exc, cls):
            return code
    return INTERNAL


def ok_reply(server: str, **fields: Any) -> dict[str, Any]:
    """A success reply object."""
    return {"version": PROTOCOL_VERSION, "ok": True, "server": server, **fields}


def error_reply(server: str, code: str, message: str) -> dict[str, Any]:
    """A structured error reply object."""
    if code not in ERROR_CODES:  # pragma: no cover - programming error
        raise AssertionError(f"unknown error code {code!r}")
    return {"version": PROTOCOL_VERSION, "ok": False, "server": server,
            "error": {"code": code, "message": message}}


def error_reply_for(server: str, exc: BaseException) -> dict[str, Any]:
    """A structured error reply describing ``exc`` (internal errors say what failed)."""
    code = error_code(exc)
    message = str(exc) if code != INTERNAL else (
        f"internal server error ({type(exc).__name__}: {exc}); the server is still up, "
        "please report this")
    if isinstance(exc, NotFoundError) and exc.args:
        message = str(exc.args[0])  # KeyError-style repr quotes otherwise
    reply = error_reply(server, code, message)
    report = getattr(exc, "report", None)
    if code == GOUGING and report is not None:
        reply["error"]["clearance"] = report.to_dict()
    if code == LIMITS and isinstance(exc, LimitExceededError):
        reply["error"]["limits"] = limits_details(exc)
    if code in (UNREACHABLE, COLLISION) and isinstance(exc, (UnreachableError, CollisionError)):
        reply["error"]["cell"] = exc.report
    if code == UNAVAILABLE and isinstance(exc, StoreUnavailableError):
        reply["error"]["retry_after_s"] = exc.retry_after_s
    return reply


def limits_details(exc: LimitExceededError) -> dict[str, Any]:
    """``error.limits`` of a ``limits`` refusal: every exceeded limit with its peak sample,
    the plan's peaks and the limits it was checked against."""
    return {"violations": [v.to_dict() for v in exc.violations],
            "peaks": None if exc.peaks is None else exc.peaks.to_dict(),
            "limits": None if exc.limits is None else exc.limits.to_dict()}


class ErrorDetail(msgspec.Struct, frozen=True):
    """``error`` of an error reply (more fields, e.g. ``clearance``, may follow)."""

    code: str
    message: str


class ReplyEnvelope(msgspec.Struct, frozen=True):
    """What every reply carries besides ``version``; unknown fields are ignored (later
    servers may add fields within version 1)."""

    ok: bool
    server: str = ""
    error: ErrorDetail | None = None


#: decodes any JSON value (the envelope is checked by converting the result)
_ANY_JSON: msgspec.json.Decoder[Any] = msgspec.json.Decoder()


def decode_reply(payload: codec.Payload) -> dict[str, Any]:
    """Decode a reply and check its envelope (``version``, ``ok``, ``error``).

    Raises
    ------
    ProtocolError
        The reply is not a version-1 reply object (a server of another version, or garbage).
    """
    obj: dict[str, Any] = codec.decode(payload, _ANY_JSON, what="reply",
                                       max_bytes=codec.MAX_JSON_BYTES)
    env = codec.convert(obj, ReplyEnvelope, what="reply")
    if not env.ok and env.error is None:
        raise ProtocolError("reply: an error reply carries `error` {\"code\", \"message\"} "
                            "- at `$`")
    return obj
