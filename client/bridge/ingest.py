"""The ingest: decode chunks and control messages, order and validate set-points.

It runs on its own thread (the bridge's ``bridge-ingest``), between the zenoh callbacks (which
only queue raw payloads) and the 1 kHz loop (which only reads what it accepted).

**Sequence handling and resynchronisation.**  Every record is judged against the
*accepted path* (the set-points accepted so far); a rejected record changes no
stream state: not the last accepted ``seq``, not the jump reference, not the
rate.  So one corrupt or forged record costs exactly its own slot, and the records
that continue the accepted path are accepted again right after it.  Records at or
below the last accepted ``seq`` are dropped (``duplicates``: repeats, reordering, a
forged past seq); a forward hole between accepted records is a gap (``gaps``
events, ``missing`` seqs whether lost or rejected, the first holes in
``gap_ranges``), bridged by interpolation up to ``max_gap``.  Plausible ``seq`` lie
in a bounded window: at most ``seq_window`` beyond the last accepted one and below
the header's ``n_setpoints``; a record beyond is rejected (``seq_window``).  A hole
wider than the window cannot be resumed, but the play-out has stopped at it
already (it is wider than ``max_gap``).  Chunks carry no stream id: a record of
another stream published on this key is refused only by not continuing the path.

**Control messages.**  A header is taken only if it names this bridge's stream
and, when the server is known (``server_id``, or once a header named it), that
server; the first header wins and a different second one is refused.  An end is
taken only if it matches the header: same stream and server (a header naming its
server requires an end naming both), ``last_seq`` below ``n_setpoints``, and for
``completed`` the last one.  Refused messages change nothing; they are counted
(``control_refused``), logged and recorded on ``/log``.
"""

from __future__ import annotations

import collections
import logging
from typing import Callable

import numpy as np

from meshdmp.errors import ProtocolError
from meshdmp.protocol import keys
from meshdmp.protocol import setpoints

from .checks import SetpointValidator
from .config import BridgeConfig

__all__ = ["Ingest"]

log = logging.getLogger("meshdmp.bridge")


class Ingest:
    """Decode chunks and control messages, order and validate set-points.

    Runs on one thread (the bridge's ingest thread, or a test).  Accepted
    set-points and stream events go to ``outbox`` (a deque the play-out loop drains):
    ``("sp", seq, t, p, q, flags)``, ``("header", StreamHeader)``,
    ``("end", StreamEnd)``, ``("lost", key)``.

    Attributes
    ----------
    chunks, bad_chunks, received, duplicates, gaps, missing : int
        Counters (records received, chunks that could not be parsed at all, records at
        or below the last accepted ``seq``, holes between accepted ``seq`` and the seqs
        in them: lost or rejected).
    gap_ranges : list of (int, int)
        The first :attr:`MAX_GAP_RANGES` holes as ``(first, last)`` missing seq.
    control_refused : int
        Control messages refused (another stream's or server's, an end that does not
        match the header); ``refusals`` holds the first few reasons.
    last_arrival : float or None
        Clock time of the newest chunk received, processed or still queued for
        :meth:`chunk` (see :meth:`arrived`): the stall watchdog asks whether the
        source went silent, not whether this thread has caught up.
    processed_seq : int
        Highest ``seq`` accepted, -1 before any (a rejected record moves nothing).
    """

    LOG_FIRST = 5
    MAX_GAP_RANGES = 64

    def __init__(self, config: BridgeConfig, outbox: collections.deque, mesh=None,
                 on_reject: Callable[[int, str], None] | None = None,
                 stream_id: str | None = None,
                 on_refuse: Callable[[str], None] | None = None):
        self.config = config
        self.outbox = outbox
        self.stream_id = stream_id
        self.validator = SetpointValidator(config, mesh)
        self.on_reject = on_reject
        self.on_refuse = on_refuse
        self.chunks = self.bad_chunks = self.received = 0
        self.duplicates = self.gaps = self.missing = 0
        self.gap_ranges: list[tuple[int, int]] = []
        self.control_refused = 0
        self.refusals: list[str] = []
        self.last_arrival: float | None = None
        #: whether received payloads still wait for :meth:`chunk` (set by the bridge that
        #: feeds this ingest; data waiting is not a stall)
        self.backlog: Callable[[], bool] = lambda: False
        self.header: setpoints.StreamHeader | None = None
        self.end: setpoints.StreamEnd | None = None
        self._alive: set[str] = set()
        self._lost = False

    @property
    def processed_seq(self) -> int:
        return self.validator.last_seq

    # -- set-points ---------------------------------------------------------------------
    def _parse(self, payload: bytes) -> np.ndarray | None:
        try:
            return setpoints.decode_chunk(payload).records
        except ProtocolError as exc:
            # keep a structurally sound chunk and judge its records one by one
            # (one NaN must not take its neighbours down); refuse anything else
            buf = bytes(payload)
            if len(buf) >= setpoints.HEADER_SIZE:
                magic, version, _f, _s, count, size, _t = setpoints.CHUNK_HEADER.unpack_from(buf, 0)
                if (magic == setpoints.MAGIC and version == setpoints.CHUNK_VERSION and size == setpoints.RECORD_SIZE
                        and 1 <= count <= setpoints.MAX_CHUNK_RECORDS
                        and len(buf) == setpoints.HEADER_SIZE + count * size):
                    return np.frombuffer(buf, setpoints.SETPOINT_DTYPE, count=count,
                                         offset=setpoints.HEADER_SIZE)
            self.bad_chunks += 1
            log.warning("dropped an unreadable set-point chunk: %s", exc)
            return None

    def arrived(self, arrival: float) -> None:
        """A chunk was received at clock time ``arrival`` (called on receipt, before
        it is queued; a plain float store, safe from the receiving thread)."""
        la = self.last_arrival
        self.last_arrival = arrival if la is None or arrival > la else la

    def chunk(self, payload: bytes, arrival: float) -> None:
        """Handle one payload from ``.../setpoints`` received at clock time ``arrival``."""
        self.chunks += 1
        self.arrived(arrival)
        rec = self._parse(payload)
        if rec is None:
            return
        for r in rec:
            self.received += 1
            seq = int(r["seq"])
            last = self.validator.last_seq
            if seq <= last:
                self.duplicates += 1
                continue
            t = float(r["t_ns"]) / 1e9
            p = np.array(r["position"], dtype=np.float64)
            q = np.array(r["orientation"], dtype=np.float64)
            v = np.array(r["velocity"], dtype=np.float64)
            reason = self.validator.check(seq, t, p, q, v)
            if reason is not None:
                self._rejected(seq, reason, p)
                continue
            if seq > last + 1:
                self.gaps += 1
                self.missing += seq - last - 1
                if len(self.gap_ranges) < self.MAX_GAP_RANGES:
                    self.gap_ranges.append((last + 1, seq - 1))
            self.outbox.append(("sp", seq, t, p, q, int(r["flags"])))

    def _rejected(self, seq: int, reason: str, p: np.ndarray) -> None:
        n = self.validator.rejected[reason]
        if n <= self.LOG_FIRST or n % 100 == 0:
            log.warning("rejected set-point seq %d (%s, #%d of this kind) at %s", seq, reason,
                        n, np.array2string(p, precision=4))
        if self.on_reject is not None:
            self.on_reject(seq, reason)

    # -- control and liveliness ---------------------------------------------------------
    def control(self, payload: bytes, arrival: float) -> None:
        """Handle one payload from ``.../control`` (refusing what is not this stream's)."""
        try:
            msg = setpoints.decode_control(payload)
        except ProtocolError as exc:
            log.warning("ignored a bad stream control message: %s", exc)
            return
        why = self._refusal(msg)
        if why is not None:
            self.control_refused += 1
            if len(self.refusals) < self.LOG_FIRST:
                self.refusals.append(why)
            if self.control_refused <= self.LOG_FIRST or self.control_refused % 100 == 0:
                log.warning("refused a stream control message (#%d): %s", self.control_refused,
                            why)
            if self.on_refuse is not None:
                self.on_refuse(why)
            return
        if isinstance(msg, setpoints.StreamHeader):
            if self.header is not None:
                return  # the same header again
            self.header = msg
            self.validator.use_header(msg)
        else:
            self.end = msg
        self.outbox.append(("header" if isinstance(msg, setpoints.StreamHeader) else "end", msg))

    def server(self) -> str | None:
        """The stream's server, once known (configured, or named by the accepted header)."""
        return self.config.server_id or (getattr(self.header, "server", "") or None)

    def _refusal(self, msg: setpoints.StreamHeader | setpoints.StreamEnd) -> str | None:
        """Why a control message is not this stream's (None: take it)."""
        kind = "header" if isinstance(msg, setpoints.StreamHeader) else "end"
        sid = getattr(msg, "stream_id", "")
        if self.stream_id is not None and sid and sid != self.stream_id:
            return f"{kind} of stream {sid!r} on the control key of {self.stream_id!r}"
        mine, theirs = self.server(), getattr(msg, "server", "")
        if mine and theirs and theirs != mine:
            return f"{kind} from server {theirs!r}, the stream's server is {mine!r}"
        h = self.header
        if isinstance(msg, setpoints.StreamHeader):
            if h is not None and msg != h:
                return (f"a second, different header ({msg.n_setpoints} set-points at "
                        f"{msg.rate_hz:g} Hz) after the accepted one ({h.n_setpoints} at "
                        f"{h.rate_hz:g} Hz)")
            return None
        if self.end is not None:
            return f"a second end ({msg.reason}, last seq {msg.last_seq})"
        if h is not None:
            if h.server and (msg.server, msg.stream_id) != (h.server, h.stream_id):
                return (f"end naming stream {msg.stream_id!r} of server {msg.server!r}, the "
                        f"header's are {h.stream_id!r} of {h.server!r}")
            if msg.last_seq > h.n_setpoints - 1:
                return (f"end with last seq {msg.last_seq} beyond the header's "
                        f"{h.n_setpoints} set-points")
            if msg.reason == "completed" and msg.last_seq != h.n_setpoints - 1:
                return (f"end 'completed' at last seq {msg.last_seq}, the header says "
                        f"{h.n_setpoints - 1}")
        return None

    def watched(self) -> str | None:
        """Liveliness key being watched (None: any server token seen alive)."""
        sid = self.server()
        return keys.server_token(sid) if sid else None

    def liveliness(self, key: str, alive: bool, arrival: float) -> None:
        """A server token appeared (``alive``) or disappeared."""
        if alive:
            self._alive.add(key)
            return
        was = key in self._alive
        self._alive.discard(key)
        w = self.watched()
        if was and not self._lost and (w is None or w == key):
            self._lost = True
            self.outbox.append(("lost", key))
