"""The messages of a recording, as JSON-able dicts (the recorder's writer thread encodes them).

One builder per message or primitive, each named after the Foxglove well-known message it
builds (its JSON Schema: :data:`meshdmp.protocol.recording_schemas.SCHEMAS`); times are Unix
nanoseconds (``ns``), positions metres, quaternions ``x y z w``.
"""

from __future__ import annotations

import base64
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    "arm_entity",
    "frame_transform",
    "joint_state",
    "line_primitive",
    "log_message",
    "model_primitive",
    "pose_in_frame",
    "scene_entity",
    "scene_update",
    "sphere_primitive",
    "triangle_list",
]

#: primitives or entities (JSON-able dicts) for a message builder
_Items = Iterable[dict[str, Any]]

#: ``foxglove.LogLevel`` by name (0: UNKNOWN)
_LOG_LEVELS = {"debug": 1, "info": 2, "warning": 3, "error": 4, "fatal": 5}


def _timestamp(ns: int) -> dict[str, int]:
    return {"sec": int(ns // 1_000_000_000), "nsec": int(ns % 1_000_000_000)}


def _xyz(p: ArrayLike) -> dict[str, float]:
    p = np.asarray(p, dtype=np.float64)
    return {"x": float(p[0]), "y": float(p[1]), "z": float(p[2])}


def _xyzw(q: ArrayLike) -> dict[str, float]:
    q = np.asarray(q, dtype=np.float64)
    return {"x": float(q[0]), "y": float(q[1]), "z": float(q[2]), "w": float(q[3])}


def _rgba(rgba: Sequence[float]) -> dict[str, float]:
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
    return {"timestamp": _timestamp(ns), "frame_id": frame_id,
            "pose": {"position": _xyz(position), "orientation": _xyzw(orientation)}}


def frame_transform(ns: int, position: ArrayLike, orientation: ArrayLike, parent: str = "world",
                    child: str = "tool") -> dict[str, Any]:
    """A ``foxglove.FrameTransform`` message (pose of ``child`` in ``parent``)."""
    return {"timestamp": _timestamp(ns), "parent_frame_id": parent, "child_frame_id": child,
            "translation": _xyz(position), "rotation": _xyzw(orientation)}


def scene_entity(ns: int, entity_id: str, *, frame_id: str = "world", lines: _Items = (),
                 triangles: _Items = (), models: _Items = (), spheres: _Items = (),
                 metadata: dict[str, str] | None = None) -> dict[str, Any]:
    """A ``foxglove.SceneEntity`` (no lifetime: stays until replaced)."""
    return {"timestamp": _timestamp(ns), "frame_id": frame_id, "id": entity_id,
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
            "scale_invariant": True, "points": [_xyz(p) for p in P], "color": _rgba(color),
            "colors": [], "indices": []}


def sphere_primitive(position: ArrayLike, diameter: float,
                     color: Sequence[float] = (1.0, 0.45, 0.05, 1.0)) -> dict[str, Any]:
    """A ``foxglove.SpherePrimitive`` of ``diameter`` (m) at ``position``."""
    d = float(diameter)
    return {"pose": {"position": _xyz(position), "orientation": _IDENTITY_POSE["orientation"]},
            "size": {"x": d, "y": d, "z": d}, "color": _rgba(color)}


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
    return {"pose": _IDENTITY_POSE, "points": [_xyz(v) for v in V], "color": _rgba(color),
            "colors": [], "indices": [int(i) for i in F.reshape(-1)]}


def model_primitive(stl_bytes: bytes,
                    color: Sequence[float] = (0.7, 0.72, 0.75, 1.0)) -> dict[str, Any]:
    """A ``foxglove.ModelPrimitive`` carrying binary STL bytes (base64 in JSON)."""
    return {"pose": _MODEL_POSE, "scale": {"x": 1.0, "y": 1.0, "z": 1.0}, "color": _rgba(color),
            "override_color": False, "url": "", "media_type": "model/stl",
            "data": base64.b64encode(stl_bytes).decode("ascii")}


def scene_update(entities: _Items) -> dict[str, Any]:
    """A ``foxglove.SceneUpdate`` adding/replacing ``entities``."""
    return {"deletions": [], "entities": list(entities)}


def log_message(ns: int, message: str, level: str = "info", name: str = "meshdmp") -> dict[str, Any]:
    """A ``foxglove.Log`` message; ``level`` one of debug, info, warning, error, fatal."""
    return {"timestamp": _timestamp(ns), "level": _LOG_LEVELS.get(level, 0), "message": str(message),
            "name": name, "file": "", "line": 0}


def joint_state(ns: int, names: list[str], position: np.ndarray, velocity: np.ndarray,
                effort: np.ndarray) -> dict[str, Any]:
    """A ``meshdmp.JointState`` message (rad, rad/s, Nm; sensor_msgs/JointState's fields)."""
    return {"timestamp": _timestamp(ns), "name": names, "position": position.tolist(),
            "velocity": velocity.tolist(), "effort": effort.tolist()}
