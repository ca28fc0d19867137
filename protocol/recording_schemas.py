"""JSON Schemas of the messages a recording holds, written into each MCAP file.

Foxglove reads JSON-encoded messages by the JSON Schema their channel declares. These are
written from Foxglove's published definitions of its well-known messages (same field
names, types and ``required`` lists; descriptions omitted), plus ``meshdmp.JointState``
(sensor_msgs/JointState's fields). The tests check them, and every message written,
against Foxglove's official definitions (meshdmp.protocol.recording_check, ``meshdmp inspect
--validate``). The messages themselves are built by :mod:`meshdmp.protocol.recording_messages`.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

__all__ = ["SCHEMAS"]

_NUM = {"type": "number"}
_STR = {"type": "string"}
_BOOL = {"type": "boolean"}


def _object(title: str | None, props: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {"type": "object", "properties": props, "required": list(props)}
    if title:
        out["title"] = title
    return out


def _enum(title: str, names: Iterable[str]) -> dict[str, Any]:
    return {"title": title, "oneOf": [{"title": n, "const": i} for i, n in enumerate(names)]}


_TIME = _object("time", {"sec": {"type": "integer", "minimum": 0},
                      "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}})
_DURATION = _object("duration", {"sec": {"type": "integer"},
                              "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}})
_VEC3 = _object("foxglove.Vector3", {"x": _NUM, "y": _NUM, "z": _NUM})
_POINT3 = _object("foxglove.Point3", {"x": _NUM, "y": _NUM, "z": _NUM})
_QUAT = _object("foxglove.Quaternion", {"x": _NUM, "y": _NUM, "z": _NUM, "w": _NUM})
_POSE = _object("foxglove.Pose", {"position": _VEC3, "orientation": _QUAT})
_COLOR = _object("foxglove.Color", {"r": _NUM, "g": _NUM, "b": _NUM, "a": _NUM})
_INDICES = {"type": "array", "items": {"type": "integer", "minimum": 0}}


def _array(items: dict[str, Any]) -> dict[str, Any]:
    return {"type": "array", "items": items}


_PRIMITIVES = {
    "arrows": _object("foxglove.ArrowPrimitive", {
        "pose": _POSE, "shaft_length": _NUM, "shaft_diameter": _NUM, "head_length": _NUM,
        "head_diameter": _NUM, "color": _COLOR}),
    "cubes": _object("foxglove.CubePrimitive", {"pose": _POSE, "size": _VEC3, "color": _COLOR}),
    "spheres": _object("foxglove.SpherePrimitive", {"pose": _POSE, "size": _VEC3, "color": _COLOR}),
    "cylinders": _object("foxglove.CylinderPrimitive", {
        "pose": _POSE, "size": _VEC3, "bottom_scale": _NUM, "top_scale": _NUM, "color": _COLOR}),
    "lines": _object("foxglove.LinePrimitive", {
        "type": _enum("foxglove.LineType", ("LINE_STRIP", "LINE_LOOP", "LINE_LIST")),
        "pose": _POSE, "thickness": _NUM, "scale_invariant": _BOOL, "points": _array(_POINT3),
        "color": _COLOR, "colors": _array(_COLOR), "indices": _INDICES}),
    "triangles": _object("foxglove.TriangleListPrimitive", {
        "pose": _POSE, "points": _array(_POINT3), "color": _COLOR, "colors": _array(_COLOR),
        "indices": _INDICES}),
    "texts": _object("foxglove.TextPrimitive", {
        "pose": _POSE, "billboard": _BOOL, "font_size": _NUM, "scale_invariant": _BOOL,
        "color": _COLOR, "text": _STR}),
    "models": _object("foxglove.ModelPrimitive", {
        "pose": _POSE, "scale": _VEC3, "color": _COLOR, "override_color": _BOOL, "url": _STR,
        "media_type": _STR, "data": {"type": "string", "contentEncoding": "base64"}}),
}

_SCENE_ENTITY = _object("foxglove.SceneEntity", {
    "timestamp": _TIME, "frame_id": _STR, "id": _STR, "lifetime": _DURATION,
    "frame_locked": _BOOL,
    "metadata": _array(_object("foxglove.KeyValuePair", {"key": _STR, "value": _STR})),
    **{k: _array(v) for k, v in _PRIMITIVES.items()},
})
_SCENE_DELETION = _object("foxglove.SceneEntityDeletion", {
    "timestamp": _TIME, "type": _enum("foxglove.SceneEntityDeletionType", ("MATCHING_ID", "ALL")),
    "id": _STR})

_FRAME_TRANSFORM = _object("foxglove.FrameTransform", {
    "timestamp": _TIME, "parent_frame_id": _STR, "child_frame_id": _STR,
    "translation": _VEC3, "rotation": _QUAT})

#: JSON Schema documents by Foxglove schema name
SCHEMAS: dict[str, dict[str, Any]] = {
    "foxglove.PoseInFrame": _object("foxglove.PoseInFrame", {
        "timestamp": _TIME, "frame_id": _STR, "pose": _POSE}),
    "foxglove.FrameTransform": _FRAME_TRANSFORM,
    "foxglove.FrameTransforms": _object("foxglove.FrameTransforms", {
        "transforms": _array(_FRAME_TRANSFORM)}),
    "meshdmp.JointState": _object("meshdmp.JointState", {
        "timestamp": _TIME, "name": _array(_STR), "position": _array(_NUM),
        "velocity": _array(_NUM), "effort": _array(_NUM)}),
    "foxglove.SceneUpdate": _object("foxglove.SceneUpdate", {
        "deletions": _array(_SCENE_DELETION), "entities": _array(_SCENE_ENTITY)}),
    "foxglove.Log": _object("foxglove.Log", {
        "timestamp": _TIME,
        "level": _enum("foxglove.LogLevel", ("UNKNOWN", "DEBUG", "INFO", "WARNING", "ERROR", "FATAL")),
        "message": _STR, "name": _STR, "file": _STR, "line": {"type": "integer", "minimum": 0}}),
}
