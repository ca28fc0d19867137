"""Receiving a set-point stream: :class:`StreamReceiver` subscribes to one stream's keys and
collects what arrives into a :class:`StreamReport` (gaps, reordering, lateness, latency, the
robot-side bridge's final state, whether the server went away).

The receiver is given a zenoh session (:meth:`meshdmp.client.client.Client.open_stream` passes
the client's); the set-point chunks and control messages it decodes are
:mod:`meshdmp.protocol.setpoints`.
"""

from __future__ import annotations

import queue
import time
import uuid
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from meshdmp.errors import ProtocolError, ServiceTimeoutError
from meshdmp.protocol import keys
from meshdmp.protocol.setpoints import (
    BridgeState,
    SetpointChunk,
    StreamEnd,
    StreamHeader,
    decode_bridge_state,
    decode_chunk,
    decode_control,
)

__all__ = ["StreamReceiver", "StreamReport", "new_stream_id"]


@dataclass
class StreamReport:
    """What a stream receiver saw.

    ``gaps`` lists ``(expected_seq, received_first_seq)`` for every jump forward;
    ``out_of_order`` counts chunks that arrived with a seq already passed (duplicates
    or reordering); ``lateness_ms`` is the server's send lateness per chunk,
    ``latency_ms`` the one-way delay (meaningful on one machine or synchronised clocks).
    ``bridge`` is the last state the robot-side bridge of this stream published (None:
    no bridge reported); when one did, the stream is complete only if the bridge's run
    completed, and :attr:`failure` says what the robot did instead.
    """

    header: StreamHeader | None = None
    end: StreamEnd | None = None
    setpoints: int = 0
    chunks: int = 0
    gaps: list[tuple[int, int]] = field(default_factory=list)
    out_of_order: int = 0
    lateness_ms: list[float] = field(default_factory=list)
    latency_ms: list[float] = field(default_factory=list)
    server_gone: bool = False
    bridge: BridgeState | None = None

    @property
    def complete(self) -> bool:
        """Every set-point arrived once, in order, the end said ``completed``, and the
        bridge (if one reported) played it to the end."""
        return (self.header is not None and self.end is not None
                and self.end.reason == "completed" and not self.gaps
                and self.out_of_order == 0 and self.setpoints == self.header.n_setpoints
                and self.failure is None)

    @property
    def failure(self) -> str | None:
        """What the robot-side bridge did instead of completing the stream (None: it
        completed, or no bridge reported)."""
        b = self.bridge
        if b is None:
            return None
        if not b.final:
            return (f"bridge of {b.stream_id} sent no final state (last: {b.state}, "
                    f"{b.played} played)")
        if b.outcome == "completed" and not b.rejected_total:
            return None
        reasons = ", ".join(f"{k} {n}" for k, n in sorted(b.rejected.items()))
        return (f"the robot's bridge ended {b.outcome!r} ({b.message}): {b.accepted} of "
                f"{b.received} set-points accepted, {b.rejected_total} rejected"
                + (f" ({reasons})" if reasons else "") + f", {b.played} played")

    def summary(self) -> dict[str, Any]:
        """JSON-able digest with lateness/latency percentiles (ms)."""
        def pct(x: list[float]) -> dict[str, float]:
            a = np.asarray(x, float)
            if not a.size:
                return {}
            return {"p50": float(np.percentile(a, 50)), "p99": float(np.percentile(a, 99)),
                    "max": float(a.max())}

        return {"stream_id": self.header.stream_id if self.header else None,
                "expected": self.header.n_setpoints if self.header else None,
                "received": self.setpoints, "chunks": self.chunks, "gaps": len(self.gaps),
                "out_of_order": self.out_of_order,
                "end": self.end.reason if self.end else None, "complete": self.complete,
                "server_gone": self.server_gone, "send_lateness_ms": pct(self.lateness_ms),
                "latency_ms": pct(self.latency_ms),
                "bridge": None if self.bridge is None else {
                    k: v for k, v in self.bridge.to_dict().items() if k not in ("version", "type")},
                "failure": self.failure}


class StreamReceiver:
    """Subscribe to one stream's keys (before it starts) and collect what arrives.

    Use :meth:`chunks` to iterate the set-point chunks as they come, or :meth:`run` to
    consume everything and get a :class:`StreamReport`. Server liveliness tokens are
    watched from subscribe time (``meshdmp/v1/servers/*``, with history): iteration ends
    with ``report.server_gone`` when the stream's server (named by the header) has
    disappeared — also before the header arrived or was given by :meth:`use_header` —
    or, while no header is known, when every server seen since subscribing is gone.
    """

    def __init__(self, session: Any, stream_id: str) -> None:
        self.stream_id = keys.check_id(stream_id, what="stream id")
        self.report = StreamReport()
        self._q: queue.Queue = queue.Queue()
        self._session = session
        self._next_seq = 0
        self._end_at = self._heard = 0.0
        self._alive: set[str] = set()  # server ids seen alive since subscribing
        self._gone: set[str] = set()   # ... and seen disappearing
        put = self._q.put

        def on_data(sample: Any) -> None:
            put(("data", sample.payload.to_bytes(), time.time_ns()))

        def on_control(sample: Any) -> None:
            put(("control", sample.payload.to_bytes(), time.time_ns()))

        def on_bridge(sample: Any) -> None:
            put(("bridge", sample.payload.to_bytes(), time.time_ns()))

        import zenoh

        def on_live(sample: Any) -> None:
            put(("live", (keys.last_chunk(sample.key_expr),
                          sample.kind == zenoh.SampleKind.PUT), time.time_ns()))

        self._subs = [session.declare_subscriber(keys.setpoints_key(stream_id), on_data),
                      session.declare_subscriber(keys.control_key(stream_id), on_control),
                      session.declare_subscriber(keys.bridge_state_key(stream_id), on_bridge),
                      session.liveliness().declare_subscriber(keys.SERVERS_ALL, on_live,
                                                              history=True)]

    def use_header(self, header: StreamHeader) -> None:
        """Take the header from the stream-start reply if it was not received (yet)."""
        if self.report.header is None:
            self.report.header = header

    def _live(self, server: str, alive: bool) -> None:
        if alive:
            self._alive.add(server)
            self._gone.discard(server)
        elif server in self._alive:
            self._alive.discard(server)
            self._gone.add(server)

    def _server_gone(self) -> bool:
        h = self.report.header
        if h is not None and h.server:
            return h.server in self._gone
        return bool(self._gone) and not self._alive

    #: after the end message, how long to wait for chunks still in flight, s
    END_GRACE = 0.5
    #: after the end message, how long to wait for a reporting bridge's final state, s
    #: (it plays out behind the stream: lead, jitter buffer, stop ramp, hold)
    BRIDGE_GRACE = 5.0

    def _finished(self) -> bool:
        r = self.report
        if not r.server_gone and r.end is None and self._server_gone():
            r.server_gone = True
        if r.server_gone:
            return True
        if r.end is None or self._next_seq <= r.end.last_seq:
            return False
        return (r.bridge is None or r.bridge.final
                or time.monotonic() > self._end_at + self.BRIDGE_GRACE)

    def _wait(self, timeout: float) -> float:
        """How long to wait for the next message."""
        r = self.report
        if r.end is None:  # silence of the server (a bridge's states do not count)
            return max(0.0, self._heard + timeout - time.monotonic())
        if self._next_seq <= r.end.last_seq:
            return self.END_GRACE  # chunks in flight
        return max(0.0, self._end_at + self.BRIDGE_GRACE - time.monotonic())  # the bridge

    def chunks(self, timeout: float = 5.0) -> Iterator[SetpointChunk]:
        """Yield set-point chunks until the end message (or silence for ``timeout`` s).

        Chunks published just before the end message may arrive just after it (they
        take separate keys): after the end, chunks up to its ``last_seq`` are still
        awaited for :attr:`END_GRACE` seconds.
        """
        r = self.report
        self._heard = time.monotonic()
        while not self._finished():
            try:
                kind, payload, recv_ns = self._q.get(timeout=self._wait(timeout))
                if kind in ("data", "control"):
                    self._heard = time.monotonic()
                elif r.end is None and time.monotonic() - self._heard > timeout:
                    raise queue.Empty
            except queue.Empty:
                if r.end is not None:
                    break  # the rest is lost: the report shows it (setpoints < expected)
                raise ServiceTimeoutError(
                    f"stream {self.stream_id}: nothing received for {timeout:g} s after "
                    f"{r.setpoints} set-points (server stalled, or network down)") from None
            if kind == "live":
                self._live(*payload)
                continue
            if kind == "bridge":
                try:
                    state = decode_bridge_state(payload)
                except ProtocolError:
                    continue
                if state.stream_id == self.stream_id and not (r.bridge and r.bridge.final):
                    r.bridge = state
                continue
            if kind == "control":
                m = decode_control(payload)
                if isinstance(m, StreamHeader):
                    r.header = m
                else:
                    r.end = m
                    self._end_at = time.monotonic()
                continue
            chunk = decode_chunk(payload)
            if chunk.first_seq < self._next_seq:
                r.out_of_order += 1
                continue
            if chunk.first_seq > self._next_seq:
                r.gaps.append((self._next_seq, chunk.first_seq))
            self._next_seq = chunk.first_seq + chunk.count
            r.chunks += 1
            r.setpoints += chunk.count
            if r.header is not None:
                h = r.header
                sched = h.start_time_ns + int(chunk.t_ns[0]) - h.lead_ns
                r.lateness_ms.append((chunk.send_time_ns - sched) / 1e6)
            r.latency_ms.append((recv_ns - chunk.send_time_ns) / 1e6)
            yield chunk

    def run(self, timeout: float = 5.0,
            on_chunk: Callable[[SetpointChunk], None] | None = None) -> StreamReport:
        """Consume the whole stream; returns the report."""
        for chunk in self.chunks(timeout):
            if on_chunk is not None:
                on_chunk(chunk)
        return self.report

    def close(self) -> None:
        for s in self._subs:
            s.undeclare()
        self._subs = []

    def __enter__(self) -> StreamReceiver:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def new_stream_id() -> str:
    """A fresh stream id, ``s`` + 12 hex digits."""
    return "s" + uuid.uuid4().hex[:12]
