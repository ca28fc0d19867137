"""Binary reply parts: a plan's samples and a served mesh's geometry (little-endian).

Both layouts sit beside the set-point chunk (:mod:`meshdmp.protocol.setpoints`): the same
32-byte header shape (``struct "<4sHHQIIQ"``: magic, version, flags, two counts, the record
size, one more count), then fixed-size little-endian records that ``numpy.frombuffer``
reads with one dtype. Every binary part travels as its own zenoh reply, Encoding
``application/octet-stream``, on the query's key; the JSON reply of the same query
(``application/json``) keeps everything that is not a per-sample array. The layouts are
documented in ``protocol/README.md`` (plan, "binary parts"; mesh geometry).

Plan part (``"encoding": "binary"`` in a plan request)::

    header, 32 bytes, struct "<4sHHQIIQ"
      0  magic         4s   b"MDPL"
      4  version       u16  1
      6  flags         u16  bit0 LAST: holds sample n-1; bit1 ORIENTATIONS present;
                            bit2 CENTRES present; other bits 0
      8  first         u64  index of the part's first sample (the JSON parts' ``offset``)
     16  count         u32  samples in this part, 1 .. MAX_PLAN_PART_SAMPLES
     20  record_size   u32  144
     24  n             u64  samples of the whole plan
    then ``count`` records, 144 bytes each, struct "<dI4x3d4d3d3d3d"
      0  t             f64  s since the start of the plan
      8  flags         u32  bit0 hit_boundary; other bits 0
     12  (padding)     4 bytes, zero
     16  position      3 x f64  m, frame "world"
     40  orientation   4 x f64  unit quaternion x, y, z, w (NaN without ORIENTATIONS)
     72  normal        3 x f64  unit outward normal (the smooth normal field)
     96  velocity      3 x f64  m/s
    120  centre        3 x f64  m, the rhythm's centre (NaN without CENTRES)

Mesh geometry (reply of ``meshdmp/v1/geometry/{mesh}``)::

    header, 32 bytes, struct "<4sHHQIIQ"
      0  magic         4s   b"MDMG"
      4  version       u16  1
      6  flags         u16  0
      8  n_vertices    u64
     16  n_faces       u32
     20  record_size   u32  24 (one vertex: 3 x f64)
     24  reserved      u64  0
    then n_vertices x 3 f64 (x, y, z in metres), then n_faces x 3 u32 (vertex indices,
    counter-clockwise seen from outside).

The mesh's content hash (:func:`mesh_hash`) is ``"sha256:"`` + the hex SHA-256 of the
bytes after the geometry header (vertices then faces, exactly as above): a receiver checks
its geometry against the hash by hashing what it received, and a robot-side bridge hashes
its own copy of the part the same way.
"""

from __future__ import annotations

import hashlib
import struct
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from meshdmp.errors import MessageTooLargeError, ProtocolError, UnsupportedVersionError

#: the header shape shared with the set-point chunk
HEADER = struct.Struct("<4sHHQIIQ")
HEADER_SIZE = HEADER.size  # 32
#: version of the binary part layouts (same number as the JSON protocol version)
BINARY_VERSION = 1

PLAN_MAGIC = b"MDPL"
PLAN_RECORD = struct.Struct("<dI4x3d4d3d3d3d")
PLAN_RECORD_SIZE = PLAN_RECORD.size  # 144
#: plan part header flags
PART_LAST = 0x1
PART_ORIENTATIONS = 0x2
PART_CENTRES = 0x4
_PART_FLAGS = PART_LAST | PART_ORIENTATIONS | PART_CENTRES
#: record flag: the walk was stopped by a mesh boundary
HIT_BOUNDARY = 0x1
#: samples per binary plan part (the last may hold fewer): 1.44 MB per reply
PLAN_PART_SAMPLES = 10_000
#: largest part :func:`decode_plan_part` accepts
MAX_PLAN_PART_SAMPLES = 10_000

#: numpy view of one plan record; ``np.frombuffer(body, PLAN_DTYPE)`` reads a part's body
PLAN_DTYPE = np.dtype({
    "names": ["t", "flags", "position", "orientation", "normal", "velocity", "centre"],
    "formats": ["<f8", "<u4", ("<f8", 3), ("<f8", 4), ("<f8", 3), ("<f8", 3), ("<f8", 3)],
    "offsets": [0, 8, 16, 40, 72, 96, 120],
    "itemsize": PLAN_RECORD_SIZE,
})
assert PLAN_DTYPE.itemsize == PLAN_RECORD.size == 144 and HEADER_SIZE == 32

GEOMETRY_MAGIC = b"MDMG"
VERTEX_SIZE = 24


def encode_plan_parts(t: Any, positions: Any, orientations: Any, normals: Any,
                      velocities: Any, hit_boundary: Any, centres: Any = None,
                      part_samples: int = PLAN_PART_SAMPLES) -> list[bytes]:
    """A plan's samples as binary parts of at most ``part_samples`` records.

    Parameters
    ----------
    t : array_like, shape (n,)
        s. ``positions``, ``normals``, ``velocities``: (n, 3); ``orientations``: (n, 4) xyzw
        or None; ``hit_boundary``: (n,) bool; ``centres``: (n, 3) or None.

    Returns
    -------
    list of bytes
        ``ceil(n / part_samples)`` payloads, ``32 + 144 * count`` bytes each.
    """
    t = np.asarray(t, dtype=np.float64)
    n = len(t)
    if n == 0:
        raise ProtocolError("a binary plan needs at least one sample")
    if not 1 <= part_samples <= MAX_PLAN_PART_SAMPLES:
        raise ProtocolError(f"part_samples must be 1..{MAX_PLAN_PART_SAMPLES}")
    rec = np.zeros(n, PLAN_DTYPE)
    rec["t"] = t
    flags = 0
    for name, value, width in (("position", positions, 3), ("orientation", orientations, 4),
                               ("normal", normals, 3), ("velocity", velocities, 3),
                               ("centre", centres, 3)):
        if value is None:
            rec[name] = np.nan
            continue
        arr = np.asarray(value, dtype=np.float64)
        if arr.shape != (n, width):
            raise ProtocolError(f"{name}s must have shape ({n}, {width}), got {arr.shape}")
        rec[name] = arr
    if orientations is not None:
        flags |= PART_ORIENTATIONS
    if centres is not None:
        flags |= PART_CENTRES
    rec["flags"] = np.where(np.asarray(hit_boundary, dtype=bool), HIT_BOUNDARY, 0)
    out = []
    for first in range(0, n, part_samples):
        body = rec[first:first + part_samples]
        last = PART_LAST if first + len(body) == n else 0
        out.append(HEADER.pack(PLAN_MAGIC, BINARY_VERSION, flags | last, first, len(body),
                               PLAN_RECORD_SIZE, n) + body.tobytes())
    return out


@dataclass(frozen=True)
class PlanPart:
    """One decoded binary plan part: ``records[i]`` is sample ``first + i`` of ``n``
    (read-only, dtype :data:`PLAN_DTYPE`)."""

    first: int
    n: int
    flags: int
    records: np.ndarray

    @property
    def orientations(self) -> bool:
        return bool(self.flags & PART_ORIENTATIONS)

    @property
    def centres(self) -> bool:
        return bool(self.flags & PART_CENTRES)


def is_binary_part(payload: bytes | bytearray | memoryview) -> bool:
    """Whether a reply payload is one of this module's binary parts (by its magic)."""
    return bytes(payload[:4]) in (PLAN_MAGIC, GEOMETRY_MAGIC)


def _header(buf: bytes, what: str, magic: bytes) -> tuple[int, int, int, int, int]:
    if len(buf) < HEADER_SIZE:
        raise ProtocolError(f"{what}: payload is {len(buf)} bytes, shorter than the "
                            f"{HEADER_SIZE}-byte header")
    got, version, flags, a, b, size, c = HEADER.unpack_from(buf, 0)
    if got != magic:
        raise ProtocolError(f"{what}: field 'magic' is {got!r}, expected {magic!r}")
    if version != BINARY_VERSION:
        raise UnsupportedVersionError(f"{what}: unsupported field 'version' {version}; this "
                                      f"side speaks version {BINARY_VERSION}")
    return flags, a, b, size, c


def decode_plan_part(payload: bytes | bytearray | memoryview) -> PlanPart:
    """Decode and check one binary plan part.

    Raises
    ------
    ProtocolError
        Naming the field: magic, version, reserved flag bits, record size, a count that
        does not match the length or the plan, a part beyond the plan's ``n``.
    """
    what = "binary plan part"
    buf = bytes(payload)
    flags, first, count, size, n = _header(buf, what, PLAN_MAGIC)
    if flags & ~_PART_FLAGS:
        raise ProtocolError(f"{what}: field 'flags' = {flags:#x} has reserved bits set")
    if size != PLAN_RECORD_SIZE:
        raise ProtocolError(f"{what}: field 'record_size' is {size}, expected "
                            f"{PLAN_RECORD_SIZE}")
    if not 1 <= count <= MAX_PLAN_PART_SAMPLES:
        error = MessageTooLargeError if count else ProtocolError
        raise error(f"{what}: field 'count' is {count}, expected 1 to {MAX_PLAN_PART_SAMPLES}")
    if len(buf) != HEADER_SIZE + count * PLAN_RECORD_SIZE:
        raise ProtocolError(f"{what}: payload is {len(buf)} bytes but field 'count' = {count} "
                            f"needs {HEADER_SIZE + count * PLAN_RECORD_SIZE}")
    if first + count > n or bool(flags & PART_LAST) != (first + count == n):
        raise ProtocolError(f"{what}: samples {first}..{first + count - 1} and the LAST flag "
                            f"do not fit a plan of {n} samples")
    records = np.frombuffer(buf, PLAN_DTYPE, count=count, offset=HEADER_SIZE)
    return PlanPart(first=first, n=n, flags=flags, records=records)


@dataclass(frozen=True)
class PlanSamples:
    """A plan's arrays (fresh, writable): ``t`` (n,) s, ``positions``, ``normals``,
    ``velocities`` (n, 3), ``orientations`` (n, 4) xyzw or None, ``hit_boundary`` (n,) bool,
    ``centres`` (n, 3) or None."""

    t: NDArray[np.float64]
    positions: NDArray[np.float64]
    normals: NDArray[np.float64]
    velocities: NDArray[np.float64]
    orientations: NDArray[np.float64] | None
    hit_boundary: NDArray[np.bool_]
    centres: NDArray[np.float64] | None


def assemble_plan(parts: list[PlanPart]) -> PlanSamples:
    """The plan's arrays from all its binary parts (any order).

    Raises
    ------
    ProtocolError
        Parts of different plans, overlapping or missing samples.
    """
    if not parts:
        raise ProtocolError("binary plan: no binary parts")
    parts = sorted(parts, key=lambda p: p.first)
    n, flags = parts[0].n, parts[0].flags & ~PART_LAST
    at = 0
    for p in parts:
        if p.n != n or p.flags & ~PART_LAST != flags or p.first != at:
            raise ProtocolError(f"binary plan: parts do not join up at sample {at} of {n} "
                                "(a part is missing, repeated or of another plan)")
        at += len(p.records)
    if at != n:
        raise ProtocolError(f"binary plan: parts hold {at} of {n} samples")
    rec = np.concatenate([p.records for p in parts])
    return PlanSamples(
        t=rec["t"].copy(), positions=rec["position"].copy(), normals=rec["normal"].copy(),
        velocities=rec["velocity"].copy(),
        orientations=rec["orientation"].copy() if flags & PART_ORIENTATIONS else None,
        hit_boundary=(rec["flags"] & HIT_BOUNDARY).astype(bool),
        centres=rec["centre"].copy() if flags & PART_CENTRES else None)


# -- mesh geometry ----------------------------------------------------------------------------

def _geometry_body(vertices: Any, faces: Any) -> tuple[bytes, int, int]:
    V = np.ascontiguousarray(vertices, dtype="<f8")
    F = np.asarray(faces)
    if V.ndim != 2 or V.shape[1] != 3 or F.ndim != 2 or F.shape[1] != 3:
        raise ProtocolError(f"mesh geometry needs vertices (n, 3) and faces (m, 3), got "
                            f"{V.shape} and {F.shape}")
    if F.size and (F.min() < 0 or F.max() >= len(V) or len(V) >= 2**32):
        raise ProtocolError("mesh geometry: face indices out of range")
    return V.tobytes() + np.ascontiguousarray(F, dtype="<u4").tobytes(), len(V), len(F)


def mesh_hash(vertices: Any, faces: Any) -> str:
    """The content hash of a mesh: ``"sha256:<hex>"`` of its geometry body (vertices as
    little-endian f64, then faces as little-endian u32; see the module docstring)."""
    body, _, _ = _geometry_body(vertices, faces)
    return "sha256:" + hashlib.sha256(body).hexdigest()


def encode_geometry(vertices: Any, faces: Any) -> bytes:
    """The binary geometry reply of a mesh (header and body)."""
    body, nv, nf = _geometry_body(vertices, faces)
    return HEADER.pack(GEOMETRY_MAGIC, BINARY_VERSION, 0, nv, nf, VERTEX_SIZE, 0) + body


def decode_geometry(payload: bytes | bytearray | memoryview
                    ) -> tuple[NDArray[np.float64], NDArray[np.int64], str]:
    """``(vertices (n, 3) float64, faces (m, 3) int64, content hash)`` of a geometry reply.

    Raises
    ------
    ProtocolError
        A wrong magic, version or length, or face indices out of range.
    """
    what = "mesh geometry"
    buf = bytes(payload)
    flags, nv, nf, size, _ = _header(buf, what, GEOMETRY_MAGIC)
    if flags or size != VERTEX_SIZE:
        raise ProtocolError(f"{what}: field 'flags' must be 0 and 'record_size' "
                            f"{VERTEX_SIZE}, got {flags} and {size}")
    need = HEADER_SIZE + nv * VERTEX_SIZE + nf * 12
    if len(buf) != need:
        raise ProtocolError(f"{what}: payload is {len(buf)} bytes, {nv} vertices and {nf} "
                            f"faces need {need}")
    V = np.frombuffer(buf, "<f8", count=nv * 3, offset=HEADER_SIZE).reshape(nv, 3)
    F = np.frombuffer(buf, "<u4", count=nf * 3,
                      offset=HEADER_SIZE + nv * VERTEX_SIZE).reshape(nf, 3).astype(np.int64)
    if F.size and F.max() >= nv:
        raise ProtocolError(f"{what}: a face index is {int(F.max())}, there are {nv} vertices")
    digest = "sha256:" + hashlib.sha256(memoryview(buf)[HEADER_SIZE:]).hexdigest()
    return V.astype(np.float64), F, digest


__all__ = [
    "BINARY_VERSION", "GEOMETRY_MAGIC", "HEADER", "HEADER_SIZE", "HIT_BOUNDARY",
    "MAX_PLAN_PART_SAMPLES", "PART_CENTRES", "PART_LAST", "PART_ORIENTATIONS", "PLAN_DTYPE",
    "PLAN_MAGIC", "PLAN_PART_SAMPLES", "PLAN_RECORD", "PLAN_RECORD_SIZE", "PlanPart",
    "PlanSamples",
    "VERTEX_SIZE", "assemble_plan", "decode_geometry", "decode_plan_part",
    "encode_geometry", "encode_plan_parts", "is_binary_part", "mesh_hash",
]
