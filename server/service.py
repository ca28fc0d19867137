"""The MeshDMP planning server: zenoh queryables, worker processes, set-point streams.

Threads of the main process:

* zenoh's callback threads only hand each query to a small thread pool (no zenoh
  call is made from inside a callback);
* the thread pool decodes cheap requests and answers them (mesh list, skills,
  stop, status), and forwards numerics (fit, plan, stream planning, warm-up) to
  the worker processes (:class:`~meshdmp.server.workers.WorkerPool`), replying
  when their future completes;
* the streams run in a separate streamer process
  (:class:`~meshdmp.server.streaming.StreamHost`) with its own zenoh session, so
  nothing here can delay a set-point; a reader thread collects its reports;
* one thread relaying warm-up progress from the workers.

Every query gets a reply (a result or a structured error) and is dropped after
it (``with query:``); an exception in a handler becomes an ``internal`` error
reply, never a dead server.
"""

from __future__ import annotations

import collections
import itertools
import queue
import sys
import threading
import time
import uuid
from concurrent.futures import Future, ThreadPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from meshdmp.protocol.zconfig import make_config, open_session
from meshdmp.errors import LimitExceededError, NotFoundError, ProtocolError
from meshdmp.limits import MotionLimits, motion_peaks
from meshdmp.protocol import binary_parts
from meshdmp.protocol import keys
from meshdmp.protocol import messages
from meshdmp.protocol import setpoints

from . import handlers, workers
from .config import ServerConfig
from .store import SQLStore
from .store_backends import open_store
from .streaming import StreamHost, make_header, streamer_zenoh_conf

#: query kinds answered in the main process (cheap), and forwarded to workers
LIGHT = ("meshes", "skills_list", "skill_get", "skill_delete", "stream_stop", "status")
HEAVY = ("fit", "plan", "stream_start", "warmup", "geometry")
#: minimum time between two warm-up progress replies, s
PROGRESS_INTERVAL = 0.2


class _Reply:
    """One query being answered: a lock so progress and final replies never interleave."""

    def __init__(self, query: Any, key: str) -> None:
        self.query, self.key = query, key
        self.lock = threading.Lock()
        self.closed = False
        self.progress: dict[int, tuple[int, int]] = {}
        self.last_progress = 0.0

    def send(self, payloads: list[bytes], *, final: bool = True) -> None:
        import zenoh

        with self.lock:
            if self.closed:
                return
            try:
                for p in payloads:  # JSON replies, or binary parts (by their magic)
                    binary = binary_parts.is_binary_part(p)
                    self.query.reply(self.key, p, encoding=zenoh.Encoding.APPLICATION_OCTET_STREAM
                                     if binary else zenoh.Encoding.APPLICATION_JSON)
            finally:
                if final:
                    self.closed = True
                    self.query.drop()


class Server:
    """A running MeshDMP server (use as a context manager, or ``start()``/``close()``).

    Parameters
    ----------
    config : ServerConfig
    """

    def __init__(self, config: ServerConfig) -> None:
        self.config = config
        self.id = config.server_id
        self.pool = workers.WorkerPool(config)
        self.store: SQLStore | None = None
        self.session: Any = None
        self.mesh_infos: dict[str, dict[str, Any]] = {}
        self._threads: ThreadPoolExecutor | None = None
        self._entities: list[Any] = []
        self._token: Any = None
        self.streams: StreamHost | None = None
        self._finished: collections.deque[dict[str, Any]] = collections.deque(maxlen=32)
        self._streams_lock = threading.Lock()
        self._pending = 0
        self._pending_lock = threading.Lock()
        self._warmups: dict[int, _Reply] = {}
        self._tokens = itertools.count(1)
        self._closing = threading.Event()
        self._progress_thread: threading.Thread | None = None
        self.recordings: Any = None  # recorder.StreamRecordings when config.record_dir is set
        self.started_ns = 0
        #: stream id -> (monotonic arrival, BridgeState): the bridges waiting for streams
        self._bridges: collections.OrderedDict[str, tuple[float, setpoints.BridgeState]] = \
            collections.OrderedDict()
        self._bridges_lock = threading.Lock()

    # -- life cycle ---------------------------------------------------------------------------
    def start(self) -> Server:
        """Start workers (meshes loaded, centres warmed), open the session, declare keys."""
        self.store = open_store(self.config.skills_db, self.config.database_options(),
                                on_change=self.log)
        try:
            self.mesh_infos = self.pool.start()
            if self.config.record_dir:
                from .recorder import StreamRecordings

                self.recordings = StreamRecordings(self.config.record_dir, self.config.meshes,
                                                   self.id)
            self._threads = ThreadPoolExecutor(max_workers=4, thread_name_prefix="meshdmp-req")
            self._progress_thread = threading.Thread(target=self._relay_progress,
                                                     name="meshdmp-progress", daemon=True)
            self._progress_thread.start()
            c = self.config
            self.session = open_session(zenoh_config(c))
            s = self.session
            self.streams = StreamHost(
                streamer_zenoh_conf(c.mode, c.listen, c.connect, c.zenoh_config,
                                    c.zenoh_settings, c.streamer_mode),
                spin_ns=c.spin_us * 1000, realtime_priority=c.realtime_priority,
                switch_interval_s=c.switch_interval_ms / 1000.0, on_done=self._stream_done)
            self.streams.start()
            for name in self.mesh_infos:
                for kind, key, complete in (("meshes", keys.meshes_key(name), False),
                                            ("geometry", keys.geometry_key(name), True),
                                            ("fit", keys.fit_key(name), True),
                                            ("plan", keys.plan_key(name), True),
                                            ("stream_start", keys.stream_start_key(name), True),
                                            ("warmup", keys.warmup_key(name), False)):
                    self._declare(kind, key, name, complete)
            self._declare("skills_list", keys.SKILLS_LIST, None, False)
            self._declare("skill_get", keys.SKILLS_GET, None, False)
            self._declare("skill_delete", keys.SKILLS_DELETE, None, False)
            self._declare("stream_stop", keys.STREAM_STOP_ALL, None, False)
            self._declare("status", keys.status_key(self.id), None, True)
            self._entities.append(s.declare_subscriber(keys.BRIDGE_STATE_ALL,
                                                       self._on_bridge_state))
            self._token = s.liveliness().declare_token(keys.server_token(self.id))
            self.started_ns = time.time_ns()
        except BaseException:
            self.close()
            raise
        return self

    def _declare(self, kind: str, key: str, mesh: str | None, complete: bool) -> None:
        def callback(query: Any, kind: str = kind, key: str = key,
                     mesh: str | None = mesh) -> None:
            self._on_query(kind, key, mesh, query)

        self._entities.append(self.session.declare_queryable(key, callback, complete=complete))

    def __enter__(self) -> Server:
        return self.start()

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def close(self) -> None:
        """End streams (``stopped``, "server shutting down"), withdraw the liveliness
        token, close everything.

        The streams end first, so that a receiver gets their end message before it sees the
        server go (it would take that for a failure). The zenoh session is closed whatever
        happens before (an open session keeps the interpreter from exiting).
        """
        self._closing.set()
        try:
            if self.streams is not None:
                self.streams.close()  # running streams end with reason "stopped"
            if self._token is not None:
                _quietly(self._token.undeclare)
                self._token = None
            if self.recordings is not None:
                self.recordings.close()
            for e in self._entities:
                _quietly(e.undeclare)
            self._entities.clear()
            if self._threads is not None:
                self._threads.shutdown(wait=True, cancel_futures=True)
                self._threads = None
            self.pool.close()
            if self._progress_thread is not None:
                self._progress_thread.join(timeout=2.0)
            if self.store is not None:
                self.store.close()
        finally:
            if self.session is not None:
                session, self.session = self.session, None
                session.close()

    def log(self, message: str) -> None:
        """One line on stderr (the server's log), naming this server."""
        print(f"meshdmp server {self.id}: {message}", file=sys.stderr, flush=True)

    def serve_forever(self, stop: threading.Event | None = None) -> None:
        """Block until ``stop`` is set (or KeyboardInterrupt)."""
        stop = stop or threading.Event()
        try:
            while not stop.wait(0.5):
                pass
        except KeyboardInterrupt:
            pass

    # -- dispatch ------------------------------------------------------------------------------
    def _on_query(self, kind: str, key: str, mesh: str | None, query: Any) -> None:
        """zenoh callback: hand the query to a thread (no zenoh call here)."""
        executor = self._threads
        if executor is None or self._closing.is_set():
            query.drop()
            return
        try:
            executor.submit(self._handle, kind, key, mesh, query)
        except RuntimeError:  # shutting down
            query.drop()

    def _reply_key(self, kind: str, key: str, query: Any) -> str:
        if kind == "stream_stop":
            qkey = str(query.key_expr)
            return qkey if "*" not in qkey else f"{keys.PREFIX}/stream/{self.id}/stop"
        return key

    def _handle(self, kind: str, key: str, mesh: str | None, query: Any) -> None:
        reply = _Reply(query, self._reply_key(kind, key, query))
        try:
            payload = query.payload.to_bytes() if query.payload is not None else b""
            if kind in LIGHT:
                reply.send([messages.encode(self._light(kind, mesh, payload, query))])
                return
            with self._pending_lock:
                if self._pending >= self.config.max_pending:
                    raise _Busy(f"{self.id} has {self._pending} requests queued for its "
                                f"{self.pool.n} planning worker(s); retry later")
                self._pending += 1
            try:
                self._submit_heavy(kind, mesh, payload, reply)
            except BaseException:
                with self._pending_lock:
                    self._pending -= 1
                raise
        except _Busy as exc:
            reply.send([messages.encode(messages.error_reply(self.id, messages.BUSY, str(exc)))])
        except Exception as exc:
            reply.send([messages.encode(messages.error_reply_for(self.id, exc))])

    def _light(self, kind: str, mesh: str | None, payload: bytes, query: Any) -> dict[str, Any]:
        assert self.store is not None
        if kind == "meshes":
            return handlers.handle_meshes(self.mesh_infos, mesh or "",
                                          messages.MeshesRequest.decode(payload), self.id)
        if kind == "skills_list":
            return handlers.handle_skills_list(self.store, messages.SkillsListRequest.decode(payload),
                                               self.id)
        if kind == "skill_get":
            return handlers.handle_skill_get(self.store, messages.SkillGetRequest.decode(payload),
                                             self.id)
        if kind == "skill_delete":
            req = messages.SkillDeleteRequest.decode(payload)
            return handlers.handle_skill_delete(self.store, req, self.id)
        if kind == "stream_stop":
            messages.StreamStopRequest.decode(payload)
            return self._stop_streams(str(query.key_expr))
        if kind == "status":
            messages.Request.decode(payload)
            return self.status()
        raise AssertionError(kind)  # pragma: no cover

    def _submit_heavy(self, kind: str, mesh: str | None, payload: bytes, reply: _Reply) -> None:
        if kind == "warmup":
            token = next(self._tokens)
            self._warmups[token] = reply
            try:
                futures = self.pool.broadcast(workers.run_warmup, mesh, payload, token)
            except BaseException:
                self._warmups.pop(token, None)
                raise
            remaining = [len(futures)]
            lock = threading.Lock()

            def one_done(_f: Future[Any]) -> None:
                with lock:
                    remaining[0] -= 1
                    last = remaining[0] == 0
                if last:
                    self._submit_done(lambda: self._finish_warmup(token, futures, reply))

            for f in futures:
                f.add_done_callback(one_done)
            return
        fn = {"fit": workers.run_fit, "plan": workers.run_plan, "geometry": workers.run_geometry,
              "stream_start": workers.run_stream_plan}[kind]
        future = self.pool.submit(fn, mesh, payload)
        future.add_done_callback(
            lambda f: self._submit_done(lambda: self._finish(kind, f, reply)))

    def _submit_done(self, fn: Any) -> None:
        """Run a completion off the pool's management thread (it must not block)."""
        executor = self._threads
        try:
            if executor is None:
                raise RuntimeError
            executor.submit(fn)
        except RuntimeError:  # shutting down: answer from here, briefly
            fn()

    def _result(self, future: Future[Any]) -> Any:
        try:
            return future.result()
        except BrokenProcessPool:
            self.pool.note_broken()
            raise RuntimeError("a planning worker died while handling this request; the "
                               "server restarted its workers, retry") from None

    def _finish(self, kind: str, future: Future[Any], reply: _Reply) -> None:
        with self._pending_lock:
            self._pending -= 1
        try:
            result = self._result(future)
            if kind == "stream_start":
                payloads = [self._start_stream(*result)]
            else:
                payloads = result
        except Exception as exc:
            payloads = [messages.encode(messages.error_reply_for(self.id, exc))]
        reply.send(payloads)

    def _finish_warmup(self, token: int, futures: list[Future[Any]], reply: _Reply) -> None:
        with self._pending_lock:
            self._pending -= 1
        self._warmups.pop(token, None)
        try:
            results = [messages.decode_reply(self._result(f)[0]) for f in futures]
            bad = [r for r in results if not r["ok"]]
            if bad:
                payload = messages.encode(bad[0])
            else:
                final = dict(results[0])
                final["workers"] = len(results)
                final["seconds"] = max(r.get("seconds", 0.0) for r in results)
                payload = messages.encode(final)
        except Exception as exc:
            payload = messages.encode(messages.error_reply_for(self.id, exc))
        reply.send([payload])

    def _relay_progress(self) -> None:
        q = self.pool.progress
        while not self._closing.is_set():
            try:
                token, pid, done, total = q.get(timeout=0.2)
            except queue.Empty:
                continue
            except (EOFError, OSError, ValueError):
                return
            reply = self._warmups.get(token)
            if reply is None:
                continue
            reply.progress[pid] = (done, total)
            now = time.monotonic()
            if now - reply.last_progress < PROGRESS_INTERVAL and done < total:
                continue
            reply.last_progress = now
            d = sum(v[0] for v in reply.progress.values())
            t = sum(v[1] for v in reply.progress.values())
            reply.send([messages.encode(messages.ok_reply(self.id, type="progress", done=d, total=t,
                                                workers_reporting=len(reply.progress)))],
                       final=False)

    # -- bridges ------------------------------------------------------------------------------
    #: a bridge state older than this is not an announcement any more (s; bridges publish
    #: at ~25 Hz)
    BRIDGE_FRESH_S = 2.0
    MAX_BRIDGES = 1024

    def _on_bridge_state(self, sample: Any) -> None:
        try:
            st = setpoints.decode_bridge_state(sample.payload.to_bytes())
        except ProtocolError:
            return
        with self._bridges_lock:
            self._bridges.pop(st.stream_id, None)
            if not (st.final or st.state == "done"):
                self._bridges[st.stream_id] = (time.monotonic(), st)
                while len(self._bridges) > self.MAX_BRIDGES:
                    self._bridges.popitem(last=False)

    def bridge_limits(self, stream_id: str) -> MotionLimits | None:
        """The limits a bridge waiting for ``stream_id`` announced (None: no bridge seen
        in the last :attr:`BRIDGE_FRESH_S` seconds, or unreadable limits)."""
        with self._bridges_lock:
            seen = self._bridges.get(stream_id)
        if seen is None or time.monotonic() - seen[0] > self.BRIDGE_FRESH_S:
            return None
        try:
            return MotionLimits.from_dict(seen[1].limits, ignore_unknown=True)
        except (TypeError, ValueError):
            return None

    def _check_bridge_limits(self, sid: str, records: Any) -> bytes | None:
        """An error reply if the plan exceeds the announced limits of ``sid``'s bridge."""
        limits = self.bridge_limits(sid)
        if limits is None:
            return None
        peaks = motion_peaks(records["t_ns"] / 1e9, records["position"], records["orientation"],
                             records["velocity"])
        try:
            limits.check(peaks, what=f"the plan for stream {sid!r} (the limits its bridge "
                                     "announced)")
        except LimitExceededError as exc:
            return messages.encode(messages.error_reply_for(self.id, exc))
        return None

    # -- streams ------------------------------------------------------------------------------
    def _start_stream(self, records: Any, meta: Any) -> bytes:
        if records is None:
            return bytes(meta)  # an encoded error reply from the worker
        assert self.streams is not None
        sid = meta["stream_id"] or ("s" + uuid.uuid4().hex[:12])
        refused = self._check_bridge_limits(sid, records)
        if refused is not None:
            return refused
        with self._streams_lock:
            if sid in self.streams.running():
                return messages.encode(messages.error_reply(
                    self.id, messages.INVALID, f"stream {sid!r} is already running on {self.id}; "
                    "stop it first or choose another stream_id"))
            if self._closing.is_set():
                return messages.encode(messages.error_reply(self.id, messages.BUSY,
                                                  f"{self.id} is shutting down"))
            header = make_header(records, meta, sid, self.id)
            self.streams.start_stream(header, records)
            if self.recordings is not None:
                self.recordings.stream_started(header, records, meta)
        extra = {"clearance": meta["clearance"]} if meta.get("clearance") else {}
        extra.update(meta.get("report") or {})  # peaks, limits, tool_orientation, time_scaling
        return messages.encode(messages.ok_reply(
            self.id, stream_id=sid, setpoints_key=keys.setpoints_key(sid),
            control_key=keys.control_key(sid), header=header.to_dict(),
            plan_seconds=meta.get("plan_seconds"), **extra))

    def _stream_done(self, summary: dict[str, Any]) -> None:
        with self._streams_lock:
            self._finished.append(summary)
        if self.recordings is not None:
            self.recordings.stream_done(summary)

    def _stop_streams(self, query_key: str) -> dict[str, Any]:
        import zenoh

        assert self.streams is not None
        wanted = zenoh.KeyExpr(query_key)
        hits = [sid for sid in self.streams.running()
                if wanted.intersects(zenoh.KeyExpr(keys.stream_stop_key(sid)))]
        if not hits and "*" not in query_key:
            raise NotFoundError(
                f"no stream {keys.stream_id_of(query_key)!r} is running on {self.id}")
        stopped = [self.streams.stop_stream(sid) for sid in hits]
        return messages.ok_reply(self.id, stopped=[{"stream_id": s["stream_id"],
                                               "last_seq": s.get("last_seq", -1)}
                                              for s in stopped])

    def wait_streams(self, timeout: float | None = None) -> bool:
        """Wait until no stream is running (True) or ``timeout`` passes (False)."""
        return self.streams is None or self.streams.wait_idle(timeout)

    def status(self) -> dict[str, Any]:
        """Server status: meshes, workers, pending requests, running and recent streams, and
        the skill store (``store``: back-end, URL, ``available``, outages so far)."""
        running = self.streams.running() if self.streams is not None else []
        with self._streams_lock:
            finished = list(self._finished)
        return messages.ok_reply(self.id, meshes=sorted(self.mesh_infos), workers=self.pool.n,
                            worker_restarts=self.pool.restarts, pending=self._pending,
                            streamer_restarts=self.streams.restarts if self.streams else 0,
                            started_ns=self.started_ns, streams=running, finished=finished,
                            python=sys.version.split()[0],
                            store=self.store.health() if self.store is not None else None)


def zenoh_config(config: ServerConfig) -> Any:
    """The ``zenoh.Config`` of a server's session (nothing is opened)."""
    c = config
    return make_config(mode=c.mode, listen=c.listen, connect=c.connect, multicast=c.multicast,
                       config_file=c.zenoh_config, extra=c.zenoh_settings)


class _Busy(Exception):
    pass


def _quietly(fn: Any) -> None:
    try:
        fn()
    except Exception:
        pass
