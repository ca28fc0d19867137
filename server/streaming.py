"""The set-point streamer: planned records published as timed chunks.

A stream is planned completely before it starts (in a worker process), then one
thread per stream publishes chunk ``k`` at
``start_time_ns + t_ns[first record of k] - lead_ns`` on the server's clock,
pacing with an interruptible sleep until ``spin_us`` before the deadline and a
short busy-wait for the rest (``time.sleep`` alone is ~100 us late; spinning the
whole time would starve everything else on a 2-core machine).

Times are taken from ``time.perf_counter_ns`` and mapped to the wall clock once at
creation, so ``send_time_ns`` and ``start_time_ns`` share one monotonic time base
and a receiver computes the exact send lateness as
``send_time_ns - (start_time_ns + t_ns[0] - lead_ns)``.
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from meshdmp.protocol import keys
from meshdmp.protocol import setpoints as sp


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

    def __init__(self, session: Any, header: sp.StreamHeader, records: np.ndarray, *,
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

    @classmethod
    def create(cls, session: Any, records: np.ndarray, meta: dict[str, Any], stream_id: str,
               server: str, spin_ns: int, realtime_priority: int = 0,
               on_done: Callable[[Streamer], None] | None = None) -> Streamer:
        """Schedule a planned stream (``meta`` from ``handlers.stream_records``)."""
        perf0, wall0 = time.perf_counter_ns(), time.time_ns()
        lead = int(meta["lead_ns"])
        header = sp.StreamHeader(
            stream_id=stream_id, rate_hz=float(meta["rate_hz"]),
            chunk_size=int(meta["chunk_size"]), n_setpoints=len(records),
            start_time_ns=wall0 + int(meta["delay_s"] * 1e9) + lead, mesh=meta["mesh"],
            skill=meta["skill"], lead_ns=lead, server=server)
        return cls(session, header, records, perf_origin_ns=perf0, wall_origin_ns=wall0,
                   spin_ns=spin_ns, realtime_priority=realtime_priority, on_done=on_done)

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        """Ask the stream to end after the chunk in flight (reason ``stopped``)."""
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
        if self._rt <= 0 or not hasattr(os, "sched_setscheduler"):
            return False
        try:
            prio = min(self._rt, os.sched_get_priority_max(os.SCHED_FIFO))
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(prio))
            return True
        except (OSError, ValueError):
            return False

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
                    self._pub.put(sp.encode_chunk(rec[s:s + cs],
                                                  send_time_ns=self._wall0 + now - self._perf0))
                    stats.lateness_ns.append(now - target)
                    stats.chunks_sent += 1
                    stats.last_seq = int(rec["seq"][min(s + cs, len(rec)) - 1])
            stats.reason = "completed" if stats.last_seq == len(rec) - 1 else "stopped"
            stats.message = "" if stats.reason == "completed" else "stop request"
        except Exception as exc:  # the session closed under us, or a bug: say so at the end
            stats.reason, stats.message = "error", f"{type(exc).__name__}: {exc}"
        finally:
            try:
                self._ctl.put(sp.StreamEnd(stats.last_seq, stats.reason, stats.message).encode())
            except Exception:
                pass
            for pub in (self._pub, self._ctl):
                try:
                    pub.undeclare()
                except Exception:
                    pass
            if self._on_done is not None:
                self._on_done(self)
