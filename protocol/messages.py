"""Requests of the MeshDMP service (JSON, ``application/json``), and the names of the wire.

Every request is a JSON object with ``"version": 1`` sent as the query payload; every reply
a JSON object with ``"version": 1`` and ``"ok"`` (:mod:`meshdmp.protocol.replies`: the
envelope, the error codes). Request decoders are strict (unknown fields are refused, so
``"duraton"`` is caught); reply decoders ignore unknown fields. Units are SI (metres,
seconds, m/s), frame ``"world"`` (the mesh's own coordinates). The schemas are in
``protocol/README.md``.

Each request is a :class:`msgspec.Struct`: its annotations are the wire schema (JSON types,
defaults, :class:`msgspec.Meta` limits), decoded and checked by msgspec in one pass
(:func:`meshdmp.protocol.codec.decode`); what a type cannot state (one field against another,
sample counts, whose refusal is ``too_large``) is checked by the request's ``check``.
Arrays and points arrive as JSON arrays and are held as float64 numpy arrays. The field
types, the limits and the nested objects (demonstration, centre path, tool) are in
:mod:`meshdmp.protocol.request_fields`.

This module is where callers import the wire's names from (``from meshdmp.protocol import
messages as msg``): it re-exports those of ``replies`` and ``request_fields``.
"""

from __future__ import annotations

from functools import cache
from typing import Annotated, Any, ClassVar, Literal, TypeVar

import msgspec
from msgspec import Meta

from meshdmp.errors import MessageTooLargeError, ProtocolError
from meshdmp.limits import MotionLimits

from . import codec
from .replies import (
    BAD_REQUEST,
    BUSY,
    CLIENT_FAULT_CODES,
    COLLISION,
    ERROR_CODES,
    GOUGING,
    INTERNAL,
    INVALID,
    LIMITS,
    NOT_FOUND,
    TOO_LARGE,
    UNAVAILABLE,
    UNREACHABLE,
    UNSUPPORTED_VERSION,
    ErrorDetail,
    ReplyEnvelope,
    decode_reply,
    error_code,
    error_reply,
    error_reply_for,
    limits_details,
    ok_reply,
)
from .request_fields import (
    BUILTIN_DEMOS,
    BUILTIN_PERIOD,
    MAX_DEMO_SAMPLES,
    MAX_DURATION_S,
    MAX_FIT_REQUEST_BYTES,
    MAX_NAME_LEN,
    MAX_PATH_POINTS,
    MAX_PLAN_REQUEST_BYTES,
    MAX_PLAN_SAMPLES,
    MAX_SMALL_REQUEST_BYTES,
    MAX_STREAM_SETPOINTS,
    MAX_WARM_CENTRES,
    MIN_DEMO_SAMPLES,
    PLAN_PART_SAMPLES,
    CentrePath,
    Demonstration,
    Id,
    Limits,
    LimitsField,
    Point,
    Points,
    ToolSpec,
    WireObject,
    check_count,
    hold_array,
    refuse,
)
from .setpoints import MAX_CHUNK_RECORDS

PROTOCOL_VERSION = codec.PROTOCOL_VERSION

encode = codec.dumps

# -- requests ---------------------------------------------------------------------------------------

R = TypeVar("R", bound="Request")
_DECODERS: dict[type, msgspec.json.Decoder[Any]] = {}


class Request(WireObject, tag_field="version", tag=PROTOCOL_VERSION, frozen=True,
              kw_only=True, omit_defaults=True, eq=False):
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

def _builtin_figure8() -> Demonstration:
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
    demo: Demonstration = msgspec.field(default_factory=_builtin_figure8)
    n_basis: Annotated[int, Meta(ge=1, le=500)] | None = None
    alpha: Annotated[float, Meta(ge=1e-6, le=1e4)] | None = None
    name: Annotated[str, Meta(max_length=MAX_NAME_LEN)] | None = None
    frame: Literal["centre", "velocity"] | None = None

    def check(self) -> None:
        self.demo.check(f"{self.KIND} request")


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
    MAX_SAMPLES: ClassVar[int]
    #: the sample count's formula, its unit and the advice of a ``too_large`` refusal
    SIZE_TEXT: ClassVar[tuple[str, str, str]]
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
        hold_array(self, "start")
        hold_array(self, "centre")
        if self.limits is not None and not isinstance(self.limits, MotionLimits):
            given = msgspec.structs.asdict(self.limits)
            msgspec.structs.force_setattr(self, "limits", MotionLimits(
                **{k: v for k, v in given.items() if v is not None}))

    @property
    def n_samples(self) -> int:
        """Number of samples (set-points) the request asks for."""
        raise NotImplementedError

    def _check_size(self) -> None:
        """At most :attr:`MAX_SAMPLES` samples (else ``too_large``, saying what to change)."""
        if self.n_samples > self.MAX_SAMPLES:
            formula, unit, advice = self.SIZE_TEXT
            raise MessageTooLargeError(
                f"{self.KIND} request: {formula} = {self.n_samples} {unit}, over the limit of "
                f"{self.MAX_SAMPLES}; {advice}")

    def check(self) -> None:
        what = f"{self.KIND} request"
        if self.centre is not None and self.centre_path is not None:
            refuse(what, "$", "give `centre` or `centre_path`, not both")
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
    SIZE_TEXT: ClassVar[tuple[str, str, str]] = (
        "duration / dt", "samples", "plan a shorter duration or a larger dt (or use a stream)")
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
        self._check_size()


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
    SIZE_TEXT: ClassVar[tuple[str, str, str]] = (
        "duration * rate_hz", "set-points", "stream a shorter duration or at a lower rate")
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

    def check(self) -> None:
        super().check()
        if not self.orientation:
            refuse("stream start request", "$.orientation", "must be true (a set-point "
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
        hold_array(self, "centres", 3)
        hold_array(self, "path", 3)

    def check(self) -> None:
        what = "warm-up request"
        if self.centres is None and self.path is None:
            refuse(what, "$", "give `centres` (a list of [x, y, z]) or `path` (a polyline "
                               "of [x, y, z])")
        if self.centres is not None:
            check_count(what, "$.centres", len(self.centres), maximum=MAX_WARM_CENTRES)
        if self.path is not None:
            check_count(what, "$.path", len(self.path), maximum=MAX_PATH_POINTS)


__all__ = [
    "BAD_REQUEST", "BUILTIN_DEMOS", "BUILTIN_PERIOD", "BUSY", "CLIENT_FAULT_CODES", "COLLISION",
    "CentrePath", "DEFAULT_MAX_TOOL_CURVATURE", "Demonstration", "ERROR_CODES", "ErrorDetail",
    "FitRequest", "GOUGING", "GeometryRequest", "INTERNAL", "INVALID", "LIMITS", "Limits",
    "MAX_DEMO_SAMPLES", "MAX_DURATION_S", "MAX_FIT_REQUEST_BYTES", "MAX_NAME_LEN",
    "MAX_PATH_POINTS", "MAX_PLAN_REQUEST_BYTES", "MAX_PLAN_SAMPLES", "MAX_SMALL_REQUEST_BYTES",
    "MAX_STREAM_SETPOINTS", "MAX_WARM_CENTRES", "MIN_DEMO_SAMPLES", "MeshesRequest",
    "NOT_FOUND", "PLAN_PART_SAMPLES", "PROTOCOL_VERSION", "PlanBase", "PlanRequest",
    "ReplyEnvelope", "Request", "SkillDeleteRequest", "SkillGetRequest", "SkillRequest",
    "SkillsListRequest", "StreamStartRequest", "StreamStopRequest", "TOO_LARGE", "ToolSpec",
    "UNAVAILABLE", "UNREACHABLE", "UNSUPPORTED_VERSION", "WarmupRequest", "decode_reply",
    "encode", "error_code", "error_reply", "error_reply_for", "limits_details", "ok_reply",
]
