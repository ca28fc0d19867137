"""Requests and replies of the MeshDMP service (JSON, ``application/json``).

Every request is a JSON object with ``"version": 1`` sent as the query payload;
every reply is a JSON object with ``"version": 1`` and ``"ok"``:

* success: ``{"version": 1, "ok": true, "server": "...", ...result fields...}``
* error:   ``{"version": 1, "ok": false, "server": "...", "error": {"code": "...", "message": "..."}}``

Request decoders are strict (unknown fields are refused, so ``"duraton"`` is caught);
reply decoders ignore unknown fields. Units are SI (metres, seconds, m/s), frame
``"world"`` (the mesh's own coordinates). The schemas are in ``protocol/README.md``.

Each request is a :class:`msgspec.Struct`: its annotations are the wire schema (JSON types,
defaults, :class:`msgspec.Meta` limits), decoded and checked by msgspec in one pass
(:func:`meshdmp.protocol.codec.decode`); what a type cannot state (one field against another,
sample counts, whose refusal is ``too_large``) is checked by the request's ``check``.
Arrays and points arrive as JSON arrays and are held as float64 numpy arrays.
"""

from __future__ import annotations

from functools import cache
from typing import TYPE_CHECKING, Annotated, Any, ClassVar, Literal, TypeVar

import msgspec
import numpy as np
from msgspec import Meta
from numpy.typing import NDArray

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
from meshdmp.limits import MotionLimits

from . import codec
from .codec import XYZ, Coord
from .keys import ID_PATTERN
from .setpoints import MAX_CHUNK_RECORDS

PROTOCOL_VERSION = codec.PROTOCOL_VERSION

# -- limits (documented in README.md; enforced by the decoders) ---------------------------------
#: payload limit of requests without arrays (list/get/delete/stop), bytes
MAX_SMALL_REQUEST_BYTES = 64 * 1024
#: payload limit of a fit request (it carries the demonstration), bytes
MAX_FIT_REQUEST_BYTES = 8 * 1024 * 1024
#: payload limit of plan / stream / warm-up requests (centre paths, centre lists), bytes
MAX_PLAN_REQUEST_BYTES = 1024 * 1024
MAX_DEMO_SAMPLES = 100_000
MIN_DEMO_SAMPLES = 10
MAX_PATH_POINTS = 10_000
MAX_WARM_CENTRES = 10_000
MAX_DURATION_S = 600.0
#: largest trajectory a plan request may ask for (duration / dt), samples
MAX_PLAN_SAMPLES = 120_000
#: largest stream (duration * rate_hz), set-points
MAX_STREAM_SETPOINTS = 600_000
#: samples per reply of a chunked plan
PLAN_PART_SAMPLES = 2_000
MAX_NAME_LEN = 128

# -- error codes ----------------------------------------------------------------------------------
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


def error_code(exc: BaseException) -> str:
    """The wire error code for an exception raised while handling a request."""
    if isinstance(exc, UnsupportedVersionError):
        return UNSUPPORTED_VERSION
    if isinstance(exc, MessageTooLargeError):
        return TOO_LARGE
    if isinstance(exc, ProtocolError):
        return BAD_REQUEST
    if isinstance(exc, NotFoundError):
        return NOT_FOUND
    if isinstance(exc, ToolClearanceError):
        return GOUGING
    if isinstance(exc, LimitExceededError):
        return LIMITS
    if isinstance(exc, UnreachableError):
        return UNREACHABLE
    if isinstance(exc, CollisionError):
        return COLLISION
    if isinstance(exc, StoreUnavailableError):
        return UNAVAILABLE
    if isinstance(exc, MeshDMPError):
        return INVALID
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


encode = codec.dumps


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


_ANY: msgspec.json.Decoder[Any] = msgspec.json.Decoder()


def decode_reply(payload: codec.Payload) -> dict[str, Any]:
    """Decode a reply and check its envelope (``version``, ``ok``, ``error``).

    Raises
    ------
    ProtocolError
        The reply is not a version-1 reply object (a server of another version, or garbage).
    """
    obj: dict[str, Any] = codec.decode(payload, _ANY, what="reply",
                                       max_bytes=codec.MAX_JSON_BYTES)
    env = codec.convert(obj, ReplyEnvelope, what="reply")
    if not env.ok and env.error is None:
        raise ProtocolError("reply: an error reply carries `error` {\"code\", \"message\"} "
                            "- at `$`")
    return obj


# -- field types ----------------------------------------------------------------------------------

#: a skill or stream id: ``[A-Za-z0-9_-]{1,64}`` (safe in a key expression)
Id = Annotated[str, Meta(pattern=ID_PATTERN)]
#: a strictly positive limit (m, s, rad and their rates)
Bound = Annotated[float, Meta(ge=1e-9, le=1e6)]

#: ``limits`` of a plan / stream request on the wire: any field of MotionLimits (SI; absent
#: or null: MotionLimits' default), each in 1e-9..1e6; unknown fields refused
Limits = msgspec.defstruct(
    "Limits", [(f, Bound | None, None) for f in MotionLimits.__dataclass_fields__],
    forbid_unknown_fields=True, frozen=True, kw_only=True)

if TYPE_CHECKING:  # what a message holds: float64 numpy arrays (see _hold), MotionLimits ...
    Times = NDArray[np.float64]    # (n,)
    Points = NDArray[np.float64]   # (n, 3)
    Point = NDArray[np.float64]    # (3,)
    LimitsField = MotionLimits
else:  # ... decoded (and checked by msgspec) from these wire shapes: JSON arrays of numbers
    Times = list[Coord]
    Points = list[XYZ]
    Point = XYZ
    LimitsField = Limits


def _hold(obj: msgspec.Struct, name: str, width: int = 0) -> None:
    """Hold an array field of ``obj`` as a float64 numpy array (``(n, width)`` rows if
    ``width``); it arrives as JSON lists from the decoder or as arrays from Python code."""
    value = getattr(obj, name)
    if value is not None:
        arr = np.asarray(value, dtype=np.float64)
        if width and arr.size == 0:
            arr = arr.reshape(0, width)
        msgspec.structs.force_setattr(obj, name, arr)


def _refuse(what: str, path: str, text: str, error: type[ProtocolError] = ProtocolError) -> None:
    raise error(f"{what}: {text} - at `{path}`")


def _count(what: str, path: str, n: int, *, maximum: int, minimum: int = 1) -> None:
    """An array's entry count: over ``maximum`` is ``too_large``, under ``minimum`` bad."""
    if n > maximum:
        _refuse(what, path, f"{n} entries, over the limit of {maximum}", MessageTooLargeError)
    if n < minimum:
        _refuse(what, path, f"{n} entries, at least {minimum} needed")


def _increasing(what: str, path: str, t: NDArray[np.float64]) -> None:
    steps = np.diff(t)
    if np.any(steps <= 0):
        i = int(np.flatnonzero(steps <= 0)[0])
        _refuse(what, path, f"times must be strictly increasing; t[{i + 1}] = {t[i + 1]} <= "
                            f"t[{i}] = {t[i]}")


# -- requests ---------------------------------------------------------------------------------------

R = TypeVar("R", bound="Request")
_DECODERS: dict[type, msgspec.json.Decoder[Any]] = {}


class Request(msgspec.Struct, tag_field="version", tag=PROTOCOL_VERSION,
              forbid_unknown_fields=True, frozen=True, kw_only=True, omit_defaults=True,
              eq=False):
    """Base of every request: ``decode`` (strict) and ``encode``.

    ``version`` is the struct's tag: always encoded, and checked first on decoding
    (:func:`meshdmp.protocol.codec.decode`). Fields equal to their default are not sent.
    """

    KIND: ClassVar[str] = "request"
    MAX_BYTES: ClassVar[int] = MAX_SMALL_REQUEST_BYTES
    #: fields the wire requires although Python code may leave them to a default
    WIRE_REQUIRED: ClassVar[tuple[str, ...]] = ()

    def check(self) -> None:
        """What the field types cannot state (one field against another, sample counts).

        Raises
        ------
        ProtocolError, MessageTooLargeError
        """

    def to_dict(self) -> dict[str, Any]:
        """The JSON object of this request."""
        return codec.to_builtins(self)

    def encode(self) -> bytes:
        """UTF-8 JSON query payload."""
        return codec.encode(self)

    @classmethod
    def allowed(cls) -> frozenset[str]:
        """Field names a request of this kind may carry (``version`` and its fields)."""
        return frozenset({"version", *cls.__struct_fields__})

    @classmethod
    def from_dict(cls: type[R], obj: dict[str, Any]) -> R:
        """Validate an already decoded JSON object (``version`` optional here)."""
        req = codec.convert(obj, cls, what=f"{cls.KIND} request")
        req.check()
        return req

    @classmethod
    def decode(cls: type[R], payload: codec.Payload | None) -> R:
        """Decode and validate a query payload.

        Raises
        ------
        ProtocolError
            (or its subclasses UnsupportedVersionError, MessageTooLargeError), naming the
            field's JSON path.
        """
        what = f"{cls.KIND} request"
        if payload is None or len(payload) == 0:
            raise ProtocolError(f"{what}: the query has no payload; send a JSON object with "
                                f'at least {{"version": {PROTOCOL_VERSION}}}')
        decoder = _DECODERS.get(cls)
        if decoder is None:
            decoder = _DECODERS[cls] = msgspec.json.Decoder(cls)
        req: R = codec.decode(payload, decoder, what=what, max_bytes=cls.MAX_BYTES,
                              first=_envelope(cls.WIRE_REQUIRED))
        req.check()
        return req


@cache
def _envelope(required: tuple[str, ...]) -> msgspec.json.Decoder[Any]:
    return codec.envelope(required)


class MeshesRequest(Request, frozen=True):
    """List meshes (key ``meshdmp/v1/meshes/{mesh}`` or ``.../*``). No fields."""

    KIND: ClassVar[str] = "meshes"


class GeometryRequest(Request, frozen=True):
    """A served mesh's geometry (key ``meshdmp/v1/geometry/{mesh}``). No fields; the reply
    is a JSON part (units, content hash, counts) and the binary geometry
    (:func:`meshdmp.protocol.binary_parts.decode_geometry`)."""

    KIND: ClassVar[str] = "geometry"


class SkillsListRequest(Request, frozen=True):
    """List stored skills (key ``meshdmp/v1/skills/list``). No fields."""

    KIND: ClassVar[str] = "skills list"


class SkillRequest(Request, frozen=True):
    """Get or delete one skill: ``{"version": 1, "skill": "sk_..."}``."""

    KIND: ClassVar[str] = "skill"
    skill: Id


class SkillGetRequest(SkillRequest, frozen=True):
    """Get one skill (key ``meshdmp/v1/skills/get``)."""

    KIND: ClassVar[str] = "skill get"


class SkillDeleteRequest(SkillRequest, frozen=True):
    """Delete one skill (key ``meshdmp/v1/admin/skills/delete``)."""

    KIND: ClassVar[str] = "skill delete"


class StreamStopRequest(Request, frozen=True):
    """Stop a stream (key ``meshdmp/v1/stream/{stream_id}/stop``). No fields."""

    KIND: ClassVar[str] = "stream stop"


BUILTIN_DEMOS = ("figure8",)
#: period of a built-in demonstration when the request gives none, s
BUILTIN_PERIOD = 2.0


class Demonstration(msgspec.Struct, forbid_unknown_fields=True, frozen=True, kw_only=True,
                    omit_defaults=True, eq=False):
    """A demonstration: recorded samples, or a built-in curve generated on the server's mesh.

    Recorded: ``{"t": [...], "positions": [[x, y, z], ...], "period": null}`` (s, m; t strictly
    increasing, not necessarily uniform; one or several cycles; ``period`` in s if known, else
    the server estimates it). Built-in: ``{"builtin": "figure8", "period": 2.0, "dt": 0.001,
    "amplitude": null, "centre": null}`` (one period; amplitude in m, default
    ``surfaces.builtin_demo_amplitude``: 15 % of the mesh diagonal, 1.0 on ``paper_surface``,
    0.1 on ``panel``, capped to peak at 0.15 m/s; centre ``[x, y, z]`` or the mesh's middle).
    ``t`` (n,), ``positions`` (n, 3) and ``centre`` (3,) are held as float64 arrays.
    """

    t: Times | None = None
    positions: Points | None = None
    builtin: Literal["figure8"] | None = None
    period: Annotated[float, Meta(ge=1e-3, le=MAX_DURATION_S)] | None = None
    dt: Annotated[float, Meta(ge=1e-4, le=0.1)] = 0.001
    amplitude: Annotated[float, Meta(ge=1e-9, le=1e6)] | None = None
    centre: Point | None = None

    def __post_init__(self) -> None:
        _hold(self, "t")
        _hold(self, "positions", 3)
        _hold(self, "centre")

    @property
    def builtin_period(self) -> float:
        """The period of a built-in demonstration (s)."""
        return BUILTIN_PERIOD if self.period is None else float(self.period)

    def to_dict(self) -> dict[str, Any]:
        return codec.to_builtins(self)

    def check(self, what: str, path: str = "$.demo") -> None:
        """Recorded or built-in, not both; sample counts; one time per position."""
        if self.builtin is not None:
            for name in ("t", "positions"):
                if getattr(self, name) is not None:
                    _refuse(what, path, f"field `{name}` is for a recorded demonstration, "
                                        f"not with `builtin`")
            if self.builtin_period < 0.01:
                _refuse(what, f"{path}.period", f"a built-in period is at least 0.01 s, got "
                                                f"{self.builtin_period:g}")
            n = self.builtin_period / self.dt
            if n > MAX_DEMO_SAMPLES:
                _refuse(what, path, f"period / dt = {n:.0f} samples, over the limit of "
                                    f"{MAX_DEMO_SAMPLES}", MessageTooLargeError)
            if n < MIN_DEMO_SAMPLES:
                _refuse(what, path, f"period / dt = {n:.1f} samples, at least "
                                    f"{MIN_DEMO_SAMPLES} needed")
            return
        given = [n for n, v in (("dt", self.dt != 0.001), ("amplitude", self.amplitude),
                                ("centre", self.centre)) if v is not None and v is not False]
        if given:
            _refuse(what, path, f"field `{given[0]}` is for a built-in demonstration "
                                "(`builtin`), not a recorded one")
        if self.t is None or self.positions is None:
            missing = "t" if self.t is None else "positions"
            _refuse(what, path, f"Object missing required field `{missing}` (a recorded "
                                "demonstration: `t` and `positions`; or `builtin`)")
            return
        _count(what, f"{path}.t", len(self.t), maximum=MAX_DEMO_SAMPLES,
               minimum=MIN_DEMO_SAMPLES)
        _count(what, f"{path}.positions", len(self.positions), maximum=MAX_DEMO_SAMPLES,
               minimum=MIN_DEMO_SAMPLES)
        if len(self.t) != len(self.positions):
            _refuse(what, path, f"`t` has {len(self.t)} samples but `positions` has "
                                f"{len(self.positions)}; give one time per position")
        _increasing(what, f"{path}.t", self.t)


def _builtin_demo() -> Demonstration:
    return Demonstration(builtin="figure8")


class FitRequest(Request, frozen=True):
    """Fit a skill on a mesh (key ``meshdmp/v1/fit/{mesh}``).

    Fields: ``demo`` (:class:`Demonstration`; required on the wire, the built-in figure-8
    when Python code leaves it out), optional ``n_basis`` (int, 1..500), ``alpha`` (gain,
    > 0), ``name`` (label, <= 128 characters), ``frame`` (the forcing term's frame:
    ``"centre"`` or ``"velocity"``, see :mod:`meshdmp.dmp`); absent fields take the library
    defaults.
    """

    KIND: ClassVar[str] = "fit"
    MAX_BYTES: ClassVar[int] = MAX_FIT_REQUEST_BYTES
    WIRE_REQUIRED: ClassVar[tuple[str, ...]] = ("demo",)
    demo: Demonstration = msgspec.field(default_factory=_builtin_demo)
    n_basis: Annotated[int, Meta(ge=1, le=500)] | None = None
    alpha: Annotated[float, Meta(ge=1e-6, le=1e4)] | None = None
    name: Annotated[str, Meta(max_length=MAX_NAME_LEN)] | None = None
    frame: Literal["centre", "velocity"] | None = None

    def check(self) -> None:
        self.demo.check(f"{self.KIND} request")


class CentrePath(msgspec.Struct, forbid_unknown_fields=True, frozen=True, eq=False):
    """A moving centre: ``{"t": [...], "points": [[x, y, z], ...]}``.

    The centre at time ``t`` (s since the start of the rollout) is the piecewise-linear
    interpolation of ``points`` (m), held at the first/last point outside ``t``'s range.
    ``t`` (k,) and ``points`` (k, 3) are held as float64 arrays.
    """

    t: Times
    points: Points

    def __post_init__(self) -> None:
        _hold(self, "t")
        _hold(self, "points", 3)

    def to_dict(self) -> dict[str, Any]:
        return codec.to_builtins(self)

    def __call__(self, time: float) -> NDArray[np.float64]:
        """Centre position (3,) at ``time`` seconds."""
        return np.array([np.interp(time, self.t, self.points[:, k]) for k in range(3)])

    def check(self, what: str, path: str = "$.centre_path") -> None:
        """At most MAX_PATH_POINTS points, one time each, times strictly increasing."""
        _count(what, f"{path}.t", len(self.t), maximum=MAX_PATH_POINTS)
        _count(what, f"{path}.points", len(self.points), maximum=MAX_PATH_POINTS)
        if len(self.t) != len(self.points):
            _refuse(what, path, f"`t` has {len(self.t)} entries but `points` has "
                                f"{len(self.points)}")
        _increasing(what, f"{path}.t", self.t)


class ToolSpec(msgspec.Struct, forbid_unknown_fields=True, frozen=True, kw_only=True):
    """A tool body for the clearance check of a plan (``"tool"`` of plan / stream requests).

    ``{"radius": 0.02, "length": 0.15, "tip_length": 0.01, "tolerance": 0.0002, "every": 10}``,
    every field optional (these defaults): a cylinder along the tool axis (z into the
    surface) with its end face at the set-point; interference of its first ``tip_length``
    with the mesh is gouging, of the rest (the shaft) a collision; ``tolerance`` (m) is the
    interference accepted as contact; every ``every``-th sample (and the last) is checked.
    Lengths in metres.
    """

    radius: Annotated[float, Meta(ge=1e-4, le=1.0)] = 0.02
    length: Annotated[float, Meta(ge=1e-4, le=10.0)] = 0.15
    tip_length: Annotated[float, Meta(ge=1e-5, le=10.0)] = 0.01
    tolerance: Annotated[float, Meta(ge=0.0, le=0.1)] = 2e-4
    every: Annotated[int, Meta(ge=1, le=10_000)] = 10

    def to_dict(self) -> dict[str, Any]:
        return codec.to_builtins(self)

    def check(self, what: str, path: str = "$.tool") -> None:
        """``tip_length`` within ``length``."""
        if self.tip_length > self.length:
            _refuse(what, path, f"`tip_length` ({self.tip_length:g} m) must not exceed "
                                f"`length` ({self.length:g} m)")

    @classmethod
    def from_dict(cls, obj: Any, what: str) -> ToolSpec:
        """Validate a tool given as a dict (e.g. to :meth:`Client.plan`)."""
        tool = codec.convert(obj, cls, what=f"{what} 'tool'")
        tool.check(what, "$")
        return tool


#: default crease turn limiter of a plan: 1 rad of tool turn per 10 mm travelled (rad/m)
DEFAULT_MAX_TOOL_CURVATURE = 100.0


class PlanBase(Request, frozen=True):
    """The fields :class:`PlanRequest` and :class:`StreamStartRequest` share.

    ``skill`` (id), optional ``start`` ``[x, y, z]`` (m; default: the skill's
    demonstrated start), ``centre`` ``[x, y, z]`` or ``centre_path``
    (:class:`CentrePath`; default: the skill's centre), ``duration`` (s, default 15),
    ``period`` (s, default the demonstration's: the cycle period), ``orientation`` (bool,
    default true: include set-point quaternions), ``cutoff_hz`` (orientation low-pass,
    default 5), ``tool`` (:class:`ToolSpec`: check the plan's tool clearance; default none,
    no check) and ``allow_gouge`` (bool, default false: a plan whose tool gouges or collides
    is refused with the error code ``gouging``), ``limits``
    (:class:`~meshdmp.limits.MotionLimits` fields; default: the bridge's default limits),
    ``time_scaling`` (bool, default false: a plan over the limits is refused with the code
    ``limits``; true: its phase is slowed until it fits) and ``max_tool_curvature`` (rad of
    tool turn per metre travelled, the crease turn limiter; default
    :data:`DEFAULT_MAX_TOOL_CURVATURE`), ``robot`` (the id of a robot whose cell the server
    knows, ``meshdmp serve --cell ID=cell.toml``: the plan is checked against that robot's
    arm before it is accepted, and a symmetric tool's spin is chosen; default none: no
    check; a stream whose ``stream_id`` is a robot's id is checked against that robot even
    without it) and ``spin`` (rad: a fixed spin about the tool axis instead of the chosen
    one). ``start`` and ``centre`` are held as (3,) arrays.
    """

    MAX_BYTES: ClassVar[int] = MAX_PLAN_REQUEST_BYTES
    skill: Id
    start: Point | None = None
    centre: Point | None = None
    centre_path: CentrePath | None = None
    duration: Annotated[float, Meta(ge=1e-3, le=MAX_DURATION_S)] = 15.0
    orientation: bool = True
    cutoff_hz: Annotated[float, Meta(ge=1e-3, le=1e4)] = 5.0
    tool: ToolSpec | None = None
    period: Annotated[float, Meta(ge=1e-2, le=MAX_DURATION_S)] | None = None
    allow_gouge: bool = False
    limits: LimitsField | None = None
    time_scaling: bool = False
    max_tool_curvature: Annotated[float, Meta(ge=1e-3, le=1e6)] = DEFAULT_MAX_TOOL_CURVATURE
    robot: Id | None = None
    spin: Annotated[float, Meta(ge=-7.0, le=7.0)] | None = None

    def __post_init__(self) -> None:
        _hold(self, "start")
        _hold(self, "centre")
        if self.limits is not None and not isinstance(self.limits, MotionLimits):
            given = msgspec.structs.asdict(self.limits)
            msgspec.structs.force_setattr(self, "limits", MotionLimits(
                **{k: v for k, v in given.items() if v is not None}))

    def check(self) -> None:
        what = f"{self.KIND} request"
        if self.centre is not None and self.centre_path is not None:
            _refuse(what, "$", "give `centre` or `centre_path`, not both")
        if self.centre_path is not None:
            self.centre_path.check(what)
        if self.tool is not None:
            self.tool.check(what)


class PlanRequest(PlanBase, frozen=True):
    """Plan a trajectory (key ``meshdmp/v1/plan/{mesh}``): the fields of :class:`PlanBase`,
    ``dt`` (s, default 0.001; ``duration / dt + 1`` samples, at most
    :data:`MAX_PLAN_SAMPLES`) and ``encoding`` (``"json"`` or ``"binary"``)."""

    KIND: ClassVar[str] = "plan"
    MAX_SAMPLES: ClassVar[int] = MAX_PLAN_SAMPLES
    dt: Annotated[float, Meta(ge=1e-4, le=0.1)] = 0.001
    #: ``"json"`` (default): the samples in JSON parts; ``"binary"``: one JSON reply with
    #: the report, then the samples as binary parts (:mod:`meshdmp.protocol.binary_parts`)
    encoding: Literal["json", "binary"] = "json"

    @property
    def n_samples(self) -> int:
        """Number of trajectory samples the request asks for."""
        return int(round(self.duration / self.dt)) + 1

    def check(self) -> None:
        super().check()
        if self.n_samples > self.MAX_SAMPLES:
            raise MessageTooLargeError(
                f"plan request: duration / dt = {self.n_samples} samples, over the limit of "
                f"{self.MAX_SAMPLES}; plan a shorter duration or a larger dt (or use a stream)")


class StreamStartRequest(PlanBase, frozen=True):
    """Start a set-point stream (key ``meshdmp/v1/streams/start/{mesh}``).

    The fields of :class:`PlanBase` (``dt`` is ``1 / rate_hz``; ``orientation`` must stay
    true), plus: ``stream_id`` (``[A-Za-z0-9_-]{1,64}``; default: chosen by the server;
    choose it yourself to subscribe before starting), ``rate_hz`` (set-points per second,
    default 1000), ``chunk_size`` (set-points per message, default 10), ``lead_s`` (how far
    ahead of play-out chunks are sent, default 0.05 s), ``delay_s`` (time between the reply
    and the first chunk, for late subscribers, default 0.2 s). Absent stream fields stay
    None until :meth:`with_defaults` (a server may configure its own defaults).
    """

    KIND: ClassVar[str] = "stream start"
    MAX_SAMPLES: ClassVar[int] = MAX_STREAM_SETPOINTS
    #: defaults of the stream fields (a server may configure its own)
    DEFAULTS: ClassVar[dict[str, float]] = {"rate_hz": 1000.0, "chunk_size": 10,
                                             "lead_s": 0.05, "delay_s": 0.2}
    stream_id: Id | None = None
    rate_hz: Annotated[float, Meta(ge=1.0, le=10_000.0)] | None = None
    chunk_size: Annotated[int, Meta(ge=1, le=MAX_CHUNK_RECORDS)] | None = None
    lead_s: Annotated[float, Meta(ge=0.0, le=10.0)] | None = None
    delay_s: Annotated[float, Meta(ge=0.0, le=10.0)] | None = None

    @property
    def dt(self) -> float:
        """Set-point period, s (``1 / rate_hz``; the default rate if unset)."""
        return 1.0 / (self.rate_hz if self.rate_hz is not None else self.DEFAULTS["rate_hz"])

    @property
    def n_samples(self) -> int:
        """Number of set-points (``duration * rate_hz + 1``; default rate if unset)."""
        rate = self.rate_hz if self.rate_hz is not None else self.DEFAULTS["rate_hz"]
        return int(round(self.duration * rate)) + 1

    def with_defaults(self, defaults: dict[str, Any] | None = None) -> StreamStartRequest:
        """A copy with absent stream fields set (``defaults`` over :attr:`DEFAULTS`)."""
        values = {**self.DEFAULTS, **(defaults or {})}
        changes = {k: values[k] for k in self.DEFAULTS if getattr(self, k) is None}
        req = msgspec.structs.replace(self, **changes)
        req._check_size()
        return req

    def _check_size(self) -> None:
        if self.n_samples > self.MAX_SAMPLES:
            raise MessageTooLargeError(
                f"stream start request: duration * rate_hz = {self.n_samples} set-points, over "
                f"the limit of {self.MAX_SAMPLES}; stream a shorter duration or at a lower rate")

    def check(self) -> None:
        super().check()
        if not self.orientation:
            _refuse("stream start request", "$.orientation", "must be true (a set-point "
                    "stream always carries orientations); drop the field")
        self._check_size()


class WarmupRequest(Request, frozen=True):
    """Admin: warm the geodesic cache (key ``meshdmp/v1/admin/warmup/{mesh}``).

    Fields: ``centres`` ``[[x, y, z], ...]`` and/or ``path`` ``[[x, y, z], ...]`` (a polyline
    warmed every ``spacing`` metres, default 2 % of the mesh diagonal); optional ``radius``
    (m, default: the cache's). At least one of ``centres`` or ``path``; each held as an
    (n, 3) array.
    """

    KIND: ClassVar[str] = "warm-up"
    MAX_BYTES: ClassVar[int] = MAX_PLAN_REQUEST_BYTES
    centres: Points | None = None
    path: Points | None = None
    spacing: Annotated[float, Meta(ge=1e-9)] | None = None
    radius: Annotated[float, Meta(ge=1e-9)] | None = None

    def __post_init__(self) -> None:
        _hold(self, "centres", 3)
        _hold(self, "path", 3)

    def check(self) -> None:
        what = "warm-up request"
        if self.centres is None and self.path is None:
            _refuse(what, "$", "give `centres` (a list of [x, y, z]) or `path` (a polyline "
                               "of [x, y, z])")
        if self.centres is not None:
            _count(what, "$.centres", len(self.centres), maximum=MAX_WARM_CENTRES)
        if self.path is not None:
            _count(what, "$.path", len(self.path), maximum=MAX_PATH_POINTS)


__all__ = [
    "BAD_REQUEST", "BUSY", "BUILTIN_DEMOS", "CLIENT_FAULT_CODES", "COLLISION", "CentrePath",
    "DEFAULT_MAX_TOOL_CURVATURE", "Demonstration", "ERROR_CODES", "ErrorDetail", "FitRequest",
    "GOUGING", "GeometryRequest", "INTERNAL", "INVALID", "LIMITS", "Limits",
    "MeshesRequest", "NOT_FOUND", "PROTOCOL_VERSION", "PlanBase", "PlanRequest",
    "ReplyEnvelope", "Request", "SkillDeleteRequest", "SkillGetRequest", "SkillRequest",
    "SkillsListRequest", "StreamStartRequest", "StreamStopRequest", "TOO_LARGE", "ToolSpec",
    "UNAVAILABLE", "UNREACHABLE", "UNSUPPORTED_VERSION", "WarmupRequest", "decode_reply",
    "encode", "error_code",
    "error_reply", "error_reply_for", "limits_details", "ok_reply",
]
