"""Requests and replies of the MeshDMP service (JSON, ``application/json``).

Every request is a JSON object with ``"version": 1`` sent as the query payload;
every reply is a JSON object with ``"version": 1`` and ``"ok"``:

* success: ``{"version": 1, "ok": true, "server": "...", ...result fields...}``
* error:   ``{"version": 1, "ok": false, "server": "...", "error": {"code": "...", "message": "..."}}``

Request decoders are strict (unknown fields are refused, so ``"duraton"`` is caught);
reply decoders ignore unknown fields. Units are SI (metres, seconds, m/s), frame
``"world"`` (the mesh's own coordinates). The schemas are in ``protocol/README.md``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from meshdmp.errors import (
    LimitExceededError,
    MeshDMPError,
    MessageTooLargeError,
    NotFoundError,
    ProtocolError,
    ToolClearanceError,
    UnsupportedVersionError,
)

from meshdmp.limits import MotionLimits

from . import _json
from .keys import check_id
from .setpoints import MAX_CHUNK_RECORDS

PROTOCOL_VERSION = _json.PROTOCOL_VERSION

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
#: a server bug; the server stays up
INTERNAL = "internal"
#: the plan's tool body gouges or hits the mesh (the error carries a ``clearance`` summary)
GOUGING = "gouging"
#: the plan exceeds the motion limits (the error carries ``limits``: violations, peaks, limits)
LIMITS = "limits"
ERROR_CODES = (BAD_REQUEST, UNSUPPORTED_VERSION, TOO_LARGE, NOT_FOUND, INVALID, BUSY, INTERNAL,
               GOUGING, LIMITS)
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
    if code == LIMITS:
        reply["error"]["limits"] = limits_details(exc)
    return reply


def limits_details(exc: LimitExceededError) -> dict[str, Any]:
    """``error.limits`` of a ``limits`` refusal: every exceeded limit with its peak sample,
    the plan's peaks and the limits it was checked against."""
    return {"violations": [v.to_dict() for v in exc.violations],
            "peaks": None if exc.peaks is None else exc.peaks.to_dict(),
            "limits": None if exc.limits is None else exc.limits.to_dict()}


encode = _json.dumps


def decode_reply(payload: bytes | bytearray | memoryview | str) -> dict[str, Any]:
    """Decode a reply and check its envelope (``version``, ``ok``, ``error``).

    Raises
    ------
    ProtocolError
        The reply is not a version-1 reply object (a server of another version, or garbage).
    """
    obj = _json.loads(payload, what="reply", max_bytes=_json.MAX_JSON_BYTES)
    ok = obj.get("ok")
    if not isinstance(ok, bool):
        raise ProtocolError("reply: field 'ok' must be true or false")
    if not ok:
        err = _json.get(obj, "error", "dict", what="error reply")
        _json.get(err, "code", "str", what="error reply 'error'")
        _json.get(err, "message", "str", what="error reply 'error'")
    return obj


# -- requests ---------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Request:
    """Base of every request: ``decode`` (strict) and ``encode``."""

    KIND: ClassVar[str] = "request"
    MAX_BYTES: ClassVar[int] = MAX_SMALL_REQUEST_BYTES

    def fields(self) -> dict[str, Any]:
        """Request fields without ``"version"`` (None values omitted)."""
        return {}

    def to_dict(self) -> dict[str, Any]:
        """The JSON object of this request."""
        return {"version": PROTOCOL_VERSION,
                **{k: v for k, v in self.fields().items() if v is not None}}

    def encode(self) -> bytes:
        """UTF-8 JSON query payload."""
        return _json.dumps(self.to_dict())

    @classmethod
    def allowed(cls) -> frozenset[str]:
        """Field names a request of this kind may carry (``version`` + :meth:`fields`)."""
        return frozenset({"version", *cls().fields()})

    @classmethod
    def from_dict(cls, obj: dict[str, Any]) -> Request:
        return cls()

    @classmethod
    def decode(cls, payload: bytes | bytearray | memoryview | str | None) -> Request:
        """Decode and validate a query payload.

        Raises
        ------
        ProtocolError
            (or its subclasses UnsupportedVersionError, MessageTooLargeError), naming the field.
        """
        what = f"{cls.KIND} request"
        if payload is None or len(payload) == 0:
            raise ProtocolError(f"{what}: the query has no payload; send a JSON object with "
                                f'at least {{"version": {PROTOCOL_VERSION}}}')
        obj = _json.loads(payload, what=what, max_bytes=cls.MAX_BYTES)
        _json.check_fields(obj, cls.allowed(), what=what)
        return cls.from_dict(obj)


@dataclass(frozen=True)
class MeshesRequest(Request):
    """List meshes (key ``meshdmp/v1/meshes/{mesh}`` or ``.../*``). No fields."""

    KIND: ClassVar[str] = "meshes"


@dataclass(frozen=True)
class SkillsListRequest(Request):
    """List stored skills (key ``meshdmp/v1/skills/list``). No fields."""

    KIND: ClassVar[str] = "skills list"


@dataclass(frozen=True)
class SkillRequest(Request):
    """Get or delete one skill: ``{"version": 1, "skill": "sk_..."}``."""

    KIND: ClassVar[str] = "skill"
    skill: str = ""

    def fields(self) -> dict[str, Any]:
        return {"skill": self.skill}

    @classmethod
    def from_dict(cls, obj: dict[str, Any]) -> SkillRequest:
        what = f"{cls.KIND} request"
        return cls(skill=check_id(_json.get(obj, "skill", "str", what=what), what="skill id"))


class SkillGetRequest(SkillRequest):
    """Get one skill (key ``meshdmp/v1/skills/get``)."""

    KIND: ClassVar[str] = "skill get"


class SkillDeleteRequest(SkillRequest):
    """Delete one skill (key ``meshdmp/v1/admin/skills/delete``)."""

    KIND: ClassVar[str] = "skill delete"


@dataclass(frozen=True)
class StreamStopRequest(Request):
    """Stop a stream (key ``meshdmp/v1/stream/{stream_id}/stop``). No fields."""

    KIND: ClassVar[str] = "stream stop"


BUILTIN_DEMOS = ("figure8",)
#: period of a built-in demonstration when the request gives none, s
BUILTIN_PERIOD = 2.0


@dataclass(frozen=True, eq=False)
class Demonstration:
    """A demonstration: recorded samples, or a built-in curve generated on the server's mesh.

    Recorded: ``{"t": [...], "positions": [[x, y, z], ...], "period": null}`` (s, m; t strictly
    increasing, not necessarily uniform; one or several cycles; ``period`` in s if known, else
    the server estimates it). Built-in: ``{"builtin": "figure8", "period": 2.0, "dt": 0.001,
    "amplitude": null, "centre": null}`` (one period; amplitude in m, default
    ``surfaces.builtin_demo_amplitude``: 15 % of the mesh diagonal, 1.0 on ``paper_surface``,
    0.1 on ``panel``, capped to peak at 0.15 m/s; centre ``[x, y, z]`` or the mesh's middle).
    """

    t: np.ndarray | None = None
    positions: np.ndarray | None = None
    builtin: str | None = None
    period: float | None = None
    dt: float = 0.001
    amplitude: float | None = None
    centre: np.ndarray | None = None

    @property
    def builtin_period(self) -> float:
        """The period of a built-in demonstration (s)."""
        return BUILTIN_PERIOD if self.period is None else float(self.period)

    def to_dict(self) -> dict[str, Any]:
        if self.builtin is not None:
            d: dict[str, Any] = {"builtin": self.builtin, "period": self.builtin_period,
                                 "dt": self.dt}
            if self.amplitude is not None:
                d["amplitude"] = self.amplitude
            if self.centre is not None:
                d["centre"] = np.asarray(self.centre, float).tolist()
            return d
        d = {"t": np.asarray(self.t, float).tolist(),
             "positions": np.asarray(self.positions, float).tolist()}
        if self.period is not None:
            d["period"] = self.period
        return d

    @classmethod
    def from_dict(cls, obj: dict[str, Any]) -> Demonstration:
        what = "fit request 'demo'"
        if "builtin" in obj:
            _json.check_fields(obj, {"builtin", "period", "dt", "amplitude", "centre"},
                               what=what)
            name = _json.get(obj, "builtin", "str", what=what)
            if name not in BUILTIN_DEMOS:
                raise ProtocolError(f"{what}: field 'builtin' is {name!r}; built-in "
                                    f"demonstrations: {', '.join(BUILTIN_DEMOS)}")
            period = _json.get(obj, "period", "number", what=what, default=BUILTIN_PERIOD,
                               minimum=0.01, maximum=600.0)
            dt = _json.get(obj, "dt", "number", what=what, default=0.001, minimum=1e-4,
                           maximum=0.1)
            if period / dt > MAX_DEMO_SAMPLES:
                raise MessageTooLargeError(f"{what}: period / dt = {period / dt:.0f} samples, "
                                           f"over the limit of {MAX_DEMO_SAMPLES}")
            if period / dt < MIN_DEMO_SAMPLES:
                raise ProtocolError(f"{what}: period / dt = {period / dt:.1f} samples, at "
                                    f"least {MIN_DEMO_SAMPLES} needed")
            amplitude = _json.get(obj, "amplitude", "number", what=what, default=None,
                                  minimum=1e-9, maximum=1e6)
            centre = _json.point(obj, "centre", what=what, default=None)
            return cls(builtin=name, period=period, dt=dt, amplitude=amplitude, centre=centre)
        _json.check_fields(obj, {"t", "positions", "period"}, what=what)
        t = _json.array(obj, "t", None, what=what, max_rows=MAX_DEMO_SAMPLES,
                        min_rows=MIN_DEMO_SAMPLES)
        positions = _json.array(obj, "positions", 3, what=what, max_rows=MAX_DEMO_SAMPLES,
                                min_rows=MIN_DEMO_SAMPLES)
        if len(t) != len(positions):
            raise ProtocolError(f"{what}: 't' has {len(t)} samples but 'positions' has "
                                f"{len(positions)}; give one time per position")
        steps = np.diff(t)
        if np.any(steps <= 0):
            i = int(np.flatnonzero(steps <= 0)[0])
            raise ProtocolError(f"{what}: 't' must be strictly increasing; t[{i + 1}] = "
                                f"{t[i + 1]} <= t[{i}] = {t[i]}")
        period = _json.get(obj, "period", "number", what=what, default=None, minimum=0.001,
                           maximum=MAX_DURATION_S)
        return cls(t=t, positions=positions, period=period)


@dataclass(frozen=True, eq=False)
class FitRequest(Request):
    """Fit a skill on a mesh (key ``meshdmp/v1/fit/{mesh}``).

    Fields: ``demo`` (:class:`Demonstration`), optional ``n_basis`` (int, 1..500),
    ``alpha`` (gain, > 0), ``name`` (label, <= 128 characters), ``frame`` (the forcing
    term's frame: ``"centre"`` or ``"velocity"``, see :mod:`meshdmp.dmp`); absent fields
    take the library defaults.
    """

    KIND: ClassVar[str] = "fit"
    MAX_BYTES: ClassVar[int] = MAX_FIT_REQUEST_BYTES
    demo: Demonstration = field(default_factory=lambda: Demonstration(builtin="figure8"))
    n_basis: int | None = None
    alpha: float | None = None
    name: str | None = None
    frame: str | None = None

    def fields(self) -> dict[str, Any]:
        return {"demo": self.demo.to_dict(), "n_basis": self.n_basis, "alpha": self.alpha,
                "name": self.name, "frame": self.frame}

    @classmethod
    def from_dict(cls, obj: dict[str, Any]) -> FitRequest:
        what = "fit request"
        return cls(
            demo=Demonstration.from_dict(_json.get(obj, "demo", "dict", what=what)),
            n_basis=_json.get(obj, "n_basis", "int", what=what, default=None, minimum=1,
                              maximum=500),
            alpha=_json.get(obj, "alpha", "number", what=what, default=None, minimum=1e-6,
                            maximum=1e4),
            name=_json.get(obj, "name", "str", what=what, default=None, max_len=MAX_NAME_LEN),
            frame=_frame(_json.get(obj, "frame", "str", what=what, default=None, max_len=16),
                         what),
        )


def _frame(frame: str | None, what: str) -> str | None:
    if frame not in (None, "centre", "velocity"):
        raise ProtocolError(f"{what}: 'frame' must be \"centre\" or \"velocity\", got "
                            f"{frame!r}")
    return frame


@dataclass(frozen=True, eq=False)
class CentrePath:
    """A moving centre: ``{"t": [...], "points": [[x, y, z], ...]}``.

    The centre at time ``t`` (s since the start of the rollout) is the piecewise-linear
    interpolation of ``points`` (m), held at the first/last point outside ``t``'s range.
    """

    t: np.ndarray
    points: np.ndarray

    def to_dict(self) -> dict[str, Any]:
        return {"t": np.asarray(self.t, float).tolist(),
                "points": np.asarray(self.points, float).tolist()}

    def __call__(self, time: float) -> np.ndarray:
        """Centre position (3,) at ``time`` seconds."""
        return np.array([np.interp(time, self.t, self.points[:, k]) for k in range(3)])

    @classmethod
    def from_dict(cls, obj: Any, what: str) -> CentrePath:
        what = f"{what} 'centre_path'"
        if not isinstance(obj, dict):
            raise ProtocolError(f"{what} must be an object {{\"t\": [...], \"points\": [...]}}")
        _json.check_fields(obj, {"t", "points"}, what=what)
        t = _json.array(obj, "t", None, what=what, max_rows=MAX_PATH_POINTS)
        points = _json.array(obj, "points", 3, what=what, max_rows=MAX_PATH_POINTS)
        if len(t) != len(points):
            raise ProtocolError(f"{what}: 't' has {len(t)} entries but 'points' has "
                                f"{len(points)}")
        if np.any(np.diff(t) <= 0):
            raise ProtocolError(f"{what}: 't' must be strictly increasing")
        return cls(t=t, points=points)


def _opt_point(v: np.ndarray | None) -> list[float] | None:
    return None if v is None else np.asarray(v, float).tolist()


@dataclass(frozen=True)
class ToolSpec:
    """A tool body for the clearance check of a plan (``"tool"`` of plan / stream requests).

    ``{"radius": 0.02, "length": 0.15, "tip_length": 0.01, "tolerance": 0.0002, "every": 10}``,
    every field optional (these defaults): a cylinder along the tool axis (z into the
    surface) with its end face at the set-point; interference of its first ``tip_length``
    with the mesh is gouging, of the rest (the shaft) a collision; ``tolerance`` (m) is the
    interference accepted as contact; every ``every``-th sample (and the last) is checked.
    Lengths in metres.
    """

    radius: float = 0.02
    length: float = 0.15
    tip_length: float = 0.01
    tolerance: float = 2e-4
    every: int = 10

    def to_dict(self) -> dict[str, Any]:
        return {"radius": self.radius, "length": self.length, "tip_length": self.tip_length,
                "tolerance": self.tolerance, "every": self.every}

    @classmethod
    def from_dict(cls, obj: Any, what: str) -> ToolSpec:
        what = f"{what} 'tool'"
        if not isinstance(obj, dict):
            raise ProtocolError(f"{what} must be an object such as {{\"radius\": 0.02}}")
        _json.check_fields(obj, set(cls().to_dict()), what=what)
        g = _json.get
        tool = cls(radius=g(obj, "radius", "number", what=what, default=0.02, minimum=1e-4,
                            maximum=1.0),
                   length=g(obj, "length", "number", what=what, default=0.15, minimum=1e-4,
                            maximum=10.0),
                   tip_length=g(obj, "tip_length", "number", what=what, default=0.01,
                                minimum=1e-5, maximum=10.0),
                   tolerance=g(obj, "tolerance", "number", what=what, default=2e-4,
                               minimum=0.0, maximum=0.1),
                   every=g(obj, "every", "int", what=what, default=10, minimum=1,
                           maximum=10_000))
        if tool.tip_length > tool.length:
            raise ProtocolError(f"{what}: 'tip_length' ({tool.tip_length:g} m) must not exceed "
                                f"'length' ({tool.length:g} m)")
        return tool


#: default crease turn limiter of a plan: 1 rad of tool turn per 10 mm travelled (rad/m)
DEFAULT_MAX_TOOL_CURVATURE = 100.0


def _limits(obj: Any, what: str) -> MotionLimits | None:
    """The ``limits`` object of a plan / stream request (absent fields: the defaults)."""
    if obj is None:
        return None
    what = f"{what} 'limits'"
    if not isinstance(obj, dict):
        raise ProtocolError(f"{what} must be an object such as {{\"max_speed\": 0.5}}")
    names = set(MotionLimits().to_dict())
    _json.check_fields(obj, names, what=what)
    values = {k: _json.get(obj, k, "number", what=what, default=None, minimum=1e-9,
                           maximum=1e6) for k in names}
    return MotionLimits(**{k: v for k, v in values.items() if v is not None})


@dataclass(frozen=True, eq=False)
class PlanRequest(Request):
    """Plan a trajectory (key ``meshdmp/v1/plan/{mesh}``).

    Fields: ``skill`` (id), optional ``start`` ``[x, y, z]`` (m; default: the skill's
    demonstrated start), ``centre`` ``[x, y, z]`` or ``centre_path``
    (:class:`CentrePath`; default: the skill's centre), ``duration`` (s, default 15),
    ``dt`` (s, default 0.001), ``period`` (s, default the demonstration's: the cycle
    period), ``orientation`` (bool, default true: include set-point quaternions), ``cutoff_hz`` (orientation low-pass, default 5), ``tool``
    (:class:`ToolSpec`: check the plan's tool clearance; default none, no check) and
    ``allow_gouge`` (bool, default false: a plan whose tool gouges or collides is refused
    with the error code ``gouging``), ``limits`` (:class:`~meshdmp.limits.MotionLimits`
    fields; default: the bridge's default limits), ``time_scaling`` (bool, default false:
    a plan over the limits is refused with the code ``limits``; true: its phase is slowed
    until it fits) and ``max_tool_curvature`` (rad of tool turn per metre travelled, the
    crease turn limiter; default :data:`DEFAULT_MAX_TOOL_CURVATURE`).
    """

    KIND: ClassVar[str] = "plan"
    MAX_BYTES: ClassVar[int] = MAX_PLAN_REQUEST_BYTES
    MAX_SAMPLES: ClassVar[int] = MAX_PLAN_SAMPLES
    skill: str = ""
    start: np.ndarray | None = None
    centre: np.ndarray | None = None
    centre_path: CentrePath | None = None
    duration: float = 15.0
    dt: float = 0.001
    orientation: bool = True
    cutoff_hz: float = 5.0
    tool: ToolSpec | None = None
    period: float | None = None
    allow_gouge: bool = False
    limits: MotionLimits | None = None
    time_scaling: bool = False
    max_tool_curvature: float = DEFAULT_MAX_TOOL_CURVATURE

    def fields(self) -> dict[str, Any]:
        return {"skill": self.skill, "start": _opt_point(self.start),
                "centre": _opt_point(self.centre),
                "centre_path": None if self.centre_path is None else self.centre_path.to_dict(),
                "duration": self.duration, "dt": self.dt, "orientation": self.orientation,
                "cutoff_hz": self.cutoff_hz,
                "tool": None if self.tool is None else self.tool.to_dict(),
                "allow_gouge": True if self.allow_gouge else None,  # sent only when set
                "period": self.period,
                "limits": None if self.limits is None else self.limits.to_dict(),
                "time_scaling": True if self.time_scaling else None,  # sent only when set
                "max_tool_curvature": self.max_tool_curvature}

    @property
    def n_samples(self) -> int:
        """Number of trajectory samples the request asks for."""
        return int(round(self.duration / self.dt)) + 1

    @classmethod
    def _common(cls, obj: dict[str, Any], what: str) -> dict[str, Any]:
        g = _json.get
        if obj.get("centre") is not None and obj.get("centre_path") is not None:
            raise ProtocolError(f"{what}: give 'centre' or 'centre_path', not both")
        path = obj.get("centre_path")
        return dict(
            skill=check_id(g(obj, "skill", "str", what=what), what="skill id"),
            start=_json.point(obj, "start", what=what, default=None),
            centre=_json.point(obj, "centre", what=what, default=None),
            centre_path=None if path is None else CentrePath.from_dict(path, what),
            duration=g(obj, "duration", "number", what=what, default=15.0, minimum=1e-3,
                       maximum=MAX_DURATION_S),
            orientation=g(obj, "orientation", "bool", what=what, default=True),
            cutoff_hz=g(obj, "cutoff_hz", "number", what=what, default=5.0, minimum=1e-3,
                        maximum=1e4),
            tool=None if obj.get("tool") is None else ToolSpec.from_dict(obj["tool"], what),
            allow_gouge=g(obj, "allow_gouge", "bool", what=what, default=False),
            period=g(obj, "period", "number", what=what, default=None, minimum=1e-2,
                     maximum=MAX_DURATION_S),
            limits=_limits(obj.get("limits"), what),
            time_scaling=g(obj, "time_scaling", "bool", what=what, default=False),
            max_tool_curvature=g(obj, "max_tool_curvature", "number", what=what,
                                 default=DEFAULT_MAX_TOOL_CURVATURE, minimum=1e-3,
                                 maximum=1e6),
        )

    @classmethod
    def from_dict(cls, obj: dict[str, Any]) -> PlanRequest:
        what = "plan request"
        req = cls(**cls._common(obj, what),
                  dt=_json.get(obj, "dt", "number", what=what, default=0.001, minimum=1e-4,
                               maximum=0.1))
        if req.n_samples > cls.MAX_SAMPLES:
            raise MessageTooLargeError(
                f"{what}: duration / dt = {req.n_samples} samples, over the limit of "
                f"{cls.MAX_SAMPLES}; plan a shorter duration or a larger dt (or use a stream)")
        return req


@dataclass(frozen=True, eq=False)
class StreamStartRequest(PlanRequest):
    """Start a set-point stream (key ``meshdmp/v1/streams/start/{mesh}``).

    The plan fields of :class:`PlanRequest` except ``dt`` (``1 / rate_hz``), plus:
    ``stream_id`` (``[A-Za-z0-9_-]{1,64}``; default: chosen by the server; choose it
    yourself to subscribe before starting), ``rate_hz`` (set-points per second, default
    1000), ``chunk_size`` (set-points per message, default 10), ``lead_s`` (how far ahead of
    play-out chunks are sent, default 0.05 s), ``delay_s`` (time between the reply and the
    first chunk, for late subscribers, default 0.2 s).
    """

    KIND: ClassVar[str] = "stream start"
    MAX_SAMPLES: ClassVar[int] = MAX_STREAM_SETPOINTS
    #: defaults of the stream fields (a server may configure its own)
    DEFAULTS: ClassVar[dict[str, float]] = {"rate_hz": 1000.0, "chunk_size": 10,
                                             "lead_s": 0.05, "delay_s": 0.2}
    stream_id: str | None = None
    rate_hz: float | None = None
    chunk_size: int | None = None
    lead_s: float | None = None
    delay_s: float | None = None

    def with_defaults(self, defaults: dict[str, Any] | None = None) -> StreamStartRequest:
        """A copy with absent stream fields set (``defaults`` over :attr:`DEFAULTS`)."""
        from dataclasses import replace

        values = {**self.DEFAULTS, **(defaults or {})}
        changes = {k: values[k] for k in self.DEFAULTS if getattr(self, k) is None}
        if "rate_hz" in changes:
            changes["dt"] = 1.0 / changes["rate_hz"]
        req = replace(self, **changes)
        req._check_size("stream start request")
        return req

    def _check_size(self, what: str) -> None:
        if self.n_samples > self.MAX_SAMPLES:
            raise MessageTooLargeError(
                f"{what}: duration * rate_hz = {self.n_samples} set-points, over the limit "
                f"of {self.MAX_SAMPLES}; stream a shorter duration or at a lower rate")

    def fields(self) -> dict[str, Any]:
        d = super().fields()
        del d["dt"]
        d.update(stream_id=self.stream_id, rate_hz=self.rate_hz, chunk_size=self.chunk_size,
                 lead_s=self.lead_s, delay_s=self.delay_s)
        return d

    @property
    def n_samples(self) -> int:
        """Number of set-points (``duration * rate_hz + 1``; default rate if unset)."""
        rate = self.rate_hz if self.rate_hz is not None else self.DEFAULTS["rate_hz"]
        return int(round(self.duration * rate)) + 1

    @classmethod
    def from_dict(cls, obj: dict[str, Any]) -> StreamStartRequest:
        what = "stream start request"
        g = _json.get
        sid = g(obj, "stream_id", "str", what=what, default=None)
        rate = g(obj, "rate_hz", "number", what=what, default=None, minimum=1.0,
                 maximum=10_000.0)
        req = cls(**cls._common(obj, what),
                  dt=1.0 / (rate or cls.DEFAULTS["rate_hz"]),
                  stream_id=None if sid is None else check_id(sid, what="stream id"),
                  rate_hz=rate,
                  chunk_size=g(obj, "chunk_size", "int", what=what, default=None, minimum=1,
                               maximum=MAX_CHUNK_RECORDS),
                  lead_s=g(obj, "lead_s", "number", what=what, default=None, minimum=0.0,
                           maximum=10.0),
                  delay_s=g(obj, "delay_s", "number", what=what, default=None, minimum=0.0,
                            maximum=10.0))
        req._check_size(what)
        return req

    def __post_init__(self) -> None:
        if not self.orientation:
            raise ProtocolError("stream start request: 'orientation' must be true (a "
                                "set-point stream always carries orientations); drop the "
                                "field")


@dataclass(frozen=True, eq=False)
class WarmupRequest(Request):
    """Admin: warm the geodesic cache (key ``meshdmp/v1/admin/warmup/{mesh}``).

    Fields: ``centres`` ``[[x, y, z], ...]`` and/or ``path`` ``[[x, y, z], ...]`` (a polyline
    warmed every ``spacing`` metres, default 2 % of the mesh diagonal); optional ``radius``
    (m, default: the cache's). At least one of ``centres`` or ``path``.
    """

    KIND: ClassVar[str] = "warm-up"
    MAX_BYTES: ClassVar[int] = MAX_PLAN_REQUEST_BYTES
    centres: np.ndarray | None = None
    path: np.ndarray | None = None
    spacing: float | None = None
    radius: float | None = None

    def fields(self) -> dict[str, Any]:
        return {"centres": _opt_point(self.centres), "path": _opt_point(self.path),
                "spacing": self.spacing, "radius": self.radius}

    @classmethod
    def from_dict(cls, obj: dict[str, Any]) -> WarmupRequest:
        what = "warm-up request"
        centres = _json.array(obj, "centres", 3, what=what, max_rows=MAX_WARM_CENTRES,
                              default=None)
        path = _json.array(obj, "path", 3, what=what, max_rows=MAX_PATH_POINTS, default=None)
        if centres is None and path is None:
            raise ProtocolError(f"{what}: give 'centres' (a list of [x, y, z]) or 'path' "
                                "(a polyline of [x, y, z])")
        return cls(centres=centres, path=path,
                   spacing=_json.get(obj, "spacing", "number", what=what, default=None,
                                     minimum=1e-9),
                   radius=_json.get(obj, "radius", "number", what=what, default=None,
                                    minimum=1e-9))


__all__ = [
    "BAD_REQUEST", "BUSY", "BUILTIN_DEMOS", "CLIENT_FAULT_CODES", "CentrePath",
    "DEFAULT_MAX_TOOL_CURVATURE", "Demonstration", "ERROR_CODES", "FitRequest", "GOUGING",
    "INTERNAL", "INVALID", "LIMITS",
    "MeshesRequest", "NOT_FOUND", "PROTOCOL_VERSION", "PlanRequest", "Request",
    "SkillDeleteRequest", "SkillGetRequest", "SkillRequest", "SkillsListRequest",
    "StreamStartRequest", "StreamStopRequest", "TOO_LARGE", "ToolSpec", "UNSUPPORTED_VERSION",
    "WarmupRequest", "decode_reply", "encode", "error_code", "error_reply", "error_reply_for",
    "limits_details", "ok_reply",
]
