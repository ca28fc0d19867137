"""The play-out: the state machine the 1 kHz loop ticks (no threads, no I/O).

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

**Watchdog.**  Faults: the server's liveliness token disappears (``source_lost``;
~3 ms after a kill, ≤ the lease of a hung peer); no chunk for ``stall_timeout``
(``stall``); the play-out clock reaches the end of the buffered data or a gap
longer than ``max_gap`` (``underrun``, noticed on the tick it happens); a
``StreamEnd`` with reason ``stopped``/``error``.  A stream ending normally
(``completed``) is a planned stop that ends on its last set-point; once such a stream
is all in (its end received and every record up to the last ingested), the server's
token disappearing is logged, not a fault: nothing more is needed from it.

The stop that follows a fault or a planned end is :mod:`.stop`'s.
"""

from __future__ import annotations

import collections
import time
from typing import Callable

import numpy as np

from meshdmp.client.robot import Pose
from meshdmp.errors import MeshDMPError
from meshdmp.protocol import binary_parts
from meshdmp.protocol import setpoints
from meshdmp.rotations import quat_angle, quat_slerp

from .buffer import SetpointBuffer
from .config import BridgeConfig
from .ingest import Ingest
from .report import BridgeReport
from .stop import APPROACH, DONE, HOLD, PLAY, STOP, WAIT, StopRamp

__all__ = ["Playout"]


def _minjerk(tau: float) -> float:
    tau = min(max(tau, 0.0), 1.0)
    return tau ** 3 * (10 - 15 * tau + 6 * tau * tau)


class Playout(StopRamp):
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

    The stop ramp and the commanded pose are its base class's, :class:`.stop.StopRamp`.
    """

    #: after a stream's end with nothing accepted, how long to wait for late chunks (s)
    END_GRACE = 0.3

    def __init__(self, config: BridgeConfig, inbox: collections.deque, ingest: Ingest,
                 robot_pose: Pose | None, report: BridgeReport, mesh=None):
        super().__init__(config, report, mesh)
        #: content hash of the bridge's own copy of the part ("": no copy, not checked)
        self.mesh_hash = "" if mesh is None else binary_parts.mesh_hash(mesh.vertices, mesh.faces)
        self.inbox = inbox
        self.ingest = ingest
        self.robot_pose = robot_pose
        self.state = WAIT
        self.buf = SetpointBuffer(config.max_gap)
        self.first: tuple[float, np.ndarray, np.ndarray] | None = None
        self.first_seq: int | None = None
        self.header: setpoints.StreamHeader | None = None
        self.end_seq: int | None = None
        self.end_reason: str | None = None
        self.end_at: float | None = None
        self.lost: str | None = None
        self.interrupt = False
        self.other_part: str | None = None  # planned on another part (a late header)
        self.robot_fault: str | None = None  # the backend stopped itself (RobotBackend.fault)
        self.overrun: float | None = None
        self.T_prev: float | None = None
        self.late_prev: float | None = None  # the previous tick's lateness (s), for the dwell
        self.s = 0.0               # play-out clock, stream seconds
        self.anchor = 0.0          # bridge time of stream time 0
        self.approach_from: Pose | None = None
        self.approach_start = 0.0
        self.approach_T = 0.0
        self.t_start: float | None = None  # clock time of bridge time 0 (set by the loop)
        #: checks the buffered set-points before the arm moves (the bridge's pre-flight):
        #: ``preflight(t (n,), positions (n, 3), orientations (n, 4))`` raises MeshDMPError /
        #: ValueError to refuse, else returns the robot's pose then (None: unchanged)
        self.preflight: Callable[[np.ndarray, np.ndarray, np.ndarray], Pose | None] | None = None
        self.preparing = False     # holding still while the jitter buffer fills, before the check
        self.paused = 0.0          # seconds the last tick spent in the pre-flight (the loop re-anchors)

    # -- events -------------------------------------------------------------------------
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
                if flags & setpoints.LAST_SETPOINT:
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
                self._check_part(T, h)
            elif kind == "lost":
                if self._all_in():  # nothing more is needed from that server
                    self.event(T, "lost", f"liveliness token {item[1]} disappeared after the "
                               "whole stream was in: playing it to its end")
                else:
                    self.lost = item[1]

    def _check_part(self, T: float, h: setpoints.StreamHeader) -> None:
        """Refuse a stream planned on another part than the bridge's copy (``--mesh``): the
        header's ``mesh_hash`` against the copy's content hash, before anything moves."""
        if not (self.mesh_hash and h.mesh_hash) or h.mesh_hash == self.mesh_hash:
            return
        why = (f"stream {h.stream_id} was planned on mesh {h.mesh!r} with content hash "
               f"{h.mesh_hash}, this bridge's copy of the part (--mesh) has hash "
               f"{self.mesh_hash}: a different part (re-meshed, repaired or another file); "
               "give the bridge the server's mesh")
        if self.state == WAIT:
            self.r.outcome, self.r.message = "refused", why
            self.event(T, "refused", why)
            self.state = DONE
        else:  # the header came late: stop the motion already started, smoothly
            self.other_part = why

    # -- helpers ------------------------------------------------------------------------
    def _all_in(self) -> bool:
        """A ``completed`` stream whose every record up to its last has been ingested."""
        return (self.end_reason == "completed" and self.end_seq is not None
                and self.ingest.processed_seq >= self.end_seq)

    def _faults(self, T: float) -> tuple[str, str] | None:
        if self.interrupt:
            return "interrupted", "stop requested by the operator"
        if self.other_part:
            return "refused", self.other_part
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
        if h is not None and h.n_setpoints > 0 and self.first is not None \
                and self.first_seq is not None:
            return self.first[0] + (h.n_setpoints - 1 - self.first_seq) / h.rate_hz
        return None

    # -- the tick -----------------------------------------------------------------------
    def tick(self, T: float, late: float = 0.0) -> Pose | None:
        """The pose to command at bridge time ``T`` (s), or None (nothing to command yet).

        ``late``: how long after its deadline this tick runs (s, the loop's clock); from it the
        play-out counts the dwell, see :meth:`_count_hold`."""
        self._count_hold(late)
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
                if self.preparing:  # hold still until the buffer is full, then check it
                    if tau >= 1.0:
                        self._run_preflight(T)
                    if self.state == DONE or self.preparing or self.approach_T > 0:
                        return self._hold_robot()
                    tau = 1.0
                if tau >= 1.0:
                    self._start_play(T)
                    st = PLAY
                else:
                    a = _minjerk(tau)
                    assert self.first is not None  # APPROACH starts at the first set-point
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
        if p is None or q is None:  # (set together)
            return None
        return Pose(*self._commanded(p, q, dt))

    def _count_hold(self, late: float) -> None:
        """The dwell: while the stream plays (PLAY or its stop ramp), a tick that runs more
        than one period after the previous one leaves the robot on the previous commanded pose
        (a real arm's own loop keeps it) for every deadline missed in between; the report
        counts those ticks (``held_ticks``), the holds, and the longest (``longest_hold``, s
        beyond its own tick, at ``longest_hold_at``, bridge time of the held pose's tick)."""
        prev, self.late_prev = self.late_prev, late
        if prev is None or self.state not in (PLAY, STOP) or self.T_prev is None:
            return
        period = 1.0 / self.c.rate_hz
        missed = int(round((period + late - prev) / period)) - 1
        if missed < 1:
            return
        r = self.r
        r.held_ticks += missed
        r.holds += 1
        held = late - prev  # beyond the held pose's own period
        if held > r.longest_hold:
            r.longest_hold, r.longest_hold_at = held, self.T_prev

    def _hold_robot(self) -> Pose | None:
        if self.robot_pose is None:
            return None
        return Pose(self.robot_pose.position, self.robot_pose.orientation)

    def _start(self, T: float) -> None:
        self.approach_start = T
        self.approach_T = self._jitter_buffer()
        if self.preflight is not None:  # the arm holds while the buffer fills, then the check
            self.preparing = True
            self.approach_from = self.robot_pose
            self.state = APPROACH
            return
        self._plan_approach(T)

    def _run_preflight(self, T: float) -> None:
        """The pre-flight on every buffered set-point; refuse (DONE) or plan the approach."""
        assert self.preflight is not None
        self.preparing = False
        t = np.array(self.buf.t, dtype=np.float64)
        P = np.array(self.buf.p, dtype=np.float64).reshape(-1, 3)
        Q = np.array(self.buf.q, dtype=np.float64).reshape(-1, 4)
        w0 = time.perf_counter()
        try:
            pose = self.preflight(t, P, Q)
        except (MeshDMPError, ValueError) as exc:
            self.r.outcome = "refused"
            self.r.message = f"pre-flight on the {len(P)} buffered set-points: {exc}; the robot did not move"
            self.event(T, "refused", self.r.message)
            self.state = DONE
            return
        finally:
            self.paused = time.perf_counter() - w0
        self.event(T, "preflight", f"{len(P)} buffered set-points checked in "
                   f"{self.paused:.2f} s before the arm moved")
        if pose is not None:  # the robot was placed (a simulated arm waits above the start)
            self.robot_pose = pose
            self.p = self.q = self.p_prev = self.q_prev = None
        self._plan_approach(T, buffered=True)
        if self.state == APPROACH and self.approach_T > 0:
            self.approach_start = T

    def _plan_approach(self, T: float, buffered: bool = False) -> None:
        """The approach from the robot's pose to the first set-point (or a refusal)."""
        assert self.first is not None  # called on the first set-point
        t0, p0, q0 = self.first
        rp = self.robot_pose
        if buffered:  # the buffer is full already: the approach takes its motion time only
            self.approach_T = 0.0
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
        assert self.first is not None  # after the approach to the first set-point
        t0 = self.first[0]
        self.state = PLAY
        self.s = t0 - (1.0 / self.c.rate_hz)  # the first PLAY tick lands exactly on t0
        self.anchor = T - t0
        self.r.play_started_at = T

    def finalize(self) -> None:
        """Fill the report fields derived at the end."""
        r = self.r
        if self.buf.last_t is not None and r.play_started_at is not None:
            r.dry_at = self.anchor + self.buf.last_t
            if r.fault_at is not None:
                r.detect_delay = r.fault_at - r.dry_at
        r.max_buffer = self.buf.size_max
