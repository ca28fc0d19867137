"""The threaded bridge on a zenoh session: :class:`Bridge` and :func:`run_bridge`.

Three threads: the ingest (:mod:`.ingest`), the 1 kHz loop (:mod:`.playout` ticking the
backend) and the state publication.

**State.**  A third thread publishes :class:`~meshdmp.protocol.setpoints.BridgeState`
on ``meshdmp/v1/stream/{id}/bridge`` at ``state_rate_hz`` (25 Hz) from the start —
counts, the followed pose, the bridge's limits (so a server refuses a plan over
them before streaming) — and a ``final`` one with the outcome as soon as the run
has ended (``rejected`` when no set-point was accepted: the robot did not move).
"""

from __future__ import annotations

import collections
import logging
import math
import sys
import threading
import time
from typing import Any, Callable

import numpy as np
import zenoh

from meshdmp.client.robot import Pose, RobotBackend, SimulatedImpedanceRobot
from meshdmp.errors import MeshDMPError
from meshdmp.limits import MotionLimits
from meshdmp.protocol import keys
from meshdmp.protocol import setpoints
from meshdmp.protocol.zconfig import open_session
from meshdmp.realtime import freeze_start_up_heap, sched_fifo

from .config import BridgeConfig
from .ingest import Ingest
from .playout import Playout
from .report import BridgeReport
from .stop import DONE

__all__ = ["Bridge", "run_bridge"]

log = logging.getLogger("meshdmp.bridge")


class Bridge:
    """Subscribe to a stream and play it out to ``backend`` (see the module docstring).

    Parameters
    ----------
    session : zenoh.Session or None
        None: no subscriptions (feed :meth:`feed_chunk` / :meth:`feed_control` yourself).
    stream_id : str
    backend : RobotBackend
    recorder : meshdmp.protocol.recording.Recorder, optional
        Gets the commanded pose (``/setpoints``), the followed pose (``/robot/pose``)
        and the events (``/log``).
    config : BridgeConfig, optional
    mesh : Mesh, optional
        Enables the off-surface check.
    clock : callable
        Monotonic clock in seconds (``time.perf_counter``).
    ros2 : Ros2Output, optional
        Also publish the commanded pose, twist and state as ROS 2 topics (:mod:`.ros2_out`).
    """

    def __init__(self, session, stream_id: str, backend: RobotBackend, recorder=None, *,
                 config: BridgeConfig | None = None, mesh=None,
                 clock: Callable[[], float] = time.perf_counter, ros2: Any = None):
        keys.check_id(stream_id, what="stream id")
        self.session = session
        self.stream_id = stream_id
        self.backend = backend
        self.recorder = recorder
        self.ros2 = ros2
        self.config = config or BridgeConfig()
        self.clock = clock
        self.report = BridgeReport(stream_id)
        self._raw: collections.deque = collections.deque()
        self._wake = threading.Event()
        self._accepted: collections.deque = collections.deque()
        if mesh is not None:
            # the mesh's search tree (and its compiled projection), built now: built lazily on
            # the first chunk it would hold the GIL for ~0.5 s while the 1 kHz loop must tick
            mesh.project(mesh.vertices[0])
        self.ingest = Ingest(self.config, self._accepted, mesh, on_reject=self._on_reject,
                             stream_id=stream_id, on_refuse=self._on_refuse)
        # payloads received vs handled: one writer each (the receiving thread, the ingest
        # thread), so the counts are exact; a payload being handled is still backlog
        self._fed = self._handled = 0
        self.ingest.backlog = lambda: self._fed > self._handled
        state = backend.state()
        self.playout = Playout(self.config, self._accepted, self.ingest, state.pose, self.report,
                               mesh=mesh)
        #: extra checks of the buffered set-points before the arm moves (``check(t, P, Q)``
        #: raises to refuse): the cell's pre-flight (:mod:`.cell_check`)
        self.checks: list[Callable[[np.ndarray, np.ndarray, np.ndarray], None]] = []
        if type(backend).prepare is not RobotBackend.prepare:
            self.playout.preflight = self._preflight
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

    def add_check(self, check: Callable[[np.ndarray, np.ndarray, np.ndarray], None]) -> None:
        """Check the buffered set-points (times; positions, orientations in the mesh frame)
        with ``check`` before the arm moves; it raises to refuse the stream."""
        self.checks.append(check)
        self.playout.preflight = self._preflight

    def _preflight(self, t: np.ndarray, P: np.ndarray, Q: np.ndarray) -> Pose | None:
        """The bridge's own checks, then the backend's :meth:`~RobotBackend.prepare`."""
        for check in self.checks:
            check(t, P, Q)
        return self.backend.prepare(P, Q)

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
        ros2 = self.ros2
        self.report.realtime = sched_fifo(c.realtime_priority)[1]
        log.info("bridge 1 kHz loop at %s", self.report.realtime)
        t0 = clock()
        wall0_ns = time.time_ns()  # the wall clock of tick 0 (ROS 2 stamps: tick k's is + k periods)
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
                pose = pl.tick(T, late)
                if pl.paused:  # the pre-flight held the loop (the robot holding still): re-anchor
                    t0 += pl.paused
                    pl.t_start = t0
                    pl.paused = 0.0
                if pose is not None:
                    self.backend.command(T, pose)
                    self.report.commanded += 1
                    if ros2 is not None:
                        ros2.commanded(T, wall0_ns + round(T * 1e9), pose)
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
    def state(self, final: bool = False) -> setpoints.BridgeState:
        """What the bridge reports on its state key now (``final``: after :meth:`close`)."""
        ing, pl, r = self.ingest, self.playout, self.report
        done = final or pl.state == DONE
        f = self._followed
        return setpoints.BridgeState(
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
        if self.ros2 is not None:
            self.ros2.state(st, fault=bool(st.outcome) and st.outcome != "completed")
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
                self._state_pub = self.session.declare_publisher(
                    keys.bridge_state_key(self.stream_id),
                    encoding=zenoh.Encoding.APPLICATION_JSON)
        freeze_start_up_heap()  # the mesh, the robot, the kernels live as long as the run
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
               timeout: float | None = None, checks=(), ros2: Any = None) -> BridgeReport:
    """Run the bridge for one stream until it has ended; return the report.

    Call :func:`meshdmp.client.warm.warm_bridge_kernels` once before, so that no numba kernel
    is compiled or loaded inside the 1 kHz loop (``meshdmp bridge`` and the demo do).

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
    checks : sequence of callables
        :meth:`Bridge.add_check`: e.g. the cell's pre-flight
        (:class:`~meshdmp.client.bridge.cell_check.CellCheck`).
    ros2 : Ros2Output, optional
        Publish the commanded pose, twist and state on ROS 2 too (not closed here).
    """
    if session_or_config is None:
        raise ValueError("run_bridge needs a zenoh.Session or a zenoh.Config "
                         "(meshdmp.protocol.zconfig.client_config([endpoint]))")
    own = not isinstance(session_or_config, zenoh.Session)
    if own:
        session = open_session(session_or_config)
    else:
        session = session_or_config
    backend = backend or SimulatedImpedanceRobot()
    bridge = Bridge(session, stream_id, backend, recorder, config=config, mesh=mesh, ros2=ros2)
    for check in checks:
        bridge.add_check(check)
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

