"""Server-side recordings: demonstrations, plans and streamed set-points as MCAP files.

Off unless configured (``[recording] dir = "..."`` in the TOML file, or
``meshdmp serve --record-dir DIR``). Every file is a :class:`meshdmp.protocol.recording.Recorder`
recording (Foxglove well-known schemas, the mesh as a ``SceneUpdate`` plus the source
mesh as an attachment, crash-safe ``*.mcap.part`` renamed on finish) and opens on its own:

==================================  ======================  ===========================================
file in DIR                         written by              topics
==================================  ======================  ===========================================
``fit-{skill_id}.mcap``             the planning worker     ``/mesh``; ``/demo`` (line) and ``/demo/pose``
                                                            (the demonstration, t from 0); ``/log``
``plan-{skill_id}-{stamp}.mcap``    the planning worker     ``/mesh``; ``/plan`` (the planned path, and
                                                            the centre path if it moves); ``/setpoints``
                                                            (every planned sample, t from 0); ``/log``
``stream-{stream_id}-{stamp}.mcap`` the server's main       ``/mesh``; ``/plan``; ``/setpoints`` (the
                                    process                 set-points as the stream sends them, stamped
                                                            at their play-out time ``start_time_ns +
                                                            t_ns``); ``/log`` (start, end reason)
==================================  ======================  ===========================================

``{stamp}`` is the UTC time ``YYYYmmddTHHMMSSZ`` plus 4 random hex digits. Metadata
record ``meshdmp`` holds ``kind`` (fit/plan/stream), ``server``, ``mesh``, ``skill`` and
what the request asked for (a plan: also ``centre``, the surface point it planned around
first, JSON ``[x, y, z]``).

Nothing here is on the 1 kHz path. Fits and plans are recorded where they are made
(the worker process, at lower CPU priority), after the reply is computed: the
``record_*`` calls only queue data, the recorder's own thread writes it, and a
background thread finishes the file, so a reply never waits for a recording. The
streamer process is never touched: the main process, which holds the planned
records, records each chunk once its scheduled send time (``start_time_ns + t_ns -
lead_ns``) is :data:`HOLD_BACK_S` in the past, and cuts the recording at the
stream's ``last_seq`` when the streamer reports the end (so a stopped stream's file
holds exactly what was sent). A killed server leaves ``*.mcap.part`` files that
hold everything up to a few tenths of a second before the kill (chunk flushes every
0.2 s); the next server start with the same folder salvages them
(:func:`meshdmp.protocol.recording.salvage_leftovers`).
"""

from __future__ import annotations

import collections
import json
import sys
import threading
import time
import uuid
from pathlib import Path
from types import SimpleNamespace
from typing import Any, Callable

import numpy as np

__all__ = ["HOLD_BACK_S", "MAX_LINE_POINTS", "StreamRecordings", "WorkerRecordings"]

#: a chunk is recorded once its scheduled send time is this far in the past (s): by then a
#: stop request has reached the main process, so nothing unsent is recorded
HOLD_BACK_S = 0.1
#: how often the stream recorder thread wakes up (s)
POLL_S = 0.05
#: at most this many points in a ``/plan`` line (longer plans are drawn with every n-th
#: sample; ``/setpoints`` always has every sample)
MAX_LINE_POINTS = 20_000
#: how long :meth:`StreamRecordings.close` waits for running streams to report their end (s)
CLOSE_GRACE_S = 1.0


def _warn(text: str) -> None:
    print(f"meshdmp serve: recording: {text}", file=sys.stderr, flush=True)


def _stamp() -> str:
    return time.strftime("%Y%m%dT%H%M%SZ", time.gmtime()) + "-" + uuid.uuid4().hex[:4]


def _line(positions: np.ndarray, centres: np.ndarray | None) -> SimpleNamespace:
    """A path for ``Recorder.record_plan``, thinned to :data:`MAX_LINE_POINTS`."""
    P = np.asarray(positions, dtype=np.float64)
    step = max(1, -(-len(P) // MAX_LINE_POINTS))
    idx = np.arange(0, len(P), step)
    if len(P) and idx[-1] != len(P) - 1:
        idx = np.append(idx, len(P) - 1)
    C = None
    if centres is not None:
        C = np.asarray(centres, dtype=np.float64)
        C = C[idx] if len(C) == len(P) and np.isfinite(C).all() else None
    return SimpleNamespace(positions=P[idx], centres=C)


def _orientations(Q: np.ndarray | None, n: int) -> np.ndarray:
    return np.tile([0.0, 0.0, 0.0, 1.0], (n, 1)) if Q is None else np.asarray(Q, float)


def _meta(d: dict[str, Any]) -> dict[str, str]:
    return {k: v if isinstance(v, str) else json.dumps(v) for k, v in d.items()
            if v is not None}


def _close(rec: Any) -> None:
    try:
        path = rec.close()
        if rec.stats.dropped or rec.stats.invalid:
            _warn(f"{path}: {rec.stats.dropped} records dropped (queue full), "
                  f"{rec.stats.invalid} not representable in JSON")
    except Exception as exc:
        _warn(f"could not finish {rec.path}: {exc}")


class WorkerRecordings:
    """Recording hooks of a planning worker process (``Catalog.recordings``).

    Parameters
    ----------
    directory : path
        Where the files go (created if missing).
    server : str
        Server id, written to the metadata.

    Notes
    -----
    The hooks never raise: a recording that cannot be written is reported on stderr
    and the fit or plan reply goes out as usual.
    """

    def __init__(self, directory: str | Path, server: str = "") -> None:
        self.directory = Path(directory)
        self.directory.mkdir(parents=True, exist_ok=True)
        self.server = server

    def fit(self, entry: Any, t: np.ndarray, positions: np.ndarray,
            skill: dict[str, Any]) -> Path | None:
        """Record a fitted demonstration: ``t (n,)`` s, ``positions (n, 3)`` m on ``entry``'s mesh.

        ``skill`` is the stored skill's summary (``id``, ``name``, ``rmse``, ...).
        """
        t = np.asarray(t, dtype=np.float64).reshape(-1)
        X = np.asarray(positions, dtype=np.float64).reshape(-1, 3)

        def fill(rec: Any) -> None:
            rec.record_demo(t - t[0], X, name=skill.get("name") or "demonstration")
            rec.record_log(0.0, f"fit skill {skill['id']} on {entry.name}: {len(t)} samples "
                           f"over {t[-1] - t[0]:.3f} s, reproduction RMSE {skill.get('rmse')}")

        return self._write(f"fit-{skill['id']}", entry, fill, kind="fit", skill=skill["id"],
                           skill_name=skill.get("name"), rmse=skill.get("rmse"),
                           period=skill.get("period"), n_basis=skill.get("n_basis"),
                           n_samples=len(t))

    def plan(self, entry: Any, plan: Any) -> Path | None:
        """Record a plan (:class:`meshdmp.server.handlers.Plan`): path and every sample."""
        n = len(plan.t)

        def fill(rec: Any) -> None:
            rec.record_plan(_line(plan.positions, plan.centres), t=0.0, name="plan")
            rec.record_setpoints(np.asarray(plan.t, float), plan.positions,
                                 _orientations(plan.orientations, n))
            rec.record_log(0.0, f"plan of skill {plan.skill} on {entry.name}: {n} samples at "
                           f"dt {plan.dt:g} s, planned in {plan.seconds:.3f} s"
                           + (f"; tool clearance {plan.clearance}" if plan.clearance else ""))

        return self._write(f"plan-{plan.skill}-{_stamp()}", entry, fill, kind="plan",
                           skill=plan.skill, n_samples=n, dt=plan.dt,
                           plan_seconds=plan.seconds, clearance=plan.clearance,
                           orientations=plan.orientations is not None,
                           centre=plan.centres[0].tolist() if n and np.isfinite(
                               plan.centres[0]).all() else None)

    def _write(self, stem: str, entry: Any, fill: Callable[[Any], None],
               **meta: Any) -> Path | None:
        from meshdmp.protocol.recording import Recorder

        source = None if str(entry.source).startswith("builtin:") else entry.source
        try:
            rec = Recorder(self.directory / f"{stem}.mcap", mesh=entry.mesh, mesh_source=source,
                           salvage=False, metadata=_meta({"server": self.server,
                                                          "mesh": entry.name,
                                                          "mesh_source": entry.source, **meta}))
        except Exception as exc:
            _warn(f"cannot open {stem}.mcap in {self.directory}: {exc}")
            return None
        try:
            fill(rec)
        except Exception as exc:
            _warn(f"{rec.path}: {type(exc).__name__}: {exc}")
        # finish in the background (non-daemon: a worker that exits normally completes it)
        threading.Thread(target=_close, args=(rec,), name="meshdmp-recording-close").start()
        return rec.path


class _StreamFile:
    """One stream being recorded (state of :class:`StreamRecordings`' thread)."""

    def __init__(self, rec: Any, header: Any, records: np.ndarray) -> None:
        self.rec, self.header, self.records = rec, header, records
        self.t_ns = records["t_ns"]
        cs = max(1, int(header.chunk_size))
        self.chunk = cs
        self.chunk_t = self.t_ns[::cs]
        self.recorded = 0

    def scheduled(self, now_ns: int) -> int:
        """Set-points whose chunk was due for sending at least HOLD_BACK_S before ``now_ns``."""
        h = self.header
        due = now_ns - int(HOLD_BACK_S * 1e9) - h.start_time_ns + h.lead_ns
        k = int(np.searchsorted(self.chunk_t, due, side="right"))
        return min(len(self.records), k * self.chunk)

    def advance(self, n: int) -> None:
        """Record set-points ``recorded .. n - 1``."""
        if n > self.recorded:
            r = self.records[self.recorded:n]
            self.rec.record_setpoints(r["t_ns"] / 1e9, r["position"], r["orientation"])
            self.recorded = n


class StreamRecordings:
    """Records the set-points of every stream the server sends (main process).

    Parameters
    ----------
    directory : path
        Where the files go (created; leftover ``*.mcap.part`` files of a killed server
        are salvaged first, see :attr:`salvaged`).
    meshes : list of MeshSpec
        The served meshes (loaded here lazily, once, for the ``/mesh`` topic).
    server : str
        Server id, written to the metadata.

    Notes
    -----
    :meth:`stream_started` and :meth:`stream_done` only queue; one thread
    (``meshdmp-stream-recording``) opens the files, loads meshes and records.
    """

    def __init__(self, directory: str | Path, meshes: list[Any], server: str = "") -> None:
        from meshdmp.protocol.recording import salvage_leftovers

        self.directory = Path(directory)
        self.directory.mkdir(parents=True, exist_ok=True)
        self.salvaged = salvage_leftovers(self.directory)
        for s in self.salvaged:
            _warn(f"salvaged a leftover recording {s.part.name} -> "
                  f"{s.output.name if s.output else 'nothing'} ({s.messages} messages)")
        self.server = server
        self._specs = {m.name: m for m in meshes}
        self._meshes: dict[str, Any] = {}
        self._inbox: collections.deque[Any] = collections.deque()
        self._active: dict[str, _StreamFile] = {}
        self._early_end: dict[str, dict[str, Any]] = {}
        self.files: list[Path] = []
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="meshdmp-stream-recording",
                                        daemon=True)
        self._thread.start()

    # -- called by the server (cheap) ---------------------------------------------------------
    def stream_started(self, header: Any, records: np.ndarray, meta: dict[str, Any]) -> None:
        """A stream was handed to the streamer: ``header`` (StreamHeader), its records."""
        self._inbox.append(("start", header, records, meta))
        self._wake.set()

    def stream_done(self, summary: dict[str, Any]) -> None:
        """The streamer reported a stream's end (``stream_id``, ``last_seq``, ``reason``, ...)."""
        self._inbox.append(("done", summary))
        self._wake.set()

    def close(self, timeout: float = 30.0) -> None:
        """Finish every recording (streams still running are cut at what was due)."""
        self._stop.set()
        self._wake.set()
        self._thread.join(timeout)

    # -- the recording thread -----------------------------------------------------------------
    def _mesh(self, name: str) -> Any:
        if name not in self._meshes:
            spec = self._specs.get(name)
            mesh = None
            if spec is not None:
                import meshdmp
                from meshdmp import surfaces

                try:
                    mesh = surfaces.builtin(spec.builtin) if spec.builtin else \
                        meshdmp.load_mesh(spec.file, repair=spec.repair)
                except Exception as exc:
                    _warn(f"cannot load mesh {name!r} for the recordings: {exc}")
            self._meshes[name] = (mesh, None if spec is None or spec.builtin else spec.file)
        return self._meshes[name]

    def _open(self, header: Any, records: np.ndarray, meta: dict[str, Any]) -> None:
        from meshdmp.protocol.recording import Recorder

        sid = header.stream_id
        mesh, source = self._mesh(header.mesh)
        path = self.directory / f"stream-{sid}-{_stamp()}.mcap"
        try:
            rec = Recorder(path, mesh=mesh, mesh_source=source, salvage=False,
                           t0_ns=header.start_time_ns,
                           metadata=_meta({"kind": "stream", "server": self.server,
                                           "mesh": header.mesh, "skill": header.skill,
                                           "stream_id": sid, "n_setpoints": len(records),
                                           "rate_hz": header.rate_hz,
                                           "chunk_size": header.chunk_size,
                                           "lead_ns": header.lead_ns,
                                           "start_time_ns": header.start_time_ns,
                                           "plan_seconds": meta.get("plan_seconds"),
                                           "clearance": meta.get("clearance")}))
        except Exception as exc:
            _warn(f"cannot record stream {sid}: {exc}")
            return
        rec.record_plan(_line(records["position"], None), t=0.0, name="plan")
        rec.record_log(None, f"stream {sid} of skill {header.skill} on {header.mesh}: "
                       f"{len(records)} set-points at {header.rate_hz:g} Hz in chunks of "
                       f"{header.chunk_size}, sent {header.lead_ns / 1e6:g} ms ahead")
        self._active[sid] = _StreamFile(rec, header, records)
        early = self._early_end.pop(sid, None)
        if early is not None:
            self._end(early)

    def _end(self, summary: dict[str, Any], *, closing: bool = False) -> None:
        sid = str(summary.get("stream_id"))
        st = self._active.pop(sid, None)
        if st is None:
            if not closing:
                self._early_end[sid] = summary  # the end overtook the start
            return
        last = summary.get("last_seq")
        n = st.scheduled(time.time_ns() + int(HOLD_BACK_S * 1e9)) if last is None else \
            min(len(st.records), int(last) + 1)
        if n < st.recorded:
            st.rec.record_log(None, f"{st.recorded - n} recorded set-points after seq {n - 1} "
                              "were not sent", "warning")
        st.advance(n)
        reason = summary.get("reason") or ("server closing" if closing else "unknown")
        level = "info" if reason == "completed" else "warning"
        why = f"{reason} ({summary['message']})" if summary.get("message") else reason
        st.rec.record_log(None, f"stream {sid} ended: {why}; last_seq {n - 1}, chunks sent "
                          f"{summary.get('chunks_sent')}, send lateness (ms) "
                          f"{summary.get('lateness_ms')}", level)
        _close(st.rec)
        self.files.append(st.rec.path)

    def _run(self) -> None:
        grace_until: float | None = None
        while True:
            while self._inbox:
                item = self._inbox.popleft()
                try:
                    if item[0] == "start":
                        self._open(*item[1:])
                    else:
                        self._end(item[1])
                except Exception as exc:  # never let a recording bug stop the others
                    _warn(f"{type(exc).__name__}: {exc}")
            now = time.time_ns()
            for st in list(self._active.values()):
                try:
                    st.advance(st.scheduled(now))
                except Exception as exc:
                    _warn(f"{type(exc).__name__}: {exc}")
            if self._stop.is_set():
                if grace_until is None:
                    grace_until = time.monotonic() + CLOSE_GRACE_S
                if not self._active or time.monotonic() > grace_until:
                    for sid in list(self._active):
                        self._end({"stream_id": sid}, closing=True)
                    return
            self._wake.wait(POLL_S)
            self._wake.clear()
