"""The set-point streamer: planned records published as timed chunks.

Streams run in a **streamer process** of their own (:class:`StreamHost`), with its
own zenoh session (mode ``client``, connected to the server's session or router),
so nothing the server's main process does — answering queries, unpickling worker
results, Python's GIL — can delay a chunk. In that process one thread per stream
(:class:`Streamer`) publishes chunk ``k`` at
``start_time_ns + t_ns[first record of k] - lead_ns``, pacing with an
interruptible sleep until ``spin_us`` before the deadline and a short busy-wait
for the rest (``time.sleep`` alone is ~100 us late; spinning the whole time would
starve everything else on a 2-core machine), at ``SCHED_FIFO`` priority when the
system allows it.

Times are taken from ``time.perf_counter_ns`` and mapped to the wall clock once per
stream, so ``send_time_ns`` and ``start_time_ns`` share one monotonic time base and
a receiver computes the exact send lateness as
``send_time_ns - (start_time_ns + t_ns[0] - lead_ns)``.
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, cast

import numpy as np

from meshdmp.protocol import keys
from meshdmp.protocol import setpoints
from meshdmp.realtime import sched_fifo


@dataclass
class StreamStats:
    """What a stream did; ``lateness_ns`` has one entry per chunk sent."""

    stream_id: str
    n_setpoints: int
    chunks_sent: int = 0
    last_seq: int = -1
    reason: str = ""
    message: str = ""
    realtime: bool = False
    lateness_ns: list[int] = field(default_factory=list)

    def summary(self) -> dict[str, Any]:
        """JSON-able summary (lateness percentiles in ms)."""
        lat = np.asarray(self.lateness_ns, float) / 1e6
        pct = {f"p{q}": float(np.percentile(lat, q)) for q in (50, 99)} if lat.size else {}
        return {"stream_id": self.stream_id, "n_setpoints": self.n_setpoints,
                "chunks_sent": self.chunks_sent, "last_seq": self.last_seq,
                "reason": self.reason, "message": self.message, "realtime": self.realtime,
                "lateness_ms": {**pct, "max": float(lat.max()) if lat.size else None}}


def make_header(records: np.ndarray, meta: dict[str, Any], stream_id: str,
                server: str) -> setpoints.StreamHeader:
    """The header of a planned stream (``meta`` from ``handlers.stream_records``), starting
    ``delay_s + lead`` from now on this machine's wall clock."""
    lead = int(meta["lead_ns"])
    return setpoints.StreamHeader(
        stream_id=stream_id, rate_hz=float(meta["rate_hz"]), chunk_size=int(meta["chunk_size"]),
        n_setpoints=len(records), start_time_ns=time.time_ns() + int(meta["delay_s"] * 1e9) + lead,
        mesh=meta["mesh"], skill=meta["skill"], lead_ns=lead, server=server,
        mesh_hash=str(meta.get("mesh_hash") or ""))


class Streamer:
    """Publish one planned stream from its own thread.

    Parameters
    ----------
    session : zenoh.Session
    header : StreamHeader
        Built by :meth:`create`; its ``start_time_ns`` fixes the schedule.
    records : ndarray, dtype SETPOINT_DTYPE
    perf_origin_ns, wall_origin_ns : int
        One simultaneous reading of ``perf_counter_ns`` and ``time_ns``.
    spin_ns : int
        Busy-wait window before each deadline.
    realtime_priority : int
        If > 0, the streamer thread asks for ``SCHED_FIFO`` at this priority (Linux; needs
        CAP_SYS_NICE, e.g. root or ``docker run --cap-add SYS_NICE``); without it, or if
        refused, it runs at normal priority and ``stats.realtime`` says so. On a loaded
        machine this is what keeps the send lateness within a millisecond.
    on_done : callable(Streamer), optional
        Called from the streamer thread when the stream has ended.
    """

    def __init__(self, session: Any, header: setpoints.StreamHeader, records: np.ndarray, *,
                 perf_origin_ns: int, wall_origin_ns: int, spin_ns: int = 1_000_000,
                 realtime_priority: int = 0,
                 on_done: Callable[[Streamer], None] | None = None) -> None:
        import zenoh

        self.header = header
        self.records = records
        self.stats = StreamStats(header.stream_id, len(records))
        self._perf0 = perf_origin_ns
        self._wall0 = wall_origin_ns
        self._spin = int(spin_ns)
        self._rt = int(realtime_priority)
        self._stop = threading.Event()
        self._stop_message = "stop request"
        self._on_done = on_done
        self._pub = session.declare_publisher(
            keys.setpoints_key(header.stream_id),
            encoding=zenoh.Encoding.APPLICATION_OCTET_STREAM,
            congestion_control=zenoh.CongestionControl.BLOCK,
            priority=zenoh.Priority.REAL_TIME, express=True)
        self._ctl = session.declare_publisher(
            keys.control_key(header.stream_id), encoding=zenoh.Encoding.APPLICATION_JSON,
            congestion_control=zenoh.CongestionControl.BLOCK,
            priority=zenoh.Priority.REAL_TIME, express=True)  # same path as data: in order
        self._thread = threading.Thread(target=self._run, name=f"stream-{header.stream_id}",
                                        daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self, message: str = "stop request") -> None:
        """Ask the stream to end after the chunk in flight (reason ``stopped``, the end
        message's ``message``: why)."""
        if not self._stop.is_set():
            self._stop_message = message
        self._stop.set()

    def join(self, timeout: float | None = None) -> bool:
        self._thread.join(timeout)
        return not self._thread.is_alive()

    @property
    def running(self) -> bool:
        return self._thread.is_alive()

    def _perf_of_wall(self, wall_ns: int) -> int:
        return self._perf0 + (wall_ns - self._wall0)

    def _wait_until(self, target_perf: int) -> bool:
        """Sleep then spin until ``target_perf``; False if a stop was requested."""
        remaining = target_perf - self._spin - time.perf_counter_ns()
        if remaining > 0 and self._stop.wait(remaining / 1e9):
            return False
        if self._stop.is_set():
            return False
        while time.perf_counter_ns() < target_perf:
            pass
        return True

    def _realtime(self) -> bool:
        """Ask for SCHED_FIFO for this thread; True if granted."""
        return sched_fifo(self._rt)[0]

    def _run(self) -> None:
        h, rec, stats = self.header, self.records, self.stats
        stats.realtime = self._realtime()
        cs = h.chunk_size
        t_ns = rec["t_ns"]
        base = self._perf_of_wall(h.start_time_ns - h.lead_ns)
        try:
            # the header goes out one chunk period before the first chunk
            period = int(cs * 1e9 / h.rate_hz)
            if self._wait_until(base - period):
                self._ctl.put(h.encode())
                for s in range(0, len(rec), cs):
                    target = base + int(t_ns[s])
                    if not self._wait_until(target):
                        break
                    now = time.perf_counter_ns()
                    self._pub.put(setpoints.encode_chunk(rec[s:s + cs],
                                                  send_time_ns=self._wall0 + now - self._perf0))
                    stats.lateness_ns.append(now - target)
                    stats.chunks_sent += 1
                    stats.last_seq = int(rec["seq"][min(s + cs, len(rec)) - 1])
            stats.reason = "completed" if stats.last_seq == len(rec) - 1 else "stopped"
            stats.message = "" if stats.reason == "completed" else self._stop_message
        except Exception as exc:  # the session closed under us, or a bug: say so at the end
            stats.reason, stats.message = "error", f"{type(exc).__name__}: {exc}"
        finally:
            try:
                reason = cast(setpoints.EndReason, stats.reason)  # set just above: one of END_REASONS
                self._ctl.put(setpoints.StreamEnd(stats.last_seq, reason, stats.message,
                                           stream_id=h.stream_id, server=h.server).encode())
            except Exception:
                pass
            for pub in (self._pub, self._ctl):
                try:
                    pub.undeclare()
                except Exception:
                    pass
            if self._on_done is not None:
                self._on_done(self)


# -- the streamer process -------------------------------------------------------------------------

def watch_parent(interval: float = 0.5) -> None:
    """Exit this process when its parent dies (a killed server must not leave orphans).

    Also ignore SIGINT: Ctrl-C reaches the whole process group, and the server stops
    its children in order itself.
    """
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    parent = os.getppid()

    def run() -> None:
        while True:
            time.sleep(interval)
            if os.getppid() != parent:
                os._exit(0)

    threading.Thread(target=run, name="watch-parent", daemon=True).start()


def _host_main(conn: Any, zenoh_conf: dict[str, Any], switch_interval_s: float) -> None:
    """Entry point of the streamer process: run streams on command from the server."""
    import sys

    watch_parent()
    if switch_interval_s:
        sys.setswitchinterval(switch_interval_s)
    from meshdmp.protocol.zconfig import make_config, open_session

    send_lock = threading.Lock()

    def send(msg: tuple[Any, ...]) -> None:
        with send_lock:
            try:
                conn.send(msg)
            except (OSError, EOFError, BrokenPipeError):
                pass

    try:
        session = open_session(make_config(**zenoh_conf))
    except Exception as exc:
        send(("error", f"{type(exc).__name__}: {exc}"))
        return
    streams: dict[str, Streamer] = {}

    def done(st: Streamer) -> None:
        streams.pop(st.header.stream_id, None)
        send(("done", st.header.stream_id, st.stats.summary()))

    send(("ready", os.getpid()))
    try:
        while True:
            try:
                msg = conn.recv()
            except (EOFError, OSError):
                break
            if msg[0] == "start":
                _, header, body, spin_ns, rt = msg
                h = setpoints.StreamHeader.from_dict(header)
                records = np.frombuffer(body, setpoints.SETPOINT_DTYPE)
                try:
                    st = Streamer(session, h, records, perf_origin_ns=time.perf_counter_ns(),
                                  wall_origin_ns=time.time_ns(), spin_ns=spin_ns,
                                  realtime_priority=rt, on_done=done)
                except Exception as exc:
                    send(("done", h.stream_id, StreamStats(
                        h.stream_id, len(records), reason="error",
                        message=f"{type(exc).__name__}: {exc}").summary()))
                    continue
                streams[h.stream_id] = st
                st.start()
            elif msg[0] == "stop":
                running = streams.get(msg[1])
                if running is not None:
                    running.stop()
            elif msg[0] == "close":
                break
    finally:  # the server closes (SIGTERM, Ctrl-C) or went away
        for st in list(streams.values()):
            st.stop("server shutting down")
        for st in list(streams.values()):
            st.join(2.0)
        session.close()


class StreamHost:
    """The server's handle on its streamer process.

    Parameters
    ----------
    zenoh_conf : dict
        Keyword arguments of :func:`meshdmp.protocol.zconfig.make_config` for the streamer's
        session (see :func:`streamer_zenoh_conf`).
    spin_ns, realtime_priority : int
        Pacing settings passed to every :class:`Streamer`.
    on_done : callable(summary dict)
        Called (from a reader thread) when a stream has ended.
    """

    def __init__(self, zenoh_conf: dict[str, Any], *, spin_ns: int = 1_000_000,
                 realtime_priority: int = 0, switch_interval_s: float = 0.0,
                 on_done: Callable[[dict[str, Any]], None] | None = None) -> None:
        import multiprocessing as mp

        self._ctx = mp.get_context("spawn")
        self._args = (zenoh_conf, switch_interval_s)
        self.spin_ns, self.rt = int(spin_ns), int(realtime_priority)
        self._on_done = on_done
        self._lock = threading.Lock()
        self._running: dict[str, dict[str, Any]] = {}
        self._waiters: dict[str, threading.Event] = {}
        self._last: dict[str, dict[str, Any]] = {}
        self._proc: Any = None
        self._conn: Any = None
        self.restarts = -1

    def start(self, timeout: float = 60.0) -> None:
        """Start (or restart) the streamer process and wait until its session is open."""
        from meshdmp.errors import MeshDMPError

        parent, child = self._ctx.Pipe()
        proc = self._ctx.Process(target=_host_main, args=(child, *self._args),
                                 name="meshdmp-streamer", daemon=True)
        proc.start()
        child.close()
        if not parent.poll(timeout):
            proc.kill()
            raise MeshDMPError(f"the streamer process did not start within {timeout:g} s")
        msg = parent.recv()
        if msg[0] != "ready":
            proc.join(5)
            raise MeshDMPError(f"the streamer process failed to start: {msg[1]}")
        self._proc, self._conn = proc, parent
        self.restarts += 1
        threading.Thread(target=self._read, args=(parent,), name="meshdmp-streamer-events",
                         daemon=True).start()

    def _read(self, conn: Any) -> None:
        while True:
            try:
                msg = conn.recv()
            except (EOFError, OSError):
                break
            if msg[0] == "done":
                self._finish(msg[1], msg[2])
        # the process is gone: every stream it ran has ended
        with self._lock:
            lost = list(self._running) if conn is self._conn else []
        for sid in lost:
            self._finish(sid, {**self._running.get(sid, {}), "stream_id": sid,
                               "reason": "error", "message": "the streamer process died"})

    def _finish(self, sid: str, summary: dict[str, Any]) -> None:
        with self._lock:
            self._running.pop(sid, None)
            self._last[sid] = summary
            event = self._waiters.pop(sid, None)
        if event is not None:
            event.set()
        if self._on_done is not None:
            self._on_done(summary)

    def start_stream(self, header: setpoints.StreamHeader, records: np.ndarray) -> None:
        """Hand a planned stream to the streamer process (restarted if it had died)."""
        with self._lock:
            if self._proc is None or not self._proc.is_alive():
                self.start()
            self._running[header.stream_id] = {"stream_id": header.stream_id,
                                               "n_setpoints": len(records)}
            self._conn.send(("start", header.to_dict(), records.tobytes(), self.spin_ns,
                             self.rt))

    def running(self) -> list[str]:
        with self._lock:
            return list(self._running)

    def stop_stream(self, sid: str, timeout: float = 2.0) -> dict[str, Any]:
        """Stop a stream and wait for its summary (``last_seq``, ``reason``)."""
        with self._lock:
            if sid not in self._running:
                return self._last.get(sid, {"stream_id": sid, "last_seq": -1})
            event = self._waiters.setdefault(sid, threading.Event())
            self._conn.send(("stop", sid))
        event.wait(timeout)
        with self._lock:
            return self._last.get(sid, {"stream_id": sid, "last_seq": -1})

    def wait_idle(self, timeout: float | None = None) -> bool:
        """Wait until no stream is running."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while self.running():
            if deadline is not None and time.monotonic() > deadline:
                return False
            time.sleep(0.05)
        return True

    def close(self, timeout: float = 5.0) -> None:
        """Stop every stream (reason ``stopped``) and end the process."""
        with self._lock:
            proc, conn = self._proc, self._conn
            self._proc = None
        if proc is None:
            return
        try:
            conn.send(("close",))
        except (OSError, BrokenPipeError):
            pass
        proc.join(timeout)
        if proc.is_alive():
            proc.kill()
            proc.join(2)
        conn.close()


def streamer_zenoh_conf(mode: str, listen: list[str], connect: list[str],
                        config_file: str | None, settings: dict[str, Any],
                        streamer_mode: str = "client") -> dict[str, Any]:
    """Session settings of a server's streamer process.

    ``streamer_mode="client"``: a zenoh client of the server's own session, connected to
    its listen endpoints (``0.0.0.0``/``[::]`` replaced by the loopback address), which
    routes the publications on; a server that listens nowhere (behind a router) shares
    its connect endpoints instead. ``"peer"``: a peer listening on an ephemeral loopback
    port, so peers that learn of it by gossip connect to it directly (one hop less).
    """
    def loopback(ep: str) -> str:
        return ep.replace("/0.0.0.0:", "/127.0.0.1:").replace("/[::]:", "/[::1]:")

    targets = [loopback(e) for e in listen] if listen and mode != "client" else list(connect)
    if streamer_mode == "peer" and listen and mode == "peer":
        return {"mode": "peer", "connect": targets, "listen": ["tcp/127.0.0.1:0"],
                "multicast": False, "config_file": config_file, "extra": settings}
    return {"mode": "client", "connect": targets, "listen": [], "multicast": False,
            "config_file": config_file, "extra": settings}
