"""The robot-side bridge: a set-point stream played out at 1 kHz to a robot backend, safely.

Data flow and threads::

    zenoh callbacks ──(raw bytes)──▶ ingest thread ──(accepted set-points)──▶ 1 kHz loop ──▶ backend
      setpoints, control,            decode, order,                           play-out clock,     .command(t, pose)
      liveliness                     validate, count                          watchdog, stop ramp
                                                                                    │
                                                                                    └──▶ Recorder queue (MCAP)

Nothing blocking runs in the loop: callbacks only append to deques, the ingest
thread does the decoding and the checks (including ``mesh.project``), the
recorder's writer thread does the file I/O.

**Play-out.**  The loop runs at ``rate_hz`` (1 kHz) by sleeping until
``spin`` before each deadline, then spinning (``time.sleep`` alone is ~100 us
late; a pure busy loop starves a 2-core machine).  The first accepted set-point
starts the play-out clock ``s`` (stream time, s) after the jitter buffer
(``max(prebuffer, the header's lead)``: chunks sent further ahead buy a deeper
buffer), or after a minimum-jerk *approach* from the robot's current pose when that
pose is farther than ``max_jump``/``max_angle_jump`` from it (peak speed
``approach_speed``; refused beyond ``max_approach_distance``).  Each tick plays
the stream at ``s`` by linear interpolation of position and slerp of
orientation between the bracketing set-points (so a stream slower than 1 kHz is
upsampled); gaps up to ``max_gap`` are bridged.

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

**Rejection.**  A set-point reaches the backend only if: all fields finite; unit
quaternion; ``|velocity| <= max_speed``; ``seq`` in the window; its time after the
last accepted one by ``k`` periods for a ``seq`` step of ``k`` (the header's
``1 / rate_hz``, else the accepted path's own; ``time_order`` otherwise); at most
``max_jump`` from the accepted path (its last point, or that point moved on by the
path's last velocity over the elapsed time, so a hole of ``k`` records does not
make the next one a jump); at most ``max_angle_jump`` per ``seq`` step of turn;
at most ``max_speed`` / ``max_angular_speed`` from the last accepted point over
the elapsed time; and, when the bridge knows the mesh, within
``surface_tolerance`` of the surface.  Rejections are counted per reason, logged
(first few, then every 100th) and recorded on ``/log``.

**Control messages.**  A header is taken only if it names this bridge's stream
and, when the server is known (``server_id``, or once a header named it), that
server; the first header wins and a different second one is refused.  An end is
taken only if it matches the header: same stream and server (a header naming its
server requires an end naming both), ``last_seq`` below ``n_setpoints``, and for
``completed`` the last one.  Refused messages change nothing; they are counted
(``control_refused``), logged and recorded on ``/log``.

**State.**  A third thread publishes :class:`~meshdmp.protocol.setpoints.BridgeState`
on ``meshdmp/v1/stream/{id}/bridge`` at ``state_rate_hz`` (25 Hz) from the start —
counts, the followed pose, the bridge's limits (so a server refuses a plan over
them before streaming) — and a ``final`` one with the outcome as soon as the run
has ended (``rejected`` when no set-point was accepted: the robot did not move).

**Watchdog.**  Faults: the server's liveliness token disappears (``source_lost``;
~3 ms after a kill, ≤ the lease of a hung peer); no chunk for ``stall_timeout``
(``stall``); the play-out clock reaches the end of the buffered data or a gap
longer than ``max_gap`` (``underrun``, noticed on the tick it happens); a
``StreamEnd`` with reason ``stopped``/``error``.  A stream ending normally
(``completed``) is a planned stop that ends on its last set-point.

**Stop profile.**  On any fault or planned end the play-out *rate* ramps
linearly from 1 to 0 over ``T_stop = max(stop_time, |v0| / max_decel)`` (``v0`` the
commanded speed): the commanded speed falls linearly to zero, the deceleration
along the path is ``|v0| / T_stop <= max_decel`` and the stopping distance is
``|v0| T_stop / 2``.  While buffered set-points remain the ramp follows the
planned path (it stays on the surface); past the last one it continues along the
last commanded linear and angular velocity, scaled by the same ramp, for at
most ``max_extrapolation`` (the ramp is shortened if needed: there, leaving the
path is worse than braking harder).  When the bridge knows the mesh, that
continuation walks on the surface (the exp map, :meth:`~meshdmp.mesh.Mesh.exp`,
from the projection of the last commanded pose, at its height above the surface,
the direction projected onto each new face): every commanded pose stays within
``surface_tolerance``; without a mesh it is a straight line (off a surface of
curvature ``k`` by about ``k d^2 / 2`` after ``d``).  The commanded pose never jumps: each tick moves by at most ``max_speed / rate_hz``.
Then the last pose is held for ``hold_time`` and the run ends.
"""

from __future__ import annotations

import collections
import logging
import math
import sys
import threading
import time
from dataclasses import asdict, dataclass, field
from typing import Any, Callable

import numpy as np

from meshdmp.errors import MeshDMPError, OffSurfaceError, ProtocolError
from meshdmp.limits import MotionLimits
from meshdmp.realtime import sched_fifo
from meshdmp.client.robot import Pose, RobotBackend
from meshdmp.rotations import angular_velocity, quat_angle, quat_from_rotvec, quat_multiply, \
    quat_normalize, quat_slerp
from meshdmp.protocol import keys
from meshdmp.protocol import setpoints as sp

__all__ = [
    "Bridge",
    "BridgeConfig",
    "BridgeReport",
    "Ingest",
    "Playout",
    "SetpointValidator",
    "run_bridge",
]

log = logging.getLogger("meshdmp.bridge")


@dataclass
class BridgeConfig:
    """Limits and timing of the bridge (SI units: m, rad, s).

    Attributes
    ----------
    rate_hz : float
        Control loop rate (1 kHz).
    prebuffer : float
        Jitter buffer before play-out starts (s): the play-out starts this long after the
        first set-point arrives, or the header's ``lead_ns`` when that is longer (a server
        sending further ahead buys the bridge a deeper buffer; without this the lead would
        only shift the stream and tolerate no more jitter).
    max_gap : float
        Longest hole in the set-point times bridged by interpolation (s).
    stall_timeout : float
        No chunk for this long while streaming is a fault (s).
    start_timeout : float
        Give up if no set-point arrives within this time (s).
    stop_time, max_decel : float
        Stop ramp: ``T_stop = max(stop_time, |v0| / max_decel)`` (s, m/s^2).
    hold_time : float
        Hold the final pose this long before the run ends (s).
    max_extrapolation : float
        Longest stop beyond the last buffered set-point (m): when the buffer is dry
        the ramp continues along the last velocity, leaving the planned path; if the
        rest of the ramp would go farther, it is shortened (deceleration raised to
        ``v^2 / (2 max_extrapolation)``).
    max_jump, max_angle_jump : float
        Largest step between consecutive accepted set-points (m, rad): a set-point is
        at most ``max_jump`` from the accepted path (its last point, or that point moved
        on by its velocity over the elapsed time) and turns at most
        ``max_angle_jump`` per ``seq`` step.
    seq_window : int
        Plausible ``seq``: at most this far beyond the last accepted one (records); a
        set-point farther ahead is rejected (``seq_window``) and moves nothing.
    max_speed, max_angular_speed : float
        Speed limits (m/s, rad/s), on the velocity field and on finite differences.
    surface_tolerance : float
        Largest distance of a set-point from the mesh, when the mesh is known (m).
    approach_speed, approach_angular_speed : float
        Peak speeds of the approach to the first set-point (m/s, rad/s).
    max_approach_distance : float
        Refuse a stream whose first set-point is farther from the robot (m).
    spin : float
        Busy-wait window before each tick (s).
    max_lateness : float
        A tick this late (s) is a fault (``overrun``): the loop was starved and a real
        driver would have faulted too.  Late ticks below it are run back to back
        (catch-up) so the commanded trajectory keeps its 1 ms steps.
    server_id : str or None
        Liveliness token to watch (``meshdmp/v1/servers/{id}``); None: the one the
        stream header names, or else any server token seen alive.
    record_every : int
        Record every n-th tick (1: all).
    switch_interval : float or None
        ``sys.setswitchinterval`` while running (the GIL hand-over period; Python's
        5 ms default would let another thread delay a tick by 5 ms).  None: leave it.
    realtime_priority : int
        If > 0, the 1 kHz loop asks for ``SCHED_FIFO`` at this priority (see
        :mod:`meshdmp.realtime`); refused, it runs at normal priority.  The report's
        ``realtime`` says which it got.
    state_rate_hz : float
        Rate of the bridge's state publication on ``meshdmp/v1/stream/{id}/bridge``
        (:class:`~meshdmp.protocol.setpoints.BridgeState`, from its own thread); 0: none.
    """

    rate_hz: float = 1000.0
    prebuffer: float = 0.02
    max_gap: float = 0.02
    stall_timeout: float = 0.25
    start_timeout: float = 10.0
    stop_time: float = 0.1
    max_decel: float = 2.0
    hold_time: float = 0.1
    max_extrapolation: float = 0.01
    max_jump: float = MotionLimits.max_jump  # the four set-point limits: meshdmp.limits
    max_angle_jump: float = MotionLimits.max_angle_jump
    seq_window: int = 100
    max_speed: float = MotionLimits.max_speed
    max_angular_speed: float = MotionLimits.max_angular_speed
    surface_tolerance: float = 0.002
    approach_speed: float = 0.05
    approach_angular_speed: float = 0.5
    max_approach_distance: float = 0.3
    spin: float = 0.0003
    max_lateness: float = 0.2
    server_id: str | None = None
    record_every: int = 1
    switch_interval: float | None = 0.0005
    realtime_priority: int = 0
    state_rate_hz: float = 25.0

    def __post_init__(self) -> None:
        for name in ("rate_hz", "stop_time", "max_decel", "max_jump", "max_angle_jump",
                     "max_speed", "max_angular_speed", "surface_tolerance", "approach_speed",
                     "approach_angular_speed"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"bridge config: {name} must be a positive number, got {v!r}")
        if not (isinstance(self.state_rate_hz, (int, float)) and 0 <= self.state_rate_hz <= 1000):
            raise ValueError(f"bridge config: state_rate_hz must be 0..1000, got "
                             f"{self.state_rate_hz!r}")
        if not (isinstance(self.seq_window, int) and self.seq_window >= 1):
            raise ValueError(f"bridge config: seq_window must be an int >= 1, got "
                             f"{self.seq_window!r}")
        if self.record_every < 1:
            raise ValueError(f"bridge config: record_every must be >= 1, got {self.record_every}")

    def to_dict(self) -> dict[str, Any]:
        """JSON-able dict."""
        return asdict(self)


# --------------------------------------------------------------------------------------
# validation (ingest thread)


REJECT_REASONS = ("non_finite", "bad_quaternion", "speed", "angular_speed", "jump",
                  "time_order", "seq_window", "off_surface")


class SetpointValidator:
    """Decides, set-point by set-point, what may reach the robot.

    A set-point is judged against the *accepted path* only: a rejected one changes
    nothing here (see "Sequence handling" in the module docstring).

    Parameters
    ----------
    config : BridgeConfig
    mesh : Mesh, optional
        Enables the surface check: exact distance by
        :class:`~meshdmp.clearance.SurfaceDistance` (the faces' bounding-box tree, a few us
        per set-point: ``tests/benchmarks/bench_surface_check.py``) when it has
        ``vertices``/``faces``, else its ``project(x)`` (``.distance``, raising
        :class:`~meshdmp.errors.OffSurfaceError` when far).

    Attributes
    ----------
    rejected : dict
        Reason -> count (reasons in :data:`REJECT_REASONS`).
    accepted : int
    last_seq : int
        ``seq`` of the last accepted set-point (-1 before any).
    period : float or None
        Stream time per ``seq`` step (s): ``1 / rate_hz`` of the accepted header, else
        measured between the last two accepted set-points.
    n_setpoints : int or None
        From the accepted header: ``seq`` must stay below it.
    """

    def __init__(self, config: BridgeConfig, mesh=None):
        self.config = config
        self.mesh = mesh
        self._surface = None
        if mesh is not None and hasattr(mesh, "vertices") and hasattr(mesh, "faces"):
            from meshdmp.clearance import SurfaceDistance

            self._surface = SurfaceDistance(mesh.vertices, mesh.faces)
        self.rejected = {r: 0 for r in REJECT_REASONS}
        self.accepted = 0
        self.last_seq = -1
        self.period: float | None = None
        self.n_setpoints: int | None = None
        self._header_period = False
        self._last: tuple[float, np.ndarray, np.ndarray] | None = None
        self._velocity = np.zeros(3)  # of the accepted path at the last accepted set-point

    @property
    def rejected_total(self) -> int:
        return sum(self.rejected.values())

    def use_header(self, header: sp.StreamHeader) -> None:
        """Take the rate and the length of the (accepted) stream header."""
        self.period = 1.0 / header.rate_hz
        self._header_period = True
        self.n_setpoints = header.n_setpoints

    def check(self, seq: int, t: float, p: np.ndarray, q: np.ndarray,
              v: np.ndarray) -> str | None:
        """Return None and extend the accepted path if acceptable, else the reason.

        ``seq`` must be above :attr:`last_seq` (the caller drops the others as
        duplicates).
        """
        reason = self._reason(seq, t, p, q, v)
        if reason is None:
            if self._last is not None:
                dt = t - self._last[0]
                self._velocity = (p - self._last[1]) / dt
                if not self._header_period:
                    self.period = dt / (seq - self.last_seq)
            self.accepted += 1
            self.last_seq = seq
            self._last = (t, p, q)
        else:
            self.rejected[reason] += 1
        return reason

    def _reason(self, seq, t, p, q, v) -> str | None:
        c = self.config
        if not (math.isfinite(t) and np.isfinite(p).all() and np.isfinite(q).all()
                and np.isfinite(v).all()):
            return "non_finite"
        if abs(float(q @ q) - 1.0) > 1e-6:
            return "bad_quaternion"
        if float(v @ v) > c.max_speed ** 2 * (1 + 1e-9):
            return "speed"
        if self.n_setpoints is not None and seq >= self.n_setpoints:
            return "seq_window"
        if self._last is not None:
            k = seq - self.last_seq
            if k > c.seq_window:
                return "seq_window"
            t0, p0, q0 = self._last
            dt = t - t0
            if not dt > 0:
                return "time_order"
            if self.period is not None and abs(dt - k * self.period) > 0.5 * self.period:
                return "time_order"
            d = float(np.linalg.norm(p - p0))
            # from the accepted path: its last point, or that point moved on by the
            # path's last velocity over the elapsed time (after a hole of k seqs)
            off = min(d, float(np.linalg.norm(p - (p0 + self._velocity * dt))))
            ang = quat_angle(q, q0)
            if off > c.max_jump or ang > c.max_angle_jump * k:
                return "jump"
            if d > c.max_speed * dt * (1 + 1e-9):
                return "speed"
            if ang > c.max_angular_speed * dt * (1 + 1e-6) + 1e-9:
                return "angular_speed"
        if self._surface is not None:
            if self._surface.distance(p, c.surface_tolerance) > c.surface_tolerance:
                return "off_surface"
        elif self.mesh is not None:
            try:
                dist = float(self.mesh.project(p).distance)
            except OffSurfaceError:
                return "off_surface"
            if dist > c.surface_tolerance:
                return "off_surface"
        return None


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
        self.header: sp.StreamHeader | None = None
        self.end: sp.StreamEnd | None = None
        self._alive: set[str] = set()
        self._lost = False
        self._logged = collections.Counter()

    @property
    def processed_seq(self) -> int:
        return self.validator.last_seq

    # -- set-points ---------------------------------------------------------------------
    def _parse(self, payload: bytes) -> np.ndarray | None:
        try:
            return sp.decode_chunk(payload).records
        except ProtocolError as exc:
            # keep a structurally sound chunk and judge its records one by one
            # (one NaN must not take its neighbours down); refuse anything else
            buf = bytes(payload)
            if len(buf) >= sp.HEADER_SIZE:
                magic, version, _f, _s, count, size, _t = sp.CHUNK_HEADER.unpack_from(buf, 0)
                if (magic == sp.MAGIC and version == sp.CHUNK_VERSION and size == sp.RECORD_SIZE
                        and 1 <= count <= sp.MAX_CHUNK_RECORDS
                        and len(buf) == sp.HEADER_SIZE + count * size):
                    return np.frombuffer(buf, sp.SETPOINT_DTYPE, count=count,
                                         offset=sp.HEADER_SIZE)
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
            msg = sp.decode_control(payload)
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
        if isinstance(msg, sp.StreamHeader):
            if self.header is not None:
                return  # the same header again
            self.header = msg
            self.validator.use_header(msg)
        else:
            self.end = msg
        self.outbox.append(("header" if isinstance(msg, sp.StreamHeader) else "end", msg))

    def server(self) -> str | None:
        """The stream's server, once known (configured, or named by the accepted header)."""
        return self.config.server_id or (getattr(self.header, "server", "") or None)

    def _refusal(self, msg: sp.StreamHeader | sp.StreamEnd) -> str | None:
        """Why a control message is not this stream's (None: take it)."""
        kind = "header" if isinstance(msg, sp.StreamHeader) else "end"
        sid = getattr(msg, "stream_id", "")
        if self.stream_id is not None and sid and sid != self.stream_id:
            return f"{kind} of stream {sid!r} on the control key of {self.stream_id!r}"
        mine, theirs = self.server(), getattr(msg, "server", "")
        if mine and theirs and theirs != mine:
            return f"{kind} from server {theirs!r}, the stream's server is {mine!r}"
        h = self.header
        if kind == "header":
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


# --------------------------------------------------------------------------------------
# play-out (loop thread)


def _minjerk(tau: float) -> float:
    tau = min(max(tau, 0.0), 1.0)
    return tau ** 3 * (10 - 15 * tau + 6 * tau * tau)


class _Buffer:
    """Accepted set-points in time order; consumed as the play-out clock passes."""

    def __init__(self, max_gap: float):
        self.max_gap = max_gap
        self.t: collections.deque = collections.deque()
        self.p: collections.deque = collections.deque()
        self.q: collections.deque = collections.deque()
        self.last_t: float | None = None
        self.last_seq = -1
        self.size_max = 0

    def push(self, seq: int, t: float, p: np.ndarray, q: np.ndarray) -> None:
        if self.q and float(q @ self.q[-1]) < 0:
            q = -q  # sign continuity for slerp
        self.t.append(t)
        self.p.append(p)
        self.q.append(q)
        self.last_t, self.last_seq = t, seq
        self.size_max = max(self.size_max, len(self.t))

    def sample(self, s: float) -> tuple[str, np.ndarray | None, np.ndarray | None]:
        """``("ok", p, q)``, or ``("dry"|"gap", None, None)`` when ``s`` has no data."""
        t = self.t
        while len(t) >= 2 and t[1] <= s:
            t.popleft()
            self.p.popleft()
            self.q.popleft()
        if not t or s < t[0] - 1e-12:
            return ("dry", None, None) if not t else ("before", None, None)
        if len(t) == 1:
            if s - t[0] <= 1e-9:
                return "ok", self.p[0], self.q[0]
            return "dry", None, None
        t0, t1 = t[0], t[1]
        if t1 - t0 > self.max_gap + 1e-9:
            return "gap", None, None
        a = (s - t0) / (t1 - t0)
        return "ok", self.p[0] + a * (self.p[1] - self.p[0]), quat_slerp(self.q[0], self.q[1], a)


WAIT, APPROACH, PLAY, STOP, HOLD, DONE = sp.BRIDGE_STATES


@dataclass
class BridgeReport:
    """What a bridge run did.

    ``outcome``: ``completed`` (played to the end), ``rejected`` (every set-point
    rejected: the robot did not move), ``source_lost``, ``stall``,
    ``underrun``, ``overrun`` (the loop itself was starved), ``robot_fault`` (the backend
    stopped itself, e.g. at a joint limit), ``server_stopped``, ``server_error``, ``interrupted`` (operator
    stop), ``refused`` (first set-point too far from the robot), ``no_stream``.
    Times are bridge-clock seconds since the loop started; ``dry_at`` is when the
    buffered data would have run out at nominal rate, ``fault_at`` when the
    watchdog acted (``detect_delay = fault_at - dry_at``: negative when the
    watchdog acted before the buffer ran dry, e.g. on liveliness).
    ``extrapolated``: ticks of the stop ramp commanded past the last buffered
    set-point; ``gap_ranges``, ``control_refused``, ``refusals``: see :class:`Ingest`.
    ``realtime``: the 1 kHz loop's scheduling, e.g. ``"SCHED_FIFO priority 10"``.
    """

    stream_id: str
    outcome: str = "no_stream"
    message: str = ""
    ticks: int = 0
    commanded: int = 0
    late_ticks: int = 0
    max_lateness: float = 0.0
    p99_lateness: float = 0.0
    chunks: int = 0
    bad_chunks: int = 0
    received: int = 0
    accepted: int = 0
    played: int = 0
    rejected: dict[str, int] = field(default_factory=dict)
    duplicates: int = 0
    gaps: int = 0
    missing: int = 0
    gap_ranges: list[tuple[int, int]] = field(default_factory=list)
    control_refused: int = 0
    refusals: list[str] = field(default_factory=list)
    realtime: str = ""
    first_setpoint_at: float | None = None
    play_started_at: float | None = None
    fault_at: float | None = None
    dry_at: float | None = None
    detect_delay: float | None = None
    stop_started_at: float | None = None
    stopped_at: float | None = None
    stop_duration: float | None = None
    stop_distance: float = 0.0
    extrapolated: int = 0
    max_step: float = 0.0
    max_angle_step: float = 0.0
    max_buffer: int = 0
    tracking: dict[str, Any] | None = None
    events: list[tuple[float, str, str]] = field(default_factory=list)

    @property
    def rejected_total(self) -> int:
        """Set-points rejected for any reason."""
        return sum(self.rejected.values())

    def to_dict(self) -> dict[str, Any]:
        """JSON-able dict."""
        d = asdict(self)
        d["rejected_total"] = self.rejected_total
        return d


class Playout:
    """The play-out state machine: one :meth:`tick` per control period, no threads, no I/O.

    Parameters
    ----------
    config : BridgeConfig
    inbox : deque
        Filled by :class:`Ingest`.
    ingest : Ingest
        Read for ``last_arrival``, ``processed_seq`` (plain attributes) and ``backlog()``.
    robot_pose : Pose or None
        Where the robot is now (None: unknown; no approach then).
    report : BridgeReport
    mesh : Mesh, optional
        With ``project`` and ``exp`` (a :class:`~meshdmp.mesh.Mesh`): a stop past the
        last buffered set-point walks on the surface instead of a straight line.
    """

    #: after a stream's end with nothing accepted, how long to wait for late chunks (s)
    END_GRACE = 0.3

    def __init__(self, config: BridgeConfig, inbox: collections.deque, ingest: Ingest,
                 robot_pose: Pose | None, report: BridgeReport, mesh=None):
        self.c = config
        self.mesh = mesh if hasattr(mesh, "exp") and hasattr(mesh, "project") else None
        self.on_mesh = None        # surface point of the stop past the path, and its height
        self.height = 0.0
        if self.mesh is not None:  # build the search tree and compile the walk now, not in a tick
            v0 = self.mesh.vertices[self.mesh.faces[0]].mean(axis=0)
            self.mesh.exp(v0, np.zeros(3))
        # the quaternion kernels too: numba loads (or compiles) them on first use, holding
        # the GIL for 0.4-1.5 s in a fresh container: the loop would overrun at play start
        q1 = np.array([0.0, 0.0, 0.0, 1.0])
        quat_multiply(quat_slerp(q1, q1, 0.5), q1)
        quat_angle(q1, q1), angular_velocity(q1, q1, 1.0), quat_from_rotvec(np.zeros(3))
        self.inbox = inbox
        self.ingest = ingest
        self.robot_pose = robot_pose
        self.r = report
        self.state = WAIT
        self.buf = _Buffer(config.max_gap)
        self.first: tuple[float, np.ndarray, np.ndarray] | None = None
        self.first_seq: int | None = None
        self.header: sp.StreamHeader | None = None
        self.end_seq: int | None = None
        self.end_reason: str | None = None
        self.end_at: float | None = None
        self.lost: str | None = None
        self.interrupt = False
        self.robot_fault: str | None = None  # the backend stopped itself (RobotBackend.fault)
        self.overrun: float | None = None
        self.T_prev: float | None = None
        self.s = 0.0               # play-out clock, stream seconds
        self.anchor = 0.0          # bridge time of stream time 0
        self.rate = 1.0
        self.extrapolating = False
        self.v_unit = np.zeros(3)
        self.w_unit = np.zeros(3)
        self.p: np.ndarray | None = None  # last commanded pose
        self.q: np.ndarray | None = None
        self.p_prev: np.ndarray | None = None
        self.q_prev: np.ndarray | None = None
        self.dt_prev = 1.0 / config.rate_hz
        self.stop_T = config.stop_time
        self.stop_from: np.ndarray | None = None
        self.hold_until = 0.0
        self.approach_from: Pose | None = None
        self.approach_start = 0.0
        self.approach_T = 0.0
        self.t_start = None

    # -- events -------------------------------------------------------------------------
    def event(self, T: float, kind: str, message: str) -> None:
        self.r.events.append((T, kind, message))
        (log.warning if kind in ("fault", "refused") else log.info)("bridge %s at %.3f s: %s",
                                                                     kind, T, message)

    def _drain(self, T: float) -> None:
        box = self.inbox
        while box:
            item = box.popleft()
            kind = item[0]
            if kind == "sp":
                _, seq, t, p, q, flags = item
                self.buf.push(seq, t, p, q)
                if self.first is None:
                    self.first, self.first_seq = (t, p, q), seq
                    self.r.first_setpoint_at = T
                if flags & sp.LAST_SETPOINT:
                    self.end_seq = seq
            elif kind == "end":
                msg = item[1]
                self.end_reason, self.end_at = msg.reason, T
                if msg.reason == "completed":
                    self.end_seq = msg.last_seq if self.end_seq is None else self.end_seq
                self.event(T, "end", f"stream end: {msg.reason} (last seq {msg.last_seq})"
                           + (f": {msg.message}" if msg.message else ""))
            elif kind == "header":
                h = self.header = item[1]
                self.event(T, "header", f"stream {h.stream_id}: {h.n_setpoints} set-points at "
                           f"{h.rate_hz:g} Hz on {h.mesh!r}")
            elif kind == "lost":
                self.lost = item[1]

    # -- helpers ------------------------------------------------------------------------
    def _velocity(self) -> tuple[np.ndarray, np.ndarray]:
        if self.p_prev is None or self.p is None:
            return np.zeros(3), np.zeros(3)
        dt = self.dt_prev
        return (self.p - self.p_prev) / dt, angular_velocity(self.q_prev, self.q, dt)

    def _stop_T(self) -> float:
        v, _ = self._velocity()
        return max(self.c.stop_time, float(np.linalg.norm(v)) / self.c.max_decel)

    def _begin_stop(self, T: float, outcome: str, message: str, fault: bool) -> None:
        self.state = STOP
        self.stop_T = self._stop_T()
        self.stop_from = None if self.p is None else self.p.copy()
        self.r.outcome, self.r.message = outcome, message
        self.r.stop_started_at = T
        if fault and self.r.fault_at is None:
            self.r.fault_at = T
        self.event(T, "fault" if fault else "stop", f"{outcome}: {message}; stopping over "
                   f"{self.stop_T:.3f} s")
        if self.state == STOP and self.p is None:  # nothing commanded yet: nothing to stop
            self._finish(T)

    def _finish(self, T: float) -> None:
        self.state = HOLD
        self.hold_until = T + self.c.hold_time
        self.r.stopped_at = T
        if self.r.stop_started_at is not None:
            self.r.stop_duration = T - self.r.stop_started_at
        if self.stop_from is not None and self.p is not None:
            self.r.stop_distance = float(np.linalg.norm(self.p - self.stop_from))

    def _faults(self, T: float) -> tuple[str, str] | None:
        if self.interrupt:
            return "interrupted", "stop requested by the operator"
        if self.robot_fault:
            return "robot_fault", self.robot_fault
        if self.lost:
            return "source_lost", f"liveliness token {self.lost} disappeared"
        if self.overrun is not None:
            return "overrun", f"the control loop was {self.overrun * 1e3:.1f} ms late"
        if self.end_reason in ("stopped", "error"):
            return ("server_stopped" if self.end_reason == "stopped" else "server_error",
                    f"the server ended the stream ({self.end_reason})")
        la = self.ingest.last_arrival
        if self.end_seq is None and la is not None and \
                T - self._to_bridge(la) > self.c.stall_timeout and not self.ingest.backlog():
            return "stall", f"no set-point chunk for {T - self._to_bridge(la):.3f} s"
        return None

    def _to_bridge(self, clock_time: float) -> float:
        return clock_time - (self.t_start or 0.0)

    def _planned_end(self) -> float | None:
        """Stream time of the last set-point, once known (all data in, or from the header)."""
        if self.end_seq is not None and self.ingest.processed_seq >= self.end_seq \
                and self.buf.last_t is not None:
            return self.buf.last_t
        h = self.header
        if h is not None and h.n_setpoints > 0 and self.first_seq is not None:
            return self.first[0] + (h.n_setpoints - 1 - self.first_seq) / h.rate_hz
        return None

    # -- the tick -----------------------------------------------------------------------
    def tick(self, T: float) -> Pose | None:
        """The pose to command at bridge time ``T`` (s), or None (nothing to command yet)."""
        dt = (T - self.T_prev) if self.T_prev is not None else 1.0 / self.c.rate_hz
        self.T_prev = T
        self._drain(T)
        st = self.state
        p = q = None
        if st == WAIT:
            f = self._faults(T)
            if f is not None and f[0] != "stall":
                self.r.outcome, self.r.message = f
                self.event(T, "fault", f"{f[0]} before the first set-point")
                self.state = DONE
            elif self.first is not None:
                self._start(T)
                st = self.state
            elif self.ingest.validator.rejected_total and (
                    T > self.c.start_timeout or (self.end_at is not None
                                                 and T - self.end_at > self.END_GRACE)):
                v = self.ingest.validator
                self.r.outcome = "rejected"
                self.r.message = (f"no set-point accepted: {v.rejected_total} rejected ("
                                  + ", ".join(f"{k} {n}" for k, n in v.rejected.items() if n)
                                  + "); the robot did not move")
                self.event(T, "refused", self.r.message)
                self.state = DONE
            elif T > self.c.start_timeout:
                self.r.outcome = "no_stream"
                self.r.message = (f"no set-point within {self.c.start_timeout:g} s: no "
                                  "stream with this id was started, or access control "
                                  "refuses this session its keys (zenoh cannot tell these "
                                  "apart)")
                self.event(T, "fault", self.r.message)
                self.state = DONE
            if self.state in (WAIT, DONE):
                return self._hold_robot()
        if st == APPROACH:
            f = self._faults(T)
            if f is not None:
                self._begin_stop(T, *f, fault=f[0] != "interrupted")
            else:
                tau = (T - self.approach_start) / self.approach_T if self.approach_T > 0 else 1.0
                if tau >= 1.0:
                    self._start_play(T)
                    st = PLAY
                else:
                    a = _minjerk(tau)
                    t0, p0, q0 = self.first
                    if self.approach_from is None:
                        return None  # prebuffer with an unknown robot pose: command nothing
                    p = self.approach_from.position + a * (p0 - self.approach_from.position)
                    q = quat_slerp(self.approach_from.orientation, q0, a)
        if self.state == PLAY:
            f = self._faults(T)
            if f is not None:
                self._begin_stop(T, *f, fault=f[0] != "interrupted")
            elif (end := self._planned_end()) is not None and self.s + self._stop_T() / 2 >= end - 1e-12:
                self._begin_stop(T, "completed", "played to the end of the stream", fault=False)
            else:
                self.s += dt
                status, p, q = self.buf.sample(self.s)
                if status == "ok":
                    self.r.played += 1
                else:
                    self.s -= dt
                    why = "buffer ran dry" if status == "dry" else \
                        f"gap in the set-point times > {self.c.max_gap:g} s"
                    self._begin_stop(T, "underrun", why, fault=True)
                    p = q = None
        if self.state == STOP and p is None:
            p, q = self._stop_step(T, dt)
        if self.state in (HOLD, DONE) and p is None:
            if self.state == HOLD and T >= self.hold_until:
                self.state = DONE
            p, q = self.p, self.q
        if p is None:
            return None
        self._commanded(p, q, dt)
        return Pose(self.p, self.q)

    def _hold_robot(self) -> Pose | None:
        if self.robot_pose is None:
            return None
        return Pose(self.robot_pose.position, self.robot_pose.orientation)

    def _start(self, T: float) -> None:
        t0, p0, q0 = self.first
        rp = self.robot_pose
        self.approach_start = T
        self.approach_T = self._jitter_buffer()
        self.approach_from = rp
        if rp is not None:
            d = float(np.linalg.norm(p0 - rp.position))
            ang = quat_angle(q0, rp.orientation)
            if d > self.c.max_approach_distance:
                self.r.outcome = "refused"
                self.r.message = (f"the first set-point is {d:.3f} m from the robot, more than "
                                  f"max_approach_distance {self.c.max_approach_distance:g} m: "
                                  "move the robot to the start of the path first")
                self.event(T, "refused", self.r.message)
                self.state = DONE
                return
            if d > self.c.max_jump or ang > self.c.max_angle_jump:
                self.approach_T = max(self.approach_T, 1.875 * d / self.c.approach_speed,
                                      1.875 * ang / self.c.approach_angular_speed)
                self.event(T, "approach", f"moving {d:.4f} m / {ang:.3f} rad to the first "
                           f"set-point over {self.approach_T:.2f} s")
        self.state = APPROACH

    def _jitter_buffer(self) -> float:
        """Seconds between the first set-point's arrival and its play-out:
        ``max(prebuffer, header lead)``."""
        lead = self.header.lead_ns / 1e9 if self.header is not None else 0.0
        return max(self.c.prebuffer, lead)

    def _start_play(self, T: float) -> None:
        t0 = self.first[0]
        self.state = PLAY
        self.s = t0 - (1.0 / self.c.rate_hz)  # the first PLAY tick lands exactly on t0
        self.anchor = T - t0
        self.r.play_started_at = T

    def _stop_step(self, T: float, dt: float) -> tuple[np.ndarray | None, np.ndarray | None]:
        if self.p is None:
            self._finish(T)
            return None, None
        r_prev = self.rate
        self.rate = max(0.0, self.rate - dt / self.stop_T)
        if not self.extrapolating:
            status, p, q = self.buf.sample(self.s + self.rate * dt) if self.first else ("dry", None, None)
            if status == "ok" and self.r.play_started_at is not None:
                self.s += self.rate * dt
                self.r.played += 1
            else:
                v, w = self._velocity()
                scale = 1.0 / r_prev if r_prev > 1e-9 else 0.0
                self.v_unit, self.w_unit = v * scale, w * scale
                self.extrapolating = True
                self._leave_path()
                # the rest of the ramp leaves the path: keep it short
                speed = float(np.linalg.norm(v))
                remaining = self.rate * self.stop_T  # s until rate 0
                if speed * remaining / 2 > self.c.max_extrapolation and self.rate > 0:
                    shorter = 2 * self.c.max_extrapolation / speed
                    self.stop_T = shorter / self.rate
                    self.event(T, "stop", f"past the last set-point at {speed:.3f} m/s: stop "
                               f"shortened to {shorter:.3f} s ({speed / shorter:.2f} m/s^2) to "
                               f"stay within {self.c.max_extrapolation:g} m")
        if self.extrapolating:
            step = self.rate * dt
            p = self._extrapolate(step)
            self.r.extrapolated += 1
            q = quat_normalize(quat_multiply(quat_from_rotvec(self.w_unit * step), self.q))
        if self.rate <= 0.0:
            self._commanded(p, q, dt)
            self._finish(T)
            return self.p, self.q
        return p, q

    def _leave_path(self) -> None:
        """Past the last set-point: start walking on the mesh from the commanded pose."""
        self.on_mesh = None
        if self.mesh is None or self.p is None:
            return
        try:
            on = self.mesh.project(self.p)
        except (OffSurfaceError, ValueError):
            return
        self.on_mesh = on
        self.height = float((self.p - on.position) @ self.mesh.face_normals[on.face])

    def _extrapolate(self, step: float) -> np.ndarray:
        """The next position past the path: ``step`` s along the last velocity, on the
        surface (exp map from the last point, at the commanded pose's height above it)
        when the mesh is known, else on a straight line."""
        if self.on_mesh is None:
            return self.p + self.v_unit * step
        m = self.mesh
        self.v_unit = m.to_tangent(self.on_mesh, self.v_unit)
        self.on_mesh = m.exp(self.on_mesh, self.v_unit * step)
        return self.on_mesh.position + self.height * m.face_normals[self.on_mesh.face]

    def _commanded(self, p: np.ndarray, q: np.ndarray, dt: float) -> None:
        if self.p is not None:
            if q is not self.q and float(q @ self.q) < 0:
                q = -q
            self.r.max_step = max(self.r.max_step, float(np.linalg.norm(p - self.p)))
            ang = quat_angle(q, self.q)
            self.r.max_angle_step = max(self.r.max_angle_step, ang)
        self.p_prev, self.q_prev = self.p, self.q
        self.p, self.q = np.array(p, dtype=np.float64), np.array(q, dtype=np.float64)
        self.dt_prev = dt

    def finalize(self) -> None:
        """Fill the report fields derived at the end."""
        r = self.r
        if self.buf.last_t is not None and r.play_started_at is not None:
            r.dry_at = self.anchor + self.buf.last_t
            if r.fault_at is not None:
                r.detect_delay = r.fault_at - r.dry_at
        r.max_buffer = self.buf.size_max


# --------------------------------------------------------------------------------------
# the threaded bridge


class Bridge:
    """Subscribe to a stream and play it out to ``backend`` (see the module docstring).

    Parameters
    ----------
    session : zenoh.Session or None
        None: no subscriptions (feed :meth:`feed_chunk` / :meth:`feed_control` yourself).
    stream_id : str
    backend : RobotBackend
    recorder : meshdmp.recording.Recorder, optional
        Gets the commanded pose (``/setpoints``), the followed pose (``/robot/pose``)
        and the events (``/log``).
    config : BridgeConfig, optional
    mesh : Mesh, optional
        Enables the off-surface check.
    clock : callable
        Monotonic clock in seconds (``time.perf_counter``).
    """

    def __init__(self, session, stream_id: str, backend: RobotBackend, recorder=None, *,
                 config: BridgeConfig | None = None, mesh=None,
                 clock: Callable[[], float] = time.perf_counter):
        keys.check_id(stream_id, what="stream id")
        self.session = session
        self.stream_id = stream_id
        self.backend = backend
        self.recorder = recorder
        self.config = config or BridgeConfig()
        self.clock = clock
        self.report = BridgeReport(stream_id)
        self._raw: collections.deque = collections.deque()
        self._wake = threading.Event()
        self._accepted: collections.deque = collections.deque()
        self.ingest = Ingest(self.config, self._accepted, mesh, on_reject=self._on_reject,
                             stream_id=stream_id, on_refuse=self._on_refuse)
        # payloads received vs handled: one writer each (the receiving thread, the ingest
        # thread), so the counts are exact; a payload being handled is still backlog
        self._fed = self._handled = 0
        self.ingest.backlog = lambda: self._fed > self._handled
        state = backend.state()
        self.playout = Playout(self.config, self._accepted, self.ingest, state.pose, self.report,
                               mesh=mesh)
        self._subs: list[Any] = []
        self._threads: list[threading.Thread] = []
        self._done = threading.Event()
        self._closing = threading.Event()
        self._lateness: list[float] = []
        self._old_switch: float | None = None
        self._error: BaseException | None = None
        self._followed: Pose | None = state.pose
        self._state_pub: Any = None
        self._final_sent = False
        self.limits = MotionLimits.from_dict(self.config.to_dict(), ignore_unknown=True)

    # -- inputs (called from zenoh callbacks: append only) ------------------------------
    def feed_chunk(self, payload: bytes) -> None:
        """A ``.../setpoints`` payload (thread-safe, non-blocking)."""
        now = self.clock()
        self._fed += 1
        self._raw.append(("chunk", bytes(payload), now))
        self.ingest.arrived(now)  # data is coming in even while the ingest thread lags
        self._wake.set()

    def feed_control(self, payload: bytes) -> None:
        """A ``.../control`` payload (thread-safe, non-blocking)."""
        self._raw.append(("control", bytes(payload), self.clock()))
        self._wake.set()

    def feed_liveliness(self, key: str, alive: bool) -> None:
        """A liveliness change of a server token (thread-safe, non-blocking)."""
        self._raw.append(("live", (key, alive), self.clock()))
        self._wake.set()

    def request_stop(self) -> None:
        """Operator stop: ramp down as on a fault (outcome ``interrupted``)."""
        self.playout.interrupt = True

    def _on_reject(self, seq: int, reason: str) -> None:
        self._log_warning(f"rejected set-point seq {seq}: {reason}")

    def _on_refuse(self, why: str) -> None:
        self._log_warning(f"refused a control message: {why}")

    def _log_warning(self, text: str) -> None:
        if self.recorder is not None:
            try:
                self.recorder.record_log(None, text, "warning", name="bridge")
            except MeshDMPError:
                pass

    # -- zenoh --------------------------------------------------------------------------
    def _subscribe(self) -> None:
        import zenoh

        s = self.session
        self._subs.append(s.declare_subscriber(
            keys.setpoints_key(self.stream_id), lambda smp: self.feed_chunk(smp.payload.to_bytes())))
        self._subs.append(s.declare_subscriber(
            keys.control_key(self.stream_id), lambda smp: self.feed_control(smp.payload.to_bytes())))

        def on_live(smp) -> None:
            self.feed_liveliness(str(smp.key_expr), smp.kind == zenoh.SampleKind.PUT)

        watch = keys.server_token(self.config.server_id) if self.config.server_id else \
            f"{keys.SERVERS}/*"
        self._subs.append(s.liveliness().declare_subscriber(watch, on_live, history=True))

    # -- threads ------------------------------------------------------------------------
    def _ingest_loop(self) -> None:
        raw, ing = self._raw, self.ingest
        while not self._closing.is_set():
            self._wake.wait(0.05)
            self._wake.clear()
            while raw:
                kind, data, arrival = raw.popleft()
                try:
                    if kind == "chunk":
                        ing.chunk(data, arrival)
                    elif kind == "control":
                        ing.control(data, arrival)
                    else:
                        ing.liveliness(data[0], data[1], arrival)
                except Exception:  # a bug here must not kill the robot's loop
                    log.exception("bridge ingest failed on a %s message", kind)
                if kind == "chunk":
                    self._handled += 1

    def _control_loop(self) -> None:
        c = self.config
        period = 1.0 / c.rate_hz
        clock = self.clock
        pl = self.playout
        rec = self.recorder
        self.report.realtime = sched_fifo(c.realtime_priority)[1]
        log.info("bridge 1 kHz loop at %s", self.report.realtime)
        t0 = clock()
        pl.t_start = t0
        k = 0
        try:
            while not self._closing.is_set():
                deadline = t0 + k * period
                now = clock()
                if deadline - now > c.spin:
                    time.sleep(deadline - now - c.spin)
                while clock() < deadline:
                    pass
                late = clock() - deadline
                self._lateness.append(late)
                if late > c.max_lateness and pl.overrun is None:
                    pl.overrun = late
                T = k * period
                pose = pl.tick(T)
                if pose is not None:
                    self.backend.command(T, pose)
                    self.report.commanded += 1
                    if pl.robot_fault is None:
                        pl.robot_fault = self.backend.fault()
                    if rec is not None and k % c.record_every == 0:
                        wall = rec.now()
                        rec.record_setpoints(wall, pose.position, pose.orientation)
                        st = self._followed = self.backend.state().pose
                        if st is not None:
                            rec.record_robot_pose(wall, st.position, st.orientation)
                        self.backend.record(rec, wall)
                    elif k % 20 == 0:  # for the state publication
                        self._followed = self.backend.state().pose
                self.report.ticks = k + 1
                k += 1
                if pl.state == DONE:
                    break
        except BaseException as exc:
            self._error = exc
            log.exception("bridge control loop failed")
            self.report.outcome, self.report.message = "error", f"{type(exc).__name__}: {exc}"
        finally:
            self._done.set()

    # -- state publication --------------------------------------------------------------
    def state(self, final: bool = False) -> sp.BridgeState:
        """What the bridge reports on its state key now (``final``: after :meth:`close`)."""
        ing, pl, r = self.ingest, self.playout, self.report
        done = final or pl.state == DONE
        f = self._followed
        return sp.BridgeState(
            stream_id=self.stream_id, state=pl.state, outcome=r.outcome if done else "",
            message=r.message if done else "", final=final, t=float(pl.T_prev or 0.0),
            received=ing.received, accepted=ing.validator.accepted, played=r.played,
            duplicates=ing.duplicates, missing=ing.missing,
            control_refused=ing.control_refused,
            rejected={k: n for k, n in dict(ing.validator.rejected).items() if n},
            position=None if f is None else [float(x) for x in f.position],
            orientation=None if f is None else [float(x) for x in f.orientation],
            limits=self.limits.to_dict())

    def _publish_state(self, final: bool = False, record: bool = False) -> None:
        if self._final_sent:
            return
        self._final_sent = final
        st = self.state(final)
        if self._state_pub is not None:
            try:
                self._state_pub.put(st.encode())
            except Exception:  # a closing session: the state is also in the report
                log.debug("bridge state not published", exc_info=True)
        if record and self.recorder is not None:
            try:
                self.recorder.record_log(None, "bridge state " + st.encode().decode(),
                                         "info", name="bridge-state")
            except MeshDMPError:
                pass

    def _state_loop(self) -> None:
        period = 1.0 / self.config.state_rate_hz
        last_state, last_recorded = None, -math.inf
        while not (self._closing.is_set() or self._done.is_set()):
            now = time.monotonic()
            state = self.playout.state
            record = state != last_state or now - last_recorded >= 1.0  # /log: 1 Hz + changes
            self._publish_state(record=record)
            if record:
                last_state, last_recorded = state, now
            self._closing.wait(period)
        if self._done.is_set():  # the run has ended: say how, at once
            self._publish_state(final=True, record=True)

    def start(self) -> "Bridge":
        """Declare the subscriptions and start the ingest, control and state threads."""
        if self.config.switch_interval is not None:
            self._old_switch = sys.getswitchinterval()
            sys.setswitchinterval(self.config.switch_interval)
        if self.session is not None:
            self._subscribe()
            if self.config.state_rate_hz > 0:
                import zenoh

                self._state_pub = self.session.declare_publisher(
                    keys.bridge_state_key(self.stream_id),
                    encoding=zenoh.Encoding.APPLICATION_JSON)
        loops = [(self._ingest_loop, "bridge-ingest"), (self._control_loop, "bridge-1kHz")]
        if self.config.state_rate_hz > 0:
            loops.append((self._state_loop, "bridge-state"))
        for target, name in loops:
            th = threading.Thread(target=target, name=name, daemon=True)
            th.start()
            self._threads.append(th)
        return self

    def wait(self, timeout: float | None = None) -> bool:
        """Block until the run has ended (True) or ``timeout`` passed (False)."""
        return self._done.wait(timeout)

    @property
    def done(self) -> bool:
        return self._done.is_set()

    def close(self) -> BridgeReport:
        """Stop the threads, undeclare the subscriptions, complete and return the report."""
        self._closing.set()
        self._wake.set()
        for th in self._threads:
            th.join(timeout=5.0)
        for sub in self._subs:
            try:
                sub.undeclare()
            except Exception:
                pass
        self._subs.clear()
        if self._old_switch is not None:
            sys.setswitchinterval(self._old_switch)
            self._old_switch = None
        self._fill_report()
        self._publish_state(final=True, record=True)
        if self._state_pub is not None:
            try:
                self._state_pub.undeclare()
            except Exception:
                pass
            self._state_pub = None
        if self.recorder is not None:
            r = self.report
            self.recorder.record_log(None, f"bridge run ended: {r.outcome} ({r.message}); "
                                     f"rejected {r.rejected_total}, played {r.played}",
                                     "info" if r.outcome == "completed" else "warning",
                                     name="bridge")
            for T, kind, msg in r.events:
                self.recorder.record_log(None, f"[{T:.3f} s] {kind}: {msg}",
                                         "warning" if kind in ("fault", "refused") else "info",
                                         name="bridge")
        return self.report

    def _fill_report(self) -> None:
        r, ing = self.report, self.ingest
        self.playout.finalize()
        r.chunks, r.bad_chunks, r.received = ing.chunks, ing.bad_chunks, ing.received
        r.accepted = ing.validator.accepted
        r.rejected = {k: v for k, v in ing.validator.rejected.items() if v}
        r.duplicates, r.gaps, r.missing = ing.duplicates, ing.gaps, ing.missing
        r.gap_ranges = list(ing.gap_ranges)
        r.control_refused, r.refusals = ing.control_refused, list(ing.refusals)
        if self._lateness:
            lat = np.asarray(self._lateness)
            r.max_lateness = float(lat.max())
            r.p99_lateness = float(np.percentile(lat, 99))
            r.late_ticks = int((lat > 1.0 / self.config.rate_hz).sum())
        te = self.backend.tracking_error()
        r.tracking = te.to_dict() if te is not None else None

    def __enter__(self) -> "Bridge":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()


def run_bridge(session_or_config, stream_id: str, backend: RobotBackend | None = None,
               recorder=None, *, config: BridgeConfig | None = None, mesh=None,
               ready: threading.Event | Callable[[], None] | None = None,
               timeout: float | None = None) -> BridgeReport:
    """Run the bridge for one stream until it has ended; return the report.

    Parameters
    ----------
    session_or_config : zenoh.Session, zenoh.Config, or None
        An open session (left open) or a config to open one with (closed at the end).
    stream_id : str
        The stream to follow (subscribe *before* starting the stream on the server).
    backend : RobotBackend, optional
        Default: :class:`~meshdmp.client.robot.SimulatedImpedanceRobot` spawning at the first set-point.
    recorder : Recorder, optional
        Records commanded/followed poses and events (not closed here).
    config : BridgeConfig, optional
    mesh : Mesh, optional
        Enables the off-surface check.
    ready : threading.Event or callable, optional
        Set / called once the subscriptions are declared: start the stream then.
    timeout : float, optional
        Operator stop (smooth ramp) after this many seconds.
    """
    import zenoh

    from meshdmp.client.robot import SimulatedImpedanceRobot

    if session_or_config is None:
        raise ValueError("run_bridge needs a zenoh.Session or a zenoh.Config "
                         "(meshdmp.client.zconfig.client_config([endpoint]))")
    own = not isinstance(session_or_config, zenoh.Session)
    if own:
        from ..zconfig import open_session

        session = open_session(session_or_config)
    else:
        session = session_or_config
    backend = backend or SimulatedImpedanceRobot()
    bridge = Bridge(session, stream_id, backend, recorder, config=config, mesh=mesh)
    try:
        bridge.start()
        if isinstance(ready, threading.Event):
            ready.set()
        elif callable(ready):
            ready()
        try:
            if not bridge.wait(timeout):
                bridge.request_stop()
                bridge.wait()
        except KeyboardInterrupt:
            bridge.request_stop()
            bridge.wait(5.0)
        return bridge.close()
    finally:
        if not bridge._closing.is_set():
            bridge.close()
        if own:
            session.close()
