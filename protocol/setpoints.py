"""Set-point streams: the binary chunk layout and the JSON stream control messages.

A stream ``{stream_id}`` uses two keys (see :mod:`meshdmp.protocol.keys`):

``meshdmp/v1/stream/{stream_id}/control``
    JSON (``application/json``): one :class:`StreamHeader` before the first
    chunk, one :class:`StreamEnd` after the last.
``meshdmp/v1/stream/{stream_id}/setpoints``
    Binary chunks (``application/octet-stream``), little-endian::

        chunk header, 32 bytes, struct "<4sHHQIIQ"
          0  magic         4s   b"MDSP"
          4  version       u16  1
          6  flags         u16  bit0 END: this chunk holds the stream's last set-point
          8  first_seq     u64  seq of the first record
         16  count         u32  number of records (1 .. MAX_CHUNK_RECORDS)
         20  record_size   u32  128
         24  send_time_ns  u64  sender's wall clock when sent (time.time_ns())
        then ``count`` records, 128 bytes each, struct "<QqI4x3d4d3d3d"
          0  seq           u64  0, 1, 2, ... without gaps over the stream
          8  t_ns          i64  planned play-out time, ns since the stream's start_time_ns
         16  flags         u32  bit0 hit_boundary, bit1 last set-point; others 0
         20  (padding)     4 bytes, zero
         24  position      3 x f64  x, y, z in metres, frame "world"
         48  orientation   4 x f64  unit quaternion x, y, z, w (Foxglove order)
         80  normal        3 x f64  unit outward surface normal
        104  velocity      3 x f64  m/s

Records inside a chunk have consecutive ``seq`` values (``first_seq + i``), so a
receiver detects a lost chunk as a jump in ``first_seq``.
"""

from __future__ import annotations

import struct
import time
from dataclasses import dataclass
from typing import Annotated, Any, Literal

import msgspec
import numpy as np
from msgspec import Meta

from meshdmp.errors import MessageTooLargeError, ProtocolError, UnsupportedVersionError

from . import codec
from .keys import ID_PATTERN

MAGIC = b"MDSP"
#: version of the binary chunk layout (same number as the JSON protocol version)
CHUNK_VERSION = 1

CHUNK_HEADER = struct.Struct("<4sHHQIIQ")
RECORD = struct.Struct("<QqI4x3d4d3d3d")
HEADER_SIZE = CHUNK_HEADER.size  # 32
RECORD_SIZE = RECORD.size        # 128

#: chunk header flag: this chunk holds the stream's last set-point
CHUNK_END = 0x1
#: record flag bits
HIT_BOUNDARY = 0x1
LAST_SETPOINT = 0x2
_CHUNK_FLAGS = CHUNK_END
_RECORD_FLAGS = HIT_BOUNDARY | LAST_SETPOINT

#: largest number of records in one chunk accepted by :func:`decode_chunk`
MAX_CHUNK_RECORDS = 1000
#: tolerance on the unit length of quaternions and normals
UNIT_TOLERANCE = 1e-6

#: numpy view of one record; ``np.frombuffer(body, SETPOINT_DTYPE)`` reads a chunk body
SETPOINT_DTYPE = np.dtype({
    "names": ["seq", "t_ns", "flags", "position", "orientation", "normal", "velocity"],
    "formats": ["<u8", "<i8", "<u4", ("<f8", 3), ("<f8", 4), ("<f8", 3), ("<f8", 3)],
    "offsets": [0, 8, 16, 24, 48, 80, 104],
    "itemsize": RECORD_SIZE,
})
assert SETPOINT_DTYPE.itemsize == RECORD.size == 128 and CHUNK_HEADER.size == 32


@dataclass(frozen=True)
class SetpointChunk:
    """One decoded chunk.

    Attributes
    ----------
    first_seq : int
        ``seq`` of ``records[0]``.
    send_time_ns : int
        Sender's ``time.time_ns()`` when the chunk was published.
    flags : int
        Chunk flags (:data:`CHUNK_END`).
    records : ndarray, shape (count,), dtype SETPOINT_DTYPE
        Read-only records; fields ``seq``, ``t_ns``, ``flags``, ``position`` (count, 3),
        ``orientation`` (count, 4) xyzw, ``normal`` (count, 3), ``velocity`` (count, 3).
    """

    first_seq: int
    send_time_ns: int
    flags: int
    records: np.ndarray

    @property
    def count(self) -> int:
        """Number of set-points in the chunk."""
        return int(self.records.shape[0])

    @property
    def end(self) -> bool:
        """True if this chunk holds the stream's last set-point."""
        return bool(self.flags & CHUNK_END)

    @property
    def seq(self) -> np.ndarray:
        """Sequence numbers, shape (count,), uint64."""
        return self.records["seq"]

    @property
    def t_ns(self) -> np.ndarray:
        """Planned play-out times, ns since stream start, shape (count,), int64."""
        return self.records["t_ns"]

    @property
    def positions(self) -> np.ndarray:
        """Positions in metres, shape (count, 3)."""
        return self.records["position"]

    @property
    def orientations(self) -> np.ndarray:
        """Unit quaternions x, y, z, w, shape (count, 4)."""
        return self.records["orientation"]

    @property
    def normals(self) -> np.ndarray:
        """Unit outward surface normals, shape (count, 3)."""
        return self.records["normal"]

    @property
    def velocities(self) -> np.ndarray:
        """Velocities in m/s, shape (count, 3)."""
        return self.records["velocity"]

    @property
    def hit_boundary(self) -> np.ndarray:
        """Per set-point: the walk on the surface was stopped by a mesh boundary."""
        hit: np.ndarray = (self.records["flags"] & HIT_BOUNDARY).astype(bool)
        return hit


def setpoint_records(first_seq: int, t_ns: Any, positions: Any, orientations: Any,
                     normals: Any, velocities: Any, hit_boundary: Any = None,
                     last: bool = False) -> np.ndarray:
    """Pack set-points into records, ready for :func:`encode_chunk` (slice them into chunks).

    Parameters
    ----------
    first_seq : int
        ``seq`` of the first set-point; the others follow without gaps.
    t_ns : array_like of int, shape (n,)
        Planned play-out times, ns since stream start.
    positions : array_like, shape (n, 3)
        Metres, world frame.
    orientations : array_like, shape (n, 4)
        Unit quaternions x, y, z, w.
    normals : array_like, shape (n, 3)
        Unit outward surface normals.
    velocities : array_like, shape (n, 3)
        m/s.
    hit_boundary : array_like of bool, shape (n,), optional
        Sets flag bit0 per set-point.
    last : bool
        Set flag bit1 on the final record (the stream's last set-point).

    Returns
    -------
    ndarray, shape (n,), dtype SETPOINT_DTYPE
    """
    if type(first_seq) is not int and not isinstance(first_seq, np.integer):
        raise ProtocolError(f"first_seq must be an integer, got {type(first_seq).__name__}")
    if first_seq < 0:
        raise ProtocolError(f"first_seq must be >= 0, got {first_seq}")
    t = np.asarray(t_ns)
    if t.ndim != 1:
        raise ProtocolError(f"t_ns must have shape (n,), got {t.shape}")
    n = t.shape[0]
    if not np.issubdtype(t.dtype, np.integer):
        raise ProtocolError(f"t_ns must be integers (ns), got dtype {t.dtype}")
    _check_seq_range(first_seq, n)
    rec = np.zeros(n, SETPOINT_DTYPE)
    rec["seq"] = np.arange(first_seq, first_seq + n, dtype=np.uint64)
    rec["t_ns"] = t
    for name, value, width in (("position", positions, 3), ("orientation", orientations, 4),
                               ("normal", normals, 3), ("velocity", velocities, 3)):
        arr = np.asarray(value, dtype=np.float64)
        if arr.shape != (n, width):
            raise ProtocolError(f"{name}s must have shape ({n}, {width}), got {arr.shape}")
        rec[name] = arr
    flags = np.zeros(n, np.uint32)
    if hit_boundary is not None:
        hb = np.asarray(hit_boundary, dtype=bool)
        if hb.shape != (n,):
            raise ProtocolError(f"hit_boundary must have shape ({n},), got {hb.shape}")
        flags[hb] |= HIT_BOUNDARY
    if last and n:
        flags[-1] |= LAST_SETPOINT
    rec["flags"] = flags
    _check_records(rec, first_seq)
    return rec


def encode_chunk(records: np.ndarray, *, send_time_ns: int | None = None,
                 end: bool | None = None) -> bytes:
    """Encode records (a slice of :func:`setpoint_records`) as one chunk payload.

    Parameters
    ----------
    records : ndarray, shape (count,), dtype SETPOINT_DTYPE
        1 to :data:`MAX_CHUNK_RECORDS` records with consecutive ``seq``.
    send_time_ns : int, optional
        Defaults to ``time.time_ns()`` now (call this right before publishing).
    end : bool, optional
        Set the chunk's END flag; defaults to whether the last record has the
        "last set-point" flag.

    Returns
    -------
    bytes
        ``32 + 128 * count`` bytes.
    """
    if not isinstance(records, np.ndarray) or records.dtype != SETPOINT_DTYPE:
        raise ProtocolError("records must be a numpy array of SETPOINT_DTYPE "
                            "(build them with setpoint_records)")
    if records.ndim != 1 or not 1 <= records.shape[0] <= MAX_CHUNK_RECORDS:
        raise ProtocolError(f"a chunk holds 1 to {MAX_CHUNK_RECORDS} records, got shape "
                            f"{records.shape}")
    first_seq = int(records["seq"][0])
    if np.any(records["seq"] != np.arange(first_seq, first_seq + len(records),
                                          dtype=np.uint64)):
        raise ProtocolError("records in a chunk must have consecutive seq values")
    if end is None:
        end = bool(records["flags"][-1] & LAST_SETPOINT)
    if send_time_ns is None:
        send_time_ns = time.time_ns()
    header = CHUNK_HEADER.pack(MAGIC, CHUNK_VERSION, CHUNK_END if end else 0, first_seq,
                               len(records), RECORD_SIZE, send_time_ns)
    return header + np.ascontiguousarray(records).tobytes()


def decode_chunk(payload: bytes | bytearray | memoryview) -> SetpointChunk:
    """Decode and validate one chunk payload.

    Raises
    ------
    ProtocolError
        Naming the offending field: short or oversized payload, bad ``magic``, unknown
        ``version``, ``record_size`` other than 128, ``count`` not matching the length,
        non-consecutive ``seq``, unknown flag bits, non-finite values, quaternions or
        normals that are not unit length.
    """
    buf = bytes(payload)
    if len(buf) < HEADER_SIZE:
        raise ProtocolError(f"set-point chunk: payload is {len(buf)} bytes, shorter than the "
                            f"{HEADER_SIZE}-byte chunk header")
    magic, version, flags, first_seq, count, record_size, send_time_ns = \
        CHUNK_HEADER.unpack_from(buf, 0)
    if magic != MAGIC:
        raise ProtocolError(f"set-point chunk: field 'magic' is {magic!r}, expected {MAGIC!r} "
                            "(not a MeshDMP set-point chunk)")
    if version != CHUNK_VERSION:
        raise UnsupportedVersionError(f"set-point chunk: unsupported field 'version' {version}; this "
                            f"side speaks version {CHUNK_VERSION}")
    if flags & ~_CHUNK_FLAGS:
        raise ProtocolError(f"set-point chunk: field 'flags' = {flags:#x} has reserved bits "
                            "set (only bit0 END is defined in version 1)")
    if record_size != RECORD_SIZE:
        raise ProtocolError(f"set-point chunk: field 'record_size' is {record_size}, expected "
                            f"{RECORD_SIZE}")
    if not 1 <= count <= MAX_CHUNK_RECORDS:
        error = MessageTooLargeError if count else ProtocolError
        raise error(f"set-point chunk: field 'count' is {count}, expected 1 to "
                            f"{MAX_CHUNK_RECORDS}")
    expected = HEADER_SIZE + count * RECORD_SIZE
    if len(buf) != expected:
        raise ProtocolError(f"set-point chunk: payload is {len(buf)} bytes but field 'count' "
                            f"= {count} needs {expected} bytes (truncated or padded)")
    records = np.frombuffer(buf, SETPOINT_DTYPE, count=count, offset=HEADER_SIZE)
    _check_records(records, first_seq, prefix="set-point chunk: ")
    if bool(flags & CHUNK_END) != bool(records["flags"][-1] & LAST_SETPOINT):
        raise ProtocolError("set-point chunk: field 'flags' END bit disagrees with the last "
                            "record's 'last set-point' flag")
    return SetpointChunk(first_seq=int(first_seq), send_time_ns=int(send_time_ns),
                         flags=int(flags), records=records)


def _check_seq_range(first_seq: int, n: int, prefix: str = "") -> None:
    """``first_seq .. first_seq + n - 1`` must fit the u64 ``seq`` field."""
    if n and int(first_seq) + n - 1 > _MAX_SEQ:
        raise ProtocolError(f"{prefix}field 'first_seq' {int(first_seq)} + {n} records overflows the "
                            "u64 seq field")


#: the largest value of the u64 ``seq`` field
_MAX_SEQ = 2**64 - 1


def _check_records(rec: np.ndarray, first_seq: int, prefix: str = "") -> None:
    n = rec.shape[0]
    _check_seq_range(first_seq, n, prefix)
    seq = rec["seq"]
    bad = np.flatnonzero(seq != np.arange(first_seq, first_seq + n, dtype=np.uint64))
    if bad.size:
        i = int(bad[0])
        raise ProtocolError(f"{prefix}record {i}: field 'seq' is {int(seq[i])}, expected "
                            f"{first_seq + i} (records must be consecutive)")
    bad = np.flatnonzero(rec["flags"] & ~np.uint32(_RECORD_FLAGS))
    if bad.size:
        i = int(bad[0])
        raise ProtocolError(f"{prefix}record {i}: field 'flags' = {int(rec['flags'][i]):#x} "
                            "has reserved bits set (bit0 hit_boundary, bit1 last only)")
    last = np.flatnonzero(rec["flags"][:-1] & LAST_SETPOINT)
    if last.size:
        raise ProtocolError(f"{prefix}record {int(last[0])}: 'last set-point' flag set on a "
                            "record that is not the last of its chunk")
    for name in ("position", "orientation", "normal", "velocity"):
        finite = np.isfinite(rec[name]).all(axis=1)
        if not finite.all():
            i = int(np.flatnonzero(~finite)[0])
            raise ProtocolError(f"{prefix}record {i}: field {name!r} is not finite")
    for name in ("orientation", "normal"):
        with np.errstate(over="ignore"):  # huge components: norm inf, refused below
            norm = np.linalg.norm(rec[name], axis=1)
        err = np.abs(norm - 1.0)
        if n and err.max() > UNIT_TOLERANCE:
            i = int(np.argmax(err))
            raise ProtocolError(f"{prefix}record {i}: field {name!r} has length "
                                f"{float(norm[i]):.9g}, expected unit length within "
                                f"{UNIT_TOLERANCE}")


# -- control messages (JSON) --------------------------------------------------------------------

#: largest stream control message accepted, bytes
MAX_CONTROL_BYTES = 64 * 1024

END_REASONS = ("completed", "stopped", "error")
#: why a stream ended (``StreamEnd.reason``)
EndReason = Literal["completed", "stopped", "error"]

#: a name carried in a control message (mesh, skill, server, frame)
_Name = Annotated[str, Meta(max_length=256)]
_Count = Annotated[int, Meta(ge=0)]


class StreamHeader(msgspec.Struct, tag_field="type", tag="header", frozen=True):
    """First message on ``.../control``: what the stream is and how it is timed.

    Decoding ignores fields it does not know (later servers may add some).

    Attributes
    ----------
    stream_id : str
        ``[A-Za-z0-9_-]{1,64}``.
    rate_hz : float
        Set-point rate (play-out), Hz; consecutive ``t_ns`` differ by ``1e9 / rate_hz``.
    chunk_size : int
        Set-points per chunk (the last chunk may hold fewer).
    n_setpoints : int
        Total set-points the stream will carry (seq 0 .. n_setpoints - 1).
    start_time_ns : int
        Sender's wall clock (``time.time_ns()``) of ``t_ns = 0``.
    mesh : str
        Name of the mesh the trajectory lies on.
    skill : str
        Id of the skill that produced it.
    frame_id : str
        Coordinate frame of positions/normals/velocities (always ``"world"``).
    lead_ns : int
        How far ahead of play-out each chunk is sent: chunk ``k`` is scheduled for
        ``start_time_ns + t_ns[first record] - lead_ns``.
    server : str
        Id of the server sending the stream (its liveliness token is
        ``meshdmp/v1/servers/{server}``: watch it to notice the server going away).
    mesh_hash : str
        Content hash of the mesh the stream was planned on (``"sha256:<hex>"``,
        :func:`meshdmp.protocol.binary_parts.mesh_hash`; ``""`` from older servers): a
        robot-side bridge compares it with its own copy of the part.
    version : int
        The protocol version (checked on decoding before anything else).
    """

    stream_id: Annotated[str, Meta(pattern=ID_PATTERN)]
    rate_hz: Annotated[float, Meta(ge=1e-3, le=1e5)]
    chunk_size: Annotated[int, Meta(ge=1, le=MAX_CHUNK_RECORDS)]
    n_setpoints: _Count
    start_time_ns: _Count
    mesh: _Name
    skill: _Name
    frame_id: _Name = "world"
    lead_ns: _Count = 0
    server: _Name = ""
    mesh_hash: _Name = ""
    version: int = codec.PROTOCOL_VERSION

    def to_dict(self) -> dict[str, Any]:
        """The JSON object (with ``"version"`` and ``"type": "header"``)."""
        return codec.to_builtins(self)

    def encode(self) -> bytes:
        """UTF-8 JSON payload for ``.../control``."""
        return codec.encode(self)

    @classmethod
    def from_dict(cls, obj: dict[str, Any]) -> StreamHeader:
        """Validate a decoded JSON object (extra fields are ignored)."""
        return codec.convert(obj, cls, what="stream header")


class StreamEnd(msgspec.Struct, tag_field="type", tag="end", frozen=True):
    """Last message on ``.../control``.

    Attributes
    ----------
    last_seq : int
        ``seq`` of the last set-point sent, or -1 if none was sent.
    reason : {"completed", "stopped", "error"}
        Why the stream ended: all set-points sent, a stop request, or a server fault.
    message : str
        Human-readable detail (empty when completed).
    stream_id, server : str
        The stream and its server, as in the header (empty: not given; a receiver
        refuses an end naming another stream or server).
    version : int
        The protocol version.
    """

    last_seq: Annotated[int, Meta(ge=-1)]
    reason: EndReason = "completed"
    message: Annotated[str, Meta(max_length=4096)] = ""
    stream_id: _Name = ""
    server: _Name = ""
    version: int = codec.PROTOCOL_VERSION

    def to_dict(self) -> dict[str, Any]:
        """The JSON object (with ``"version"`` and ``"type": "end"``)."""
        return codec.to_builtins(self)

    def encode(self) -> bytes:
        """UTF-8 JSON payload for ``.../control``."""
        return codec.encode(self)

    @classmethod
    def from_dict(cls, obj: dict[str, Any]) -> StreamEnd:
        """Validate a decoded JSON object (extra fields are ignored)."""
        return codec.convert(obj, cls, what="stream end")


#: what a bridge is doing (``BridgeState.state``)
BRIDGE_STATES = ("wait", "approach", "play", "stop", "hold", "done")

_Vector = Annotated[list[float], Meta(min_length=3, max_length=3)]
_Quaternion = Annotated[list[float], Meta(min_length=4, max_length=4)]


class BridgeState(msgspec.Struct, tag_field="type", tag="bridge_state", frozen=True):
    """What the robot-side bridge following a stream reports on ``.../bridge`` (JSON).

    Published a few tens of times per second from the bridge's start (so its
    ``limits`` are known before the stream starts) and once more, ``final``, with the
    outcome and the complete counts when its run has ended. Decoding ignores fields it
    does not know.

    Attributes
    ----------
    stream_id : str
    state : str
        One of :data:`BRIDGE_STATES`.
    outcome : str
        The run's outcome once ``state`` is ``done`` (``completed``, ``rejected``,
        ``underrun``, ``source_lost``, ...; see ``BridgeReport``), else ``""``.
    message : str
        What the outcome means.
    final : bool
        The last message of the run: counts are complete.
    t : float
        Bridge time (s since its loop started).
    received, accepted, played, duplicates, missing, control_refused : int
        Set-points received, accepted (validated), played out (ticks following the
        stream), dropped as duplicates, missing between accepted ones; control messages
        refused.
    rejected : dict
        Reason -> count of rejected set-points.
    position, orientation : list of float or None
        The followed pose (the robot's, ``world``; x y z w), None when unknown.
    limits : dict
        The bridge's set-point limits (``meshdmp.limits.MotionLimits`` fields, SI).
    version : int
        The protocol version.
    """

    stream_id: Annotated[str, Meta(pattern=ID_PATTERN)]
    state: Literal["wait", "approach", "play", "stop", "hold", "done"]
    outcome: Annotated[str, Meta(max_length=64)] = ""
    message: Annotated[str, Meta(max_length=4096)] = ""
    final: bool = False
    t: float = 0.0
    received: _Count = 0
    accepted: _Count = 0
    played: _Count = 0
    duplicates: _Count = 0
    missing: _Count = 0
    control_refused: _Count = 0
    rejected: dict[str, _Count] = msgspec.field(default_factory=dict)
    position: _Vector | None = None
    orientation: _Quaternion | None = None
    limits: dict[str, float | None] = msgspec.field(default_factory=dict)
    version: int = codec.PROTOCOL_VERSION

    @property
    def rejected_total(self) -> int:
        return sum(self.rejected.values())

    def to_dict(self) -> dict[str, Any]:
        """The JSON object (with ``"version"`` and ``"type": "bridge_state"``)."""
        return codec.to_builtins(self)

    def encode(self) -> bytes:
        """UTF-8 JSON payload for ``.../bridge``."""
        return codec.encode(self)

    @classmethod
    def from_dict(cls, obj: dict[str, Any]) -> BridgeState:
        """Validate a decoded JSON object (extra fields are ignored)."""
        return codec.convert(obj, cls, what="bridge state")


_BRIDGE_STATE = msgspec.json.Decoder(BridgeState)
_CONTROL = msgspec.json.Decoder(StreamHeader | StreamEnd)


def decode_bridge_state(payload: codec.Payload) -> BridgeState:
    """Decode a ``.../bridge`` payload into a :class:`BridgeState`."""
    return codec.decode(payload, _BRIDGE_STATE, what="bridge state",
                        max_bytes=MAX_CONTROL_BYTES)


def decode_control(payload: codec.Payload) -> StreamHeader | StreamEnd:
    """Decode a ``.../control`` payload into a :class:`StreamHeader` or :class:`StreamEnd`
    (by its ``"type"``: ``"header"`` or ``"end"``)."""
    return codec.decode(payload, _CONTROL, what="stream control message",
                        max_bytes=MAX_CONTROL_BYTES)


__all__ = [
    "BRIDGE_STATES", "BridgeState", "END_REASONS", "EndReason", "MAX_CONTROL_BYTES",
    "decode_bridge_state",
    "CHUNK_END", "CHUNK_HEADER", "HEADER_SIZE", "HIT_BOUNDARY", "LAST_SETPOINT", "MAGIC",
    "MAX_CHUNK_RECORDS", "RECORD", "RECORD_SIZE", "SETPOINT_DTYPE", "SetpointChunk",
    "StreamEnd", "StreamHeader", "decode_chunk", "decode_control", "encode_chunk",
    "setpoint_records",
]
