"""The fields requests are made of: limits, field types, checks, and the nested objects.

A request (:mod:`meshdmp.protocol.messages`) is a :class:`msgspec.Struct` whose annotations
are its wire schema; the types here say what a field may hold on the wire (:data:`Id`,
:data:`Bound`, :data:`Limits`; arrays as JSON arrays of numbers, held as float64 numpy
arrays by :func:`hold_array`), the checks what a type cannot state (entry counts, whose
refusal is ``too_large``; increasing times), each refusal naming the field's JSON path.
The objects a request nests: :class:`Demonstration` (of a fit), :class:`CentrePath` and
:class:`ToolSpec` (of a plan or a stream).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Annotated, Any, Literal

import msgspec
import numpy as np
from msgspec import Meta
from numpy.typing import NDArray

from meshdmp.errors import MessageTooLargeError, ProtocolError
from meshdmp.limits import MotionLimits

from . import codec
from .codec import XYZ, Coord
from .keys import ID_PATTERN

__all__ = [
    "BUILTIN_DEMOS", "BUILTIN_PERIOD", "Bound", "CentrePath", "Demonstration", "Id", "Limits",
    "MAX_DEMO_SAMPLES", "MAX_DURATION_S", "MAX_FIT_REQUEST_BYTES", "MAX_NAME_LEN",
    "MAX_PATH_POINTS", "MAX_PLAN_REQUEST_BYTES", "MAX_PLAN_SAMPLES", "MAX_SMALL_REQUEST_BYTES",
    "MAX_STREAM_SETPOINTS", "MAX_WARM_CENTRES", "MIN_DEMO_SAMPLES", "PLAN_PART_SAMPLES",
    "ToolSpec", "WireObject", "check_count", "check_increasing", "check_series", "hold_array",
    "refuse",
]

# -- limits (documented in protocol/README.md; enforced by the decoders) ------------------------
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

if TYPE_CHECKING:  # what a message holds: float64 numpy arrays (see hold_array), MotionLimits ...
    Times = NDArray[np.float64]    # (n,)
    Points = NDArray[np.float64]   # (n, 3)
    Point = NDArray[np.float64]    # (3,)
    LimitsField = MotionLimits
else:  # ... decoded (and checked by msgspec) from these wire shapes: JSON arrays of numbers
    Times = list[Coord]
    Points = list[XYZ]
    Point = XYZ
    LimitsField = Limits


def hold_array(obj: msgspec.Struct, name: str, width: int = 0) -> None:
    """Hold an array field of ``obj`` as a float64 numpy array (``(n, width)`` rows if
    ``width``); it arrives as JSON lists from the decoder or as arrays from Python code."""
    value = getattr(obj, name)
    if value is not None:
        arr = np.asarray(value, dtype=np.float64)
        if width and arr.size == 0:
            arr = arr.reshape(0, width)
        msgspec.structs.force_setattr(obj, name, arr)


def refuse(what: str, path: str, text: str, error: type[ProtocolError] = ProtocolError) -> None:
    raise error(f"{what}: {text} - at `{path}`")


def check_count(what: str, path: str, n: int, *, maximum: int, minimum: int = 1) -> None:
    """An array's entry count: over ``maximum`` is ``too_large``, under ``minimum`` bad."""
    if n > maximum:
        refuse(what, path, f"{n} entries, over the limit of {maximum}", MessageTooLargeError)
    if n < minimum:
        refuse(what, path, f"{n} entries, at least {minimum} needed")


def check_increasing(what: str, path: str, t: NDArray[np.float64]) -> None:
    steps = np.diff(t)
    if np.any(steps <= 0):
        i = int(np.flatnonzero(steps <= 0)[0])
        refuse(what, path, f"times must be strictly increasing; t[{i + 1}] = {t[i + 1]} <= "
                            f"t[{i}] = {t[i]}")

def check_series(what: str, path: str, t: NDArray[np.float64], name: str,
                 values: NDArray[np.float64], *, maximum: int, minimum: int = 1,
                 unit: str = "entries", advice: str = "") -> None:
    """A time series ``{"t": [...], name: [...]}`` at ``path``: entry counts (as
    :func:`check_count`), one time per value, times strictly increasing."""
    check_count(what, f"{path}.t", len(t), maximum=maximum, minimum=minimum)
    check_count(what, f"{path}.{name}", len(values), maximum=maximum, minimum=minimum)
    if len(t) != len(values):
        refuse(what, path, f"`t` has {len(t)} {unit} but `{name}` has {len(values)}{advice}")
    check_increasing(what, f"{path}.t", t)


class WireObject(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    """Base of a request and of the objects it nests: strict (unknown fields refused) and
    frozen; :meth:`to_dict` gives its JSON object."""

    def to_dict(self) -> dict[str, Any]:
        """The JSON object of this message."""
        return codec.to_builtins(self)


# -- the nested objects ---------------------------------------------------------------------------

BUILTIN_DEMOS = ("figure8",)
#: period of a built-in demonstration when the request gives none, s
BUILTIN_PERIOD = 2.0


class Demonstration(WireObject, frozen=True, kw_only=True, omit_defaults=True, eq=False):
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
        hold_array(self, "t")
        hold_array(self, "positions", 3)
        hold_array(self, "centre")

    @property
    def builtin_period(self) -> float:
        """The period of a built-in demonstration (s)."""
        return BUILTIN_PERIOD if self.period is None else float(self.period)

    def check(self, what: str, path: str = "$.demo") -> None:
        """Recorded or built-in, not both; sample counts; one time per position."""
        if self.builtin is not None:
            for name in ("t", "positions"):
                if getattr(self, name) is not None:
                    refuse(what, path, f"field `{name}` is for a recorded demonstration, "
                                        f"not with `builtin`")
            if self.builtin_period < 0.01:
                refuse(what, f"{path}.period", f"a built-in period is at least 0.01 s, got "
                                                f"{self.builtin_period:g}")
            n = self.builtin_period / self.dt
            if n > MAX_DEMO_SAMPLES:
                refuse(what, path, f"period / dt = {n:.0f} samples, over the limit of "
                                    f"{MAX_DEMO_SAMPLES}", MessageTooLargeError)
            if n < MIN_DEMO_SAMPLES:
                refuse(what, path, f"period / dt = {n:.1f} samples, at least "
                                    f"{MIN_DEMO_SAMPLES} needed")
            return
        given = [n for n, v in (("dt", self.dt != 0.001), ("amplitude", self.amplitude),
                                ("centre", self.centre)) if v is not None and v is not False]
        if given:
            refuse(what, path, f"field `{given[0]}` is for a built-in demonstration "
                                "(`builtin`), not a recorded one")
        if self.t is None or self.positions is None:
            missing = "t" if self.t is None else "positions"
            refuse(what, path, f"Object missing required field `{missing}` (a recorded "
                                "demonstration: `t` and `positions`; or `builtin`)")
            return
        check_series(what, path, self.t, "positions", self.positions, maximum=MAX_DEMO_SAMPLES,
                     minimum=MIN_DEMO_SAMPLES, unit="samples", advice="; give one time per position")


class CentrePath(WireObject, frozen=True, eq=False):
    """A moving centre: ``{"t": [...], "points": [[x, y, z], ...]}``.

    The centre at time ``t`` (s since the start of the rollout) is the piecewise-linear
    interpolation of ``points`` (m), held at the first/last point outside ``t``'s range.
    ``t`` (k,) and ``points`` (k, 3) are held as float64 arrays.
    """

    t: Times
    points: Points

    def __post_init__(self) -> None:
        hold_array(self, "t")
        hold_array(self, "points", 3)

    def __call__(self, time: float) -> NDArray[np.float64]:
        """Centre position (3,) at ``time`` seconds."""
        return np.array([np.interp(time, self.t, self.points[:, k]) for k in range(3)])

    def check(self, what: str, path: str = "$.centre_path") -> None:
        """At most MAX_PATH_POINTS points, one time each, times strictly increasing."""
        check_series(what, path, self.t, "points", self.points, maximum=MAX_PATH_POINTS)


class ToolSpec(WireObject, frozen=True, kw_only=True):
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

    def check(self, what: str, path: str = "$.tool") -> None:
        """``tip_length`` within ``length``."""
        if self.tip_length > self.length:
            refuse(what, path, f"`tip_length` ({self.tip_length:g} m) must not exceed "
                                f"`length` ({self.length:g} m)")

    @classmethod
    def from_dict(cls, obj: Any, what: str) -> ToolSpec:
        """Validate a tool given as a dict (e.g. to :meth:`Client.plan`)."""
        tool = codec.convert(obj, cls, what=f"{what} 'tool'")
        tool.check(what, "$")
        return tool
