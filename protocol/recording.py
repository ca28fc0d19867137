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

The jobs live in one module each; this one is the recorder and re-exports the public names:

* :mod:`~meshdmp.protocol.recording_schemas`: the JSON Schemas written into the file;
* :mod:`~meshdmp.protocol.recording_messages`: the message builders (plain dicts);
* :mod:`~meshdmp.protocol.recording_mesh`: the workpiece as STL / OBJ bytes;
* :mod:`~meshdmp.protocol.recording_reader`: the linear read (:func:`read_recording`,
  :func:`summarize`);
* :mod:`~meshdmp.protocol.recording_salvage`: the salvage of a dead writer's ``.part``;
* here: :class:`Recorder`, the queue and its writer thread.

Times: each ``record_*`` takes ``t`` in seconds on the recorder's time line,
whose zero is :attr:`Recorder.t0_ns` (Unix ns; default: when the recorder was
created); the message log time, publish time and ``timestamp`` field are
``t0_ns + round(t * 1e9)``.  Floats are written with ``repr`` precision, so
values read back equal the values recorded.
"""

from __future__ import annotations

import collections
import fcntl
import json
import os
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable

import numpy as np
from numpy.typing import ArrayLike

from meshdmp.errors import RecordingError

from .recording_mesh import mesh_attachment, stl_bytes
from .recording_messages import (
    arm_entity,
    frame_transform,
    joint_state,
    line_primitive,
    log_message,
    model_primitive,
    pose_in_frame,
    scene_entity,
    scene_update,
    triangle_list,
)
from .recording_reader import Recording, TopicInfo, read_recording, summarize
from .recording_salvage import SalvageResult, salvage, salvage_leftovers, set_aside
from .recording_schemas import SCHEMAS

__all__ = [
    "DEFAULT_TOPICS",
    "Recorder",
    "RecorderStats",
    "Recording",
    "RecordingError",
    "SCHEMAS",
    "SalvageResult",
    "TopicInfo",
    "read_recording",
    "salvage",
    "salvage_leftovers",
    "summarize",
]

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
        self.salvaged = [set_aside(r, self.path) for r in self.salvaged]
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
                       joint_state(when, names, pos, vel, eff))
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
            self._writer.add_attachment(0, when, *mesh_attachment(V, F, name, source))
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
