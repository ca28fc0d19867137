"""MCAP recordings that open in Foxglove, written crash-safely off the real-time path.

What a recording holds (JSON message encoding, schemas named like Foxglove's
well-known ones, with JSON Schema documents written here from the published
definitions; see :data:`SCHEMAS`):

==============  =========================  ==========================================
topic           schema                     content
==============  =========================  ==========================================
``/mesh``       ``foxglove.SceneUpdate``   the workpiece: ``TriangleListPrimitive``
                                           (exact, indexed) or ``ModelPrimitive`` (STL)
``/demo``       ``foxglove.SceneUpdate``   a demonstration as a ``LinePrimitive``
``/demo/pose``  ``foxglove.PoseInFrame``   its samples (time-stamped)
``/plan``       ``foxglove.SceneUpdate``   a planned path (and its centre path)
``/setpoints``  ``foxglove.PoseInFrame``   commanded set-points
``/robot/pose`` ``foxglove.FrameTransform`` followed pose, ``world`` -> ``tool``
``/robot/links`` ``foxglove.FrameTransforms`` an arm's frames (``world`` -> base -> links)
``/robot/arm``  ``foxglove.SceneUpdate``   the arm drawn in its base frame: links as thick
                                           lines between joint origins, joints as spheres
``/robot/joint_states`` ``meshdmp.JointState`` joint names, positions (rad), velocities
                                           (rad/s), efforts (Nm) (sensor_msgs/JointState's
                                           fields; plot ``.position[3]`` in Foxglove)
``/log``        ``foxglove.Log``           events (watchdog, rejections, ...)
==============  =========================  ==========================================

The source mesh is also stored as an attachment (the original file when known,
else a lossless OBJ), and ``Mesh.info()`` as metadata.

Crash safety (DESIGN-NOTES §MCAP): every ``record_*`` call only puts a tuple on a
bounded queue (never blocks; a full queue drops and counts); a writer thread
builds the JSON, writes small chunks (32 KiB) and flushes at least every 0.2 s,
into ``NAME.mcap.part`` held under an exclusive ``flock``; :meth:`Recorder.close`
finishes the file (summary, indexes) and renames it to ``NAME.mcap``.  A
``.part`` left by a killed process is *salvaged* on the next start
(:func:`salvage_leftovers`): a linear read recovers every complete chunk and
writes a valid, indexed ``NAME.mcap``.

Times: each ``record_*`` takes ``t`` in seconds on the recorder's time line,
whose zero is :attr:`Recorder.t0_ns` (Unix ns; default: when the recorder was
created); the message log time, publish time and ``timestamp`` field are
``t0_ns + round(t * 1e9)``.  Floats are written with ``repr`` precision, so
values read back equal the values recorded.
"""

from __future__ import annotations

import base64
import dataclasses
import fcntl
import json
import os
import collections
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np
from numpy.typing import ArrayLike

from meshdmp.errors import RecordingError

__all__ = [
    "DEFAULT_TOPICS",
    "Recorder",
    "RecorderStats",
    "Recording",
    "RecordingError",
    "SCHEMAS",
    "SalvageResult",
    "read_recording",
    "salvage",
    "salvage_leftovers",
    "summarize",
]


#: primitives or entities (JSON-able dicts) for a message builder
_Items = Iterable[dict[str, Any]]

DEFAULT_TOPICS = {
    "mesh": "/mesh",
    "demo": "/demo",
    "demo_pose": "/demo/pose",
    "plan": "/plan",
    "setpoints": "/setpoints",
    "robot_pose": "/robot/pose",
    "robot_links": "/robot/links",
    "robot_arm": "/robot/arm",
    "joint_states": "/robot/joint_states",
    "log": "/log",
}

# --------------------------------------------------------------------------------------
# JSON Schemas of the Foxglove well-known messages used here, written into each file
# (Foxglove reads JSON messages by them). Written from the published definitions: same
# field names, types and ``required`` lists; descriptions omitted. The tests check them,
# and every message written, against Foxglove's official definitions
# (meshdmp.protocol.recording_check, ``meshdmp inspect --validate``).

_NUM = {"type": "number"}
_STR = {"type": "string"}
_BOOL = {"type": "boolean"}


def _obj(title: str | None, props: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {"type": "object", "properties": props, "required": list(props)}
    if title:
        out["title"] = title
    return out


def _enum(title: str, names: Iterable[str]) -> dict[str, Any]:
    return {"title": title, "oneOf": [{"title": n, "const": i} for i, n in enumerate(names)]}


_TIME = _obj("time", {"sec": {"type": "integer", "minimum": 0},
                      "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}})
_DURATION = _obj("duration", {"sec": {"type": "integer"},
                              "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}})
_VEC3 = _obj("foxglove.Vector3", {"x": _NUM, "y": _NUM, "z": _NUM})
_POINT3 = _obj("foxglove.Point3", {"x": _NUM, "y": _NUM, "z": _NUM})
_QUAT = _obj("foxglove.Quaternion", {"x": _NUM, "y": _NUM, "z": _NUM, "w": _NUM})
_POSE = _obj("foxglove.Pose", {"position": _VEC3, "orientation": _QUAT})
_COLOR = _obj("foxglove.Color", {"r": _NUM, "g": _NUM, "b": _NUM, "a": _NUM})
_INDICES = {"type": "array", "items": {"type": "integer", "minimum": 0}}


def _array(items: dict[str, Any]) -> dict[str, Any]:
    return {"type": "array", "items": items}


_PRIMITIVES = {
    "arrows": _obj("foxglove.ArrowPrimitive", {
        "pose": _POSE, "shaft_length": _NUM, "shaft_diameter": _NUM, "head_length": _NUM,
        "head_diameter": _NUM, "color": _COLOR}),
    "cubes": _obj("foxglove.CubePrimitive", {"pose": _POSE, "size": _VEC3, "color": _COLOR}),
    "spheres": _obj("foxglove.SpherePrimitive", {"pose": _POSE, "size": _VEC3, "color": _COLOR}),
    "cylinders": _obj("foxglove.CylinderPrimitive", {
        "pose": _POSE, "size": _VEC3, "bottom_scale": _NUM, "top_scale": _NUM, "color": _COLOR}),
    "lines": _obj("foxglove.LinePrimitive", {
        "type": _enum("foxglove.LineType", ("LINE_STRIP", "LINE_LOOP", "LINE_LIST")),
        "pose": _POSE, "thickness": _NUM, "scale_invariant": _BOOL, "points": _array(_POINT3),
        "color": _COLOR, "colors": _array(_COLOR), "indices": _INDICES}),
    "triangles": _obj("foxglove.TriangleListPrimitive", {
        "pose": _POSE, "points": _array(_POINT3), "color": _COLOR, "colors": _array(_COLOR),
        "indices": _INDICES}),
    "texts": _obj("foxglove.TextPrimitive", {
        "pose": _POSE, "billboard": _BOOL, "font_size": _NUM, "scale_invariant": _BOOL,
        "color": _COLOR, "text": _STR}),
    "models": _obj("foxglove.ModelPrimitive", {
        "pose": _POSE, "scale": _VEC3, "color": _COLOR, "override_color": _BOOL, "url": _STR,
        "media_type": _STR, "data": {"type": "string", "contentEncoding": "base64"}}),
}

_SCENE_ENTITY = _obj("foxglove.SceneEntity", {
    "timestamp": _TIME, "frame_id": _STR, "id": _STR, "lifetime": _DURATION,
    "frame_locked": _BOOL,
    "metadata": _array(_obj("foxglove.KeyValuePair", {"key": _STR, "value": _STR})),
    **{k: _array(v) for k, v in _PRIMITIVES.items()},
})
_SCENE_DELETION = _obj("foxglove.SceneEntityDeletion", {
    "timestamp": _TIME, "type": _enum("foxglove.SceneEntityDeletionType", ("MATCHING_ID", "ALL")),
    "id": _STR})

#: JSON Schema documents by Foxglove schema name
SCHEMAS: dict[str, dict[str, Any]] = {
    "foxglove.PoseInFrame": _obj("foxglove.PoseInFrame", {
        "timestamp": _TIME, "frame_id": _STR, "pose": _POSE}),
    "foxglove.FrameTransform": _obj("foxglove.FrameTransform", {
        "timestamp": _TIME, "parent_frame_id": _STR, "child_frame_id": _STR,
        "translation": _VEC3, "rotation": _QUAT}),
    "foxglove.FrameTransforms": _obj("foxglove.FrameTransforms", {
        "transforms": _array(_obj("foxglove.FrameTransform", {
            "timestamp": _TIME, "parent_frame_id": _STR, "child_frame_id": _STR,
            "translation": _VEC3, "rotation": _QUAT}))}),
    "meshdmp.JointState": _obj("meshdmp.JointState", {
        "timestamp": _TIME, "name": _array(_STR), "position": _array(_NUM),
        "velocity": _array(_NUM), "effort": _array(_NUM)}),
    "foxglove.SceneUpdate": _obj("foxglove.SceneUpdate", {
        "deletions": _array(_SCENE_DELETION), "entities": _array(_SCENE_ENTITY)}),
    "foxglove.Log": _obj("foxglove.Log", {
        "timestamp": _TIME,
        "level": _enum("foxglove.LogLevel", ("UNKNOWN", "DEBUG", "INFO", "WARNING", "ERROR", "FATAL")),
        "message": _STR, "name": _STR, "file": _STR, "line": {"type": "integer", "minimum": 0}}),
}

_LOG_LEVELS = {"debug": 1, "info": 2, "warning": 3, "error": 4, "fatal": 5}


# --------------------------------------------------------------------------------------
# message builders (plain dicts; JSON-encoded by the writer thread)


def _time(ns: int) -> dict[str, int]:
    return {"sec": int(ns // 1_000_000_000), "nsec": int(ns % 1_000_000_000)}


def _v3(p: ArrayLike) -> dict[str, float]:
    p = np.asarray(p, dtype=np.float64)
    return {"x": float(p[0]), "y": float(p[1]), "z": float(p[2])}


def _q(q: ArrayLike) -> dict[str, float]:
    q = np.asarray(q, dtype=np.float64)
    return {"x": float(q[0]), "y": float(q[1]), "z": float(q[2]), "w": float(q[3])}


def _color(rgba: Sequence[float]) -> dict[str, float]:
    return {"r": float(rgba[0]), "g": float(rgba[1]), "b": float(rgba[2]), "a": float(rgba[3])}


_IDENTITY_POSE = {"position": {"x": 0.0, "y": 0.0, "z": 0.0},
                  "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}
#: Foxglove turns STL/glTF models from Y-up to Z-up (rotateX(+90 deg)); this pose undoes it
_MODEL_POSE = {"position": {"x": 0.0, "y": 0.0, "z": 0.0},
               "orientation": {"x": -float(np.sqrt(0.5)), "y": 0.0, "z": 0.0,
                               "w": float(np.sqrt(0.5))}}


def pose_in_frame(ns: int, position: ArrayLike, orientation: ArrayLike,
                  frame_id: str = "world") -> dict[str, Any]:
    """A ``foxglove.PoseInFrame`` message."""
    return {"timestamp": _time(ns), "frame_id": frame_id,
            "pose": {"position": _v3(position), "orientation": _q(orientation)}}


def frame_transform(ns: int, position: ArrayLike, orientation: ArrayLike, parent: str = "world",
                    child: str = "tool") -> dict[str, Any]:
    """A ``foxglove.FrameTransform`` message (pose of ``child`` in ``parent``)."""
    return {"timestamp": _time(ns), "parent_frame_id": parent, "child_frame_id": child,
            "translation": _v3(position), "rotation": _q(orientation)}


def scene_entity(ns: int, entity_id: str, *, frame_id: str = "world", lines: _Items = (),
                 triangles: _Items = (), models: _Items = (), spheres: _Items = (),
                 metadata: dict[str, str] | None = None) -> dict[str, Any]:
    """A ``foxglove.SceneEntity`` (no lifetime: stays until replaced)."""
    return {"timestamp": _time(ns), "frame_id": frame_id, "id": entity_id,
            "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": False,
            "metadata": [{"key": k, "value": str(v)} for k, v in (metadata or {}).items()],
            "arrows": [], "cubes": [], "spheres": list(spheres), "cylinders": [], "lines": list(lines),
            "triangles": list(triangles), "texts": [], "models": list(models)}


def line_primitive(points: ArrayLike, color: Sequence[float] = (0.1, 0.4, 1.0, 1.0),
                   thickness: float = 2.0,
                   loop: bool = False) -> dict[str, Any]:
    """A ``foxglove.LinePrimitive`` (LINE_STRIP, thickness in screen pixels)."""
    P = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    return {"type": 1 if loop else 0, "pose": _IDENTITY_POSE, "thickness": float(thickness),
            "scale_invariant": True, "points": [_v3(p) for p in P], "color": _color(color),
            "colors": [], "indices": []}


def sphere_primitive(position: ArrayLike, diameter: float,
                     color: Sequence[float] = (1.0, 0.45, 0.05, 1.0)) -> dict[str, Any]:
    """A ``foxglove.SpherePrimitive`` of ``diameter`` (m) at ``position``."""
    d = float(diameter)
    return {"pose": {"position": _v3(position), "orientation": _IDENTITY_POSE["orientation"]},
            "size": {"x": d, "y": d, "z": d}, "color": _color(color)}


def arm_entity(ns: int, points: ArrayLike, *, frame_id: str = "world", entity_id: str = "arm",
               thickness: float = 0.1,
               color: Sequence[float] = (1.0, 0.45, 0.05, 1.0)) -> dict[str, Any]:
    """An arm drawn as a ``foxglove.SceneEntity``: a thick line (``thickness`` m, not
    screen pixels) through the joint origins ``points`` (k, 3), a sphere at each."""
    P = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    line = line_primitive(P, color, thickness)
    line["scale_invariant"] = False
    grey = (0.35, 0.35, 0.38, 1.0)
    return scene_entity(ns, entity_id, frame_id=frame_id, lines=[line],
                        spheres=[sphere_primitive(p, 1.15 * thickness, grey) for p in P])


def triangle_list(vertices: ArrayLike, faces: ArrayLike,
                  color: Sequence[float] = (0.7, 0.72, 0.75, 0.85)) -> dict[str, Any]:
    """A ``foxglove.TriangleListPrimitive`` with indices (exact vertex coordinates)."""
    V = np.asarray(vertices, dtype=np.float64)
    F = np.asarray(faces, dtype=np.int64)
    return {"pose": _IDENTITY_POSE, "points": [_v3(v) for v in V], "color": _color(color),
            "colors": [], "indices": [int(i) for i in F.reshape(-1)]}


def model_primitive(stl_bytes: bytes,
                    color: Sequence[float] = (0.7, 0.72, 0.75, 1.0)) -> dict[str, Any]:
    """A ``foxglove.ModelPrimitive`` carrying binary STL bytes (base64 in JSON)."""
    return {"pose": _MODEL_POSE, "scale": {"x": 1.0, "y": 1.0, "z": 1.0}, "color": _color(color),
            "override_color": False, "url": "", "media_type": "model/stl",
            "data": base64.b64encode(stl_bytes).decode("ascii")}


def scene_update(entities: _Items) -> dict[str, Any]:
    """A ``foxglove.SceneUpdate`` adding/replacing ``entities``."""
    return {"deletions": [], "entities": list(entities)}


def log_message(ns: int, message: str, level: str = "info", name: str = "meshdmp") -> dict[str, Any]:
    """A ``foxglove.Log`` message; ``level`` one of debug, info, warning, error, fatal."""
    return {"timestamp": _time(ns), "level": _LOG_LEVELS.get(level, 0), "message": str(message),
            "name": name, "file": "", "line": 0}


def stl_bytes(vertices: ArrayLike, faces: ArrayLike) -> bytes:
    """Binary STL of a triangle mesh (float32 coordinates)."""
    V = np.asarray(vertices, dtype=np.float64)
    F = np.asarray(faces, dtype=np.int64)
    tri = V[F]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    rec = np.zeros(len(F), dtype=[("n", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")])
    rec["n"], rec["v"] = n, tri
    header = b"meshdmp binary STL".ljust(80, b" ")
    return header + np.uint32(len(F)).tobytes() + rec.tobytes()


def obj_text(vertices: ArrayLike, faces: ArrayLike, name: str = "mesh") -> bytes:
    """Wavefront OBJ with full float precision (lossless)."""
    lines = [f"# meshdmp export of {name}", f"o {name}"]
    lines += [f"v {x!r} {y!r} {z!r}" for x, y, z in np.asarray(vertices, dtype=float).tolist()]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in np.asarray(faces, dtype=np.int64).tolist()]
    return ("\n".join(lines) + "\n").encode()


# --------------------------------------------------------------------------------------
# reading


@dataclass
class TopicInfo:
    """Per-topic summary of a recording."""

    topic: str
    schema: str
    encoding: str
    count: int = 0
    first_ns: int | None = None
    last_ns: int | None = None


@dataclass
class Recording:
    """An MCAP file read linearly (finished or truncated).

    Attributes
    ----------
    path : Path
    complete : bool
        The file ended with a footer (finished cleanly).
    error : str or None
        Why a truncated file stopped being readable.
    schemas : dict
        Schema id -> (name, encoding, data bytes).
    channels : dict
        Channel id -> (topic, message_encoding, schema_id).
    messages : list of tuple
        ``(channel_id, log_time_ns, publish_time_ns, data bytes)`` in file order.
    attachments : list of tuple
        ``(name, media_type, data bytes)``.
    metadata : list of tuple
        ``(name, dict)``.
    """

    path: Path
    complete: bool = False
    error: str | None = None
    schemas: dict[int, tuple[str, str, bytes]] = field(default_factory=dict)
    channels: dict[int, tuple[str, str, int]] = field(default_factory=dict)
    messages: list[tuple[int, int, int, bytes]] = field(default_factory=list)
    attachments: list[tuple[str, str, bytes]] = field(default_factory=list)
    metadata: list[tuple[str, dict[str, str]]] = field(default_factory=list)

    def topics(self) -> dict[str, TopicInfo]:
        """Topic -> :class:`TopicInfo` (schema name, count, first/last log time)."""
        out: dict[str, TopicInfo] = {}
        for cid, (topic, enc, sid) in self.channels.items():
            out[topic] = TopicInfo(topic, self.schemas.get(sid, ("", "", b""))[0], enc)
        by_id = {cid: out[t] for cid, (t, _, _) in self.channels.items()}
        for cid, log, _pub, _data in self.messages:
            info = by_id[cid]
            info.count += 1
            info.first_ns = log if info.first_ns is None else min(info.first_ns, log)
            info.last_ns = log if info.last_ns is None else max(info.last_ns, log)
        return out

    def decoded(self, topic: str) -> list[tuple[int, Any]]:
        """``(log_time_ns, decoded JSON object)`` of every message on ``topic``."""
        ids = {cid for cid, (t, _, _) in self.channels.items() if t == topic}
        return [(log, json.loads(data)) for cid, log, _, data in self.messages if cid in ids]

    def poses(self, topic: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Time series of a ``PoseInFrame`` or ``FrameTransform`` topic.

        Returns
        -------
        t_ns : array, shape (n,), int64
            ``timestamp`` fields.
        positions : array, shape (n, 3)
        orientations : array, shape (n, 4), x y z w
        """
        rows = self.decoded(topic)
        t = np.empty(len(rows), dtype=np.int64)
        P, Q = np.empty((len(rows), 3)), np.empty((len(rows), 4))
        for i, (_, m) in enumerate(rows):
            ts = m["timestamp"]
            t[i] = ts["sec"] * 1_000_000_000 + ts["nsec"]
            if "pose" in m:
                p, q = m["pose"]["position"], m["pose"]["orientation"]
            else:
                p, q = m["translation"], m["rotation"]
            P[i] = (p["x"], p["y"], p["z"])
            Q[i] = (q["x"], q["y"], q["z"], q["w"])
        return t, P, Q


def _read_linear(path: Path) -> Recording:
    from mcap.records import Attachment, Channel, Footer, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader

    rec = Recording(Path(path))
    try:
        size = os.path.getsize(path)
    except OSError as exc:
        raise RecordingError(f"{path}: cannot read ({exc.strerror}); check the path") from None
    if size == 0:
        rec.error = "empty file (the writer was killed before its first flush)"
        return rec
    with open(path, "rb") as f:
        reader = StreamReader(f, validate_crcs=True)
        try:
            for r in reader.records:
                if isinstance(r, Schema):
                    rec.schemas[r.id] = (r.name, r.encoding, bytes(r.data))
                elif isinstance(r, Channel):
                    rec.channels[r.id] = (r.topic, r.message_encoding, r.schema_id)
                elif isinstance(r, Message):
                    rec.messages.append((r.channel_id, r.log_time, r.publish_time, bytes(r.data)))
                elif isinstance(r, Attachment):
                    rec.attachments.append((r.name, r.media_type, bytes(r.data)))
                elif isinstance(r, Metadata):
                    rec.metadata.append((r.name, dict(r.metadata)))
                elif isinstance(r, Footer):
                    rec.complete = True
        except Exception as exc:  # truncated / corrupt tail: keep what was complete
            rec.error = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
            if not rec.schemas and not rec.messages and size < 8:
                raise RecordingError(f"{path}: not an MCAP file ({rec.error})") from None
    if not rec.complete and rec.error is None:
        rec.error = "file ends without a footer"
    return rec


def read_recording(path: str | os.PathLike[str]) -> Recording:
    """Read an MCAP recording, finished or truncated (a linear read; see :class:`Recording`).

    Raises
    ------
    RecordingError
        The path cannot be read or holds no MCAP data at all.
    """
    path = Path(path)
    rec = _read_linear(path)
    if not rec.complete and not rec.messages and not rec.schemas and rec.error and \
            "magic" in rec.error.lower():
        raise RecordingError(f"{path}: not an MCAP file ({rec.error})")
    return rec


def summarize(path: str | os.PathLike[str]) -> dict[str, Any]:
    """JSON-able summary: topics (schema, count, first/last s), span, attachments, metadata."""
    rec = read_recording(path)
    topics = rec.topics()
    firsts = [i.first_ns for i in topics.values() if i.first_ns is not None]
    lasts = [i.last_ns for i in topics.values() if i.last_ns is not None]
    return {
        "path": str(rec.path),
        "complete": rec.complete,
        "error": rec.error,
        "messages": len(rec.messages),
        "start_ns": min(firsts) if firsts else None,
        "end_ns": max(lasts) if lasts else None,
        "duration_s": (max(lasts) - min(firsts)) / 1e9 if firsts else 0.0,
        "topics": {t: {"schema": i.schema, "encoding": i.encoding, "count": i.count,
                       "first_ns": i.first_ns, "last_ns": i.last_ns}
                   for t, i in sorted(topics.items())},
        "schemas": sorted({s[0] for s in rec.schemas.values()}),
        "attachments": [{"name": n, "media_type": m, "bytes": len(d)} for n, m, d in rec.attachments],
        "metadata": {n: d for n, d in rec.metadata},
    }


# --------------------------------------------------------------------------------------
# salvage


@dataclass(frozen=True)
class SalvageResult:
    """Outcome of :func:`salvage`."""

    part: Path
    output: Path | None
    messages: int
    error: str | None


def _final_name(part: Path) -> Path:
    name = part.name[: -len(".part")] if part.name.endswith(".part") else part.name + ".mcap"
    out = part.with_name(name)
    if out.exists():
        stem = name[: -len(".mcap")] if name.endswith(".mcap") else name
        i = 1
        while (out := part.with_name(f"{stem}.salvaged-{i}.mcap")).exists():
            i += 1
    return out


def salvage(part: str | os.PathLike[str], output: str | os.PathLike[str] | None = None, *,
            remove: bool = True) -> SalvageResult:
    """Recover every complete chunk of a truncated MCAP file into a valid, indexed file.

    Parameters
    ----------
    part : path
        The leftover (typically ``NAME.mcap.part``).
    output : path, optional
        Default: ``NAME.mcap`` (or ``NAME.salvaged-N.mcap`` if that exists).
    remove : bool
        Delete ``part`` after a successful salvage.
    """
    from mcap.writer import CompressionType, Writer

    part = Path(part)
    rec = _read_linear(part)
    if not rec.messages and not rec.attachments:
        if remove:
            part.unlink(missing_ok=True)
        return SalvageResult(part, None, 0, rec.error or "nothing to recover")
    out = Path(output) if output is not None else _final_name(part)
    tmp = out.with_name(out.name + ".salvage-tmp")
    with open(tmp, "wb") as f:
        w: Any = Writer(f, chunk_size=256 * 1024, compression=CompressionType.NONE)  # untyped
        w.start(profile="", library="meshdmp salvage")
        sid_map = {sid: w.register_schema(n, e, d) for sid, (n, e, d) in rec.schemas.items()}
        cid_map = {}
        for cid, (topic, enc, sid) in rec.channels.items():
            cid_map[cid] = w.register_channel(topic, enc, sid_map.get(sid, 0))
        for n, m, d in rec.attachments:
            w.add_attachment(0, 0, n, m, d)
        for n, meta in rec.metadata:
            w.add_metadata(n, meta)
        for seq, (cid, log, pub, data) in enumerate(rec.messages):
            if cid in cid_map:
                w.add_message(cid_map[cid], log, data, pub, seq)
        w.finish()
    os.replace(tmp, out)
    if remove:
        part.unlink(missing_ok=True)
    return SalvageResult(part, out, len(rec.messages), rec.error)


def _set_aside(result: SalvageResult, path: Path) -> SalvageResult:
    """``result`` with its output moved off ``path`` (to ``NAME.salvaged-N.mcap``)."""
    if result.output is None or result.output != path:
        return result
    free = _final_name(path.with_name(path.name + ".part"))
    os.replace(result.output, free)
    return dataclasses.replace(result, output=free)


def _is_locked(path: Path) -> bool:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    finally:
        os.close(fd)  # closing releases our lock, if we got it
    return False


def salvage_leftovers(directory: str | os.PathLike[str],
                      pattern: str = "*.mcap.part") -> list[SalvageResult]:
    """Salvage every ``*.mcap.part`` in ``directory`` that no live writer holds.

    A writer holds an exclusive ``flock`` on its ``.part`` file; the kernel drops
    it when the process dies (even by SIGKILL), so a file that can be locked is a
    leftover.
    """
    out: list[SalvageResult] = []
    d = Path(directory)
    if not d.is_dir():
        return out
    for part in sorted(d.glob(pattern)):
        if not _is_locked(part):
            out.append(salvage(part))
    return out


# --------------------------------------------------------------------------------------
# the recorder


@dataclass
class RecorderStats:
    """Counters of a :class:`Recorder`."""

    queued: int = 0
    written: int = 0
    dropped: int = 0
    invalid: int = 0
    flushes: int = 0


class Recorder:
    """Crash-safe MCAP recorder (see the module docstring).

    Parameters
    ----------
    path : path
        Final file name; must end with ``.mcap``.  Data goes to ``path + ".part"``
        until :meth:`close`.
    mesh : Mesh, optional
        Recorded at once on ``/mesh`` (scene) plus attachment and metadata.
    mesh_source : path, optional
        The mesh's original file, attached verbatim (default: a lossless OBJ).
    mesh_as : {"triangles", "model"}
        ``TriangleListPrimitive`` (exact coordinates) or ``ModelPrimitive`` (binary STL).
    t0_ns : int, optional
        Zero of the recorder's time line (Unix ns); default now.
    chunk_size : int
        Chunk size threshold in bytes (32 KiB).
    flush_interval : float
        Seconds between flushes (0.2 s).
    queue_size : int
        Items buffered for the writer thread; beyond, records are dropped and counted.
    metadata : dict, optional
        Written as metadata record ``"meshdmp"`` (values converted to strings).
    salvage : bool
        Salvage leftover ``*.mcap.part`` files of dead writers in the same directory first.
    """

    #: seconds the writer thread sleeps when its queue is empty
    _POLL = 0.01

    def __init__(self, path: str | os.PathLike[str], mesh: Any = None, *,
                 mesh_source: str | os.PathLike[str] | None = None, mesh_as: str = "triangles",
                 t0_ns: int | None = None, chunk_size: int = 32 * 1024,
                 flush_interval: float = 0.2, queue_size: int = 200_000,
                 metadata: dict[str, Any] | None = None, salvage: bool = True) -> None:
        from mcap.writer import CompressionType, Writer

        self.path = Path(path)
        if self.path.suffix != ".mcap":
            raise RecordingError(f"recording path {self.path} must end with .mcap")
        if mesh_as not in ("triangles", "model"):
            raise ValueError(f"mesh_as must be 'triangles' or 'model', got {mesh_as!r}")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.part = self.path.with_name(self.path.name + ".part")
        self.salvaged = salvage_leftovers(self.path.parent) if salvage else []
        # the leftover of a killed run under this very name must survive this run's close()
        # (which renames the new .part to self.path): move it to NAME.salvaged-N.mcap
        self.salvaged = [_set_aside(r, self.path) for r in self.salvaged]
        self.t0_ns = time.time_ns() if t0_ns is None else int(t0_ns)
        self.flush_interval = float(flush_interval)
        self.stats = RecorderStats()
        fd = os.open(self.part, os.O_WRONLY | os.O_CREAT, 0o644)
        try:  # lock before truncating: never clobber a live writer's file
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise RecordingError(f"{self.part} is being written by another process; "
                                 "choose another recording name") from None
        os.ftruncate(fd, 0)
        self._file = os.fdopen(fd, "wb")
        self._writer: Any = Writer(self._file, chunk_size=chunk_size,  # mcap's is untyped
                              compression=CompressionType.NONE)
        self._writer.start(profile="", library="meshdmp")
        self._schema_ids: dict[str, int] = {}
        self._channel_ids: dict[str, int] = {}
        self._seq = 0
        self._queue: collections.deque[tuple[Any, ...]] = collections.deque()
        self._queue_size = int(queue_size)
        self._stop = threading.Event()
        self._closed = False
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="meshdmp-recorder", daemon=True)
        self._thread.start()
        meta = {"created_ns": str(self.t0_ns)}
        meta.update({k: str(v) for k, v in (metadata or {}).items()})
        self._put(("metadata", "meshdmp", meta))
        if mesh is not None:
            self.record_mesh(mesh, source=mesh_source, mesh_as=mesh_as)

    # -- time ---------------------------------------------------------------------------
    def now(self) -> float:
        """Seconds since :attr:`t0_ns` (wall clock)."""
        return (time.time_ns() - self.t0_ns) / 1e9

    def stamp_ns(self, t: float) -> int:
        """Unix ns of recorder time ``t`` (s)."""
        return self.t0_ns + int(round(float(t) * 1e9))

    def _t(self, t: float | None) -> float:
        return self.now() if t is None else float(t)

    # -- queue --------------------------------------------------------------------------
    def _put(self, item: tuple[Any, ...]) -> bool:
        if self._closed:
            raise RecordingError(f"recorder {self.path} is closed")
        if len(self._queue) >= self._queue_size:
            self.stats.dropped += 1
            return False
        self._queue.append(item)  # atomic, lock-free for the caller
        self.stats.queued += 1
        return True

    # -- public record API (cheap: enqueue only) ----------------------------------------
    def record_mesh(self, mesh: Any, *, source: str | os.PathLike[str] | None = None,
                    mesh_as: str = "triangles", t: float | None = 0.0,
                    topic: str = DEFAULT_TOPICS["mesh"]) -> None:
        """The workpiece: scene entity ``mesh`` on ``topic``, an attachment and metadata."""
        V = np.array(mesh.vertices, dtype=np.float64)
        F = np.array(mesh.faces, dtype=np.int64)
        name = str(getattr(mesh, "name", "mesh"))
        info = mesh.info() if hasattr(mesh, "info") else {"name": name}
        self._put(("mesh", topic, self.stamp_ns(self._t(t)), (V, F, name, mesh_as, source, info)))

    def record_demo(self, t: ArrayLike, positions: ArrayLike, *,
                    orientations: ArrayLike | None = None, name: str = "demonstration",
                    t_offset: float = 0.0, topic: str = DEFAULT_TOPICS["demo"],
                    pose_topic: str = DEFAULT_TOPICS["demo_pose"]) -> None:
        """A demonstration: a line entity on ``topic`` and one ``PoseInFrame`` per sample.

        Parameters
        ----------
        t : array, shape (n,)
            Sample times (s), shifted by ``t_offset`` onto the recorder's time line.
        positions : array, shape (n, 3)
        orientations : array, shape (n, 4), optional
            Default identity.
        """
        t = np.asarray(t, dtype=np.float64).reshape(-1) + float(t_offset)
        P = np.array(positions, dtype=np.float64).reshape(-1, 3)
        if len(t) != len(P):
            raise ValueError(f"t has {len(t)} samples but positions {len(P)}")
        Q = np.tile([0.0, 0.0, 0.0, 1.0], (len(P), 1)) if orientations is None else \
            np.array(orientations, dtype=np.float64).reshape(-1, 4)
        ns = self.t0_ns + np.round(t * 1e9).astype(np.int64)
        self._put(("line", topic, int(ns[0]) if len(ns) else self.t0_ns,
                   (name, P, (1.0, 0.55, 0.1, 1.0), None)))
        self._put(("poses_ns", pose_topic, ns, (P, Q, "world")))

    def record_plan(self, traj: Any, *, t: float | None = None, name: str = "plan",
                    topic: str = DEFAULT_TOPICS["plan"]) -> None:
        """A planned path as a line entity (plus the centre path if the centre moves).

        ``traj`` needs ``positions`` (n, 3); ``centres`` (n, 3) is drawn when present
        and not constant.
        """
        P = np.array(traj.positions, dtype=np.float64).reshape(-1, 3)
        C = getattr(traj, "centres", None)
        C = None if C is None else np.array(C, dtype=np.float64).reshape(-1, 3)
        if C is not None and (len(C) == 0 or np.ptp(C, axis=0).max() == 0.0):
            C = None
        self._put(("line", topic, self.stamp_ns(self._t(t)), (name, P, (0.1, 0.4, 1.0, 1.0), C)))

    def record_setpoints(self, t: ArrayLike, positions: ArrayLike, orientations: ArrayLike, *,
                         frame_id: str = "world",
                         topic: str = DEFAULT_TOPICS["setpoints"]) -> None:
        """Commanded set-points as ``PoseInFrame``: one sample or arrays.

        Parameters
        ----------
        t : float or array, shape (n,)
        positions : array, shape (3,) or (n, 3)
        orientations : array, shape (4,) or (n, 4), x y z w
        """
        self._put(("poses", topic, t, (positions, orientations, frame_id)))

    def record_robot_pose(self, t: ArrayLike, position: ArrayLike, orientation: ArrayLike, *,
                          parent: str = "world",
                          child: str = "tool", topic: str = DEFAULT_TOPICS["robot_pose"]) -> None:
        """Followed pose as ``FrameTransform`` ``parent`` -> ``child``: one sample or arrays."""
        self._put(("tf", topic, t, (position, orientation, parent, child)))

    def record_frames(self, t: float | None,
                      frames: Iterable[tuple[str, str, ArrayLike, ArrayLike]], *,
                      topic: str = DEFAULT_TOPICS["robot_links"]) -> None:
        """Several frames at one time as ``foxglove.FrameTransforms``.

        ``frames``: iterable of ``(parent, child, position (3,), quaternion (4,))``.
        """
        rows = [(str(a), str(b), np.array(p, dtype=np.float64), np.array(q, dtype=np.float64))
                for a, b, p, q in frames]
        self._put(("tfs", topic, self.stamp_ns(self._t(t)), rows))

    def record_arm(self, t: float | None, points: ArrayLike, *, frame_id: str = "world",
                   topic: str = DEFAULT_TOPICS["robot_arm"], thickness: float = 0.1) -> None:
        """The arm's joint origins (k, 3) in ``frame_id`` as a scene (:func:`arm_entity`)."""
        self._put(("arm", topic, self.stamp_ns(self._t(t)),
                   (np.array(points, dtype=np.float64), frame_id, float(thickness))))

    def record_joint_state(self, t: float | None, names: Iterable[str], position: ArrayLike,
                           velocity: ArrayLike = (), effort: ArrayLike = (), *,
                           topic: str = DEFAULT_TOPICS["joint_states"]) -> None:
        """Joint positions (rad), velocities (rad/s) and efforts (Nm) as ``meshdmp.JointState``."""
        self._put(("joints", topic, self.stamp_ns(self._t(t)),
                   (list(map(str, names)), np.array(position, dtype=np.float64),
                    np.array(velocity, dtype=np.float64), np.array(effort, dtype=np.float64))))

    def record_log(self, t: float | None, message: str, level: str = "info", *,
                   name: str = "meshdmp",
                   topic: str = DEFAULT_TOPICS["log"]) -> None:
        """An event as ``foxglove.Log`` (``level``: debug, info, warning, error, fatal)."""
        self._put(("log", topic, self.stamp_ns(self._t(t)), (message, level, name)))

    # -- writer thread ------------------------------------------------------------------
    def _channel(self, topic: str, schema: str) -> int:
        cid = self._channel_ids.get(topic)
        if cid is None:
            sid = self._schema_ids.get(schema)
            if sid is None:
                sid = self._writer.register_schema(schema, "jsonschema",
                                                   json.dumps(SCHEMAS[schema]).encode())
                self._schema_ids[schema] = sid
            cid = self._writer.register_channel(topic, "json", sid)
            self._channel_ids[topic] = cid
        return cid

    def _emit(self, topic: str, schema: str, ns: int, obj: dict[str, Any]) -> None:
        try:
            data = json.dumps(obj, separators=(",", ":"), allow_nan=False).encode()
        except ValueError:
            self.stats.invalid += 1
            return
        self._seq += 1
        self._writer.add_message(self._channel(topic, schema), int(ns), data, int(ns), self._seq)
        self.stats.written += 1

    def _series(self, t: ArrayLike, a: ArrayLike, b: ArrayLike) -> tuple[Any, Any, Any]:
        tt = np.asarray(t, dtype=np.float64)
        if tt.ndim == 0:
            return [self.stamp_ns(float(tt))], [a], [b]
        A = np.asarray(a, dtype=np.float64)
        B = np.asarray(b, dtype=np.float64)
        ns = (self.t0_ns + np.round(tt * 1e9).astype(np.int64)).tolist()
        return ns, A, B

    def _write(self, item: tuple[Any, ...]) -> None:
        kind = item[0]
        if kind == "metadata":
            self._writer.add_metadata(item[1], item[2])
            return
        _, topic, when, args = item
        if kind in ("poses", "poses_ns"):
            P, Q, frame = args
            if kind == "poses_ns":
                ns_list = when.tolist()
            else:
                ns_list, P, Q = self._series(when, P, Q)
            for ns, p, q in zip(ns_list, P, Q):
                self._emit(topic, "foxglove.PoseInFrame", ns, pose_in_frame(ns, p, q, frame))
        elif kind == "tf":
            P, Q, parent, child = args
            ns_list, P, Q = self._series(when, P, Q)
            for ns, p, q in zip(ns_list, P, Q):
                self._emit(topic, "foxglove.FrameTransform", ns,
                           frame_transform(ns, p, q, parent, child))
        elif kind == "line":
            name, P, color, C = args
            ents = [scene_entity(when, name, lines=[line_primitive(P, color)])]
            if C is not None:
                ents.append(scene_entity(when, f"{name}/centre",
                                         lines=[line_primitive(C, (0.6, 0.2, 0.8, 1.0))]))
            self._emit(topic, "foxglove.SceneUpdate", when, scene_update(ents))
        elif kind == "tfs":
            msg = {"transforms": [frame_transform(when, p, q, a, b) for a, b, p, q in args]}
            self._emit(topic, "foxglove.FrameTransforms", when, msg)
        elif kind == "arm":
            P, frame, thickness = args
            self._emit(topic, "foxglove.SceneUpdate", when,
                       scene_update([arm_entity(when, P, frame_id=frame, thickness=thickness)]))
        elif kind == "joints":
            names, pos, vel, eff = args
            self._emit(topic, "meshdmp.JointState", when,
                       {"timestamp": _time(when), "name": names, "position": pos.tolist(),
                        "velocity": vel.tolist(), "effort": eff.tolist()})
        elif kind == "log":
            message, level, name = args
            self._emit(topic, "foxglove.Log", when, log_message(when, message, level, name))
        elif kind == "mesh":
            V, F, name, mesh_as, source, info = args
            if mesh_as == "model":
                prim = {"models": [model_primitive(stl_bytes(V, F))]}
            else:
                prim = {"triangles": [triangle_list(V, F)]}
            ent = scene_entity(when, "mesh", metadata={"name": name},
                               models=prim.get("models", ()), triangles=prim.get("triangles", ()))
            self._emit(topic, "foxglove.SceneUpdate", when, scene_update([ent]))
            src = Path(source) if source is not None else None
            if src is not None and src.is_file():
                media = {".stl": "model/stl", ".obj": "model/obj", ".ply": "application/ply",
                         ".glb": "model/gltf-binary", ".off": "application/off"}
                self._writer.add_attachment(0, when, f"mesh/{src.name}",
                                            media.get(src.suffix.lower(),
                                                      "application/octet-stream"),
                                            src.read_bytes())
            else:
                self._writer.add_attachment(0, when, f"mesh/{name}.obj", "model/obj",
                                            obj_text(V, F, name))
            self._writer.add_metadata("mesh", {k: json.dumps(v) for k, v in info.items()})

    def _run(self) -> None:
        next_flush = time.monotonic() + self.flush_interval
        dirty = False
        q = self._queue
        try:
            while True:
                stopping = self._stop.is_set()
                while q:
                    self._write(q.popleft())
                    dirty = True
                    if time.monotonic() >= next_flush:
                        break
                if time.monotonic() >= next_flush or (stopping and not q):
                    if dirty:
                        self._writer.flush()
                        self.stats.flushes += 1
                        dirty = False
                    next_flush = time.monotonic() + self.flush_interval
                if stopping and not q:
                    break
                if not q:
                    self._stop.wait(min(self._POLL, max(0.0, next_flush - time.monotonic())))
        except BaseException as exc:  # keep the error for close(); stop writing
            self._error = exc

    # -- closing ------------------------------------------------------------------------
    def close(self) -> Path:
        """Drain the queue, finish the file (summary + indexes), rename ``.part`` -> ``.mcap``.

        Returns
        -------
        Path
            The finished recording.
        """
        if self._closed:
            return self.path
        self._closed = True
        self._stop.set()
        self._thread.join()
        if self._error is not None:
            self._file.close()
            raise RecordingError(f"recording {self.path} failed while writing: "
                                 f"{self._error!r}; the partial data is in {self.part}")
        self._writer.finish()
        self._file.flush()
        os.fsync(self._file.fileno())
        os.replace(self.part, self.path)
        self._file.close()  # releases the flock
        return self.path

    def __enter__(self) -> "Recorder":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
