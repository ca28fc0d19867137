"""The stop ramp, and the bookkeeping of the commanded pose it starts from.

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

import logging
from typing import Literal, cast

import numpy as np

from meshdmp.errors import OffSurfaceError
from meshdmp.protocol import setpoints
from meshdmp.rotations import angular_velocity, quat_angle, quat_from_rotvec, quat_multiply, \
    quat_normalize, quat_slerp

from .buffer import SetpointBuffer
from .config import BridgeConfig
from .report import BridgeReport

__all__ = ["StopRamp"]

log = logging.getLogger("meshdmp.bridge")

#: a state of the play-out, one of :data:`meshdmp.protocol.setpoints.BRIDGE_STATES`
State = Literal["wait", "approach", "play", "stop", "hold", "done"]
WAIT, APPROACH, PLAY, STOP, HOLD, DONE = cast(tuple[State, State, State, State, State, State],
                                              setpoints.BRIDGE_STATES)


class StopRamp:
    """The commanded pose and the stop ramp of :class:`~meshdmp.client.bridge.playout.Playout`
    (its base class; see the module docstring).

    Parameters
    ----------
    config : BridgeConfig
    report : BridgeReport
    mesh : Mesh, optional
        With ``project`` and ``exp`` (a :class:`~meshdmp.mesh.Mesh`): a stop past the
        last buffered set-point walks on the surface instead of a straight line.
    """

    # set by the play-out, read by the ramp
    state: State
    buf: SetpointBuffer
    first: tuple[float, np.ndarray, np.ndarray] | None
    s: float

    def __init__(self, config: BridgeConfig, report: BridgeReport, mesh=None):
        self.c = config
        self.r = report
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

    # -- events -------------------------------------------------------------------------
    def event(self, T: float, kind: str, message: str) -> None:
        self.r.events.append((T, kind, message))
        (log.warning if kind in ("fault", "refused") else log.info)("bridge %s at %.3f s: %s",
                                                                     kind, T, message)

    def _velocity(self) -> tuple[np.ndarray, np.ndarray]:
        if self.p_prev is None or self.p is None or self.q_prev is None or self.q is None:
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

    def _stop_step(self, T: float, dt: float) -> tuple[np.ndarray | None, np.ndarray | None]:
        if self.p is None or self.q is None:  # (set together)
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
            assert p is not None and q is not None  # a sample on the path, or extrapolated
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
        assert self.p is not None  # the ramp extrapolates from a commanded pose
        if self.on_mesh is None:
            return self.p + self.v_unit * step
        m = self.mesh
        self.v_unit = m.to_tangent(self.on_mesh, self.v_unit)
        self.on_mesh = m.exp(self.on_mesh, self.v_unit * step)
        return self.on_mesh.position + self.height * m.face_normals[self.on_mesh.face]

    def _commanded(self, p: np.ndarray, q: np.ndarray,
                   dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Take ``(p, q)`` as the commanded pose (copies, in the previous one's hemisphere);
        returns the copies."""
        if self.p is not None and self.q is not None:
            if q is not self.q and float(q @ self.q) < 0:
                q = -q
            self.r.max_step = max(self.r.max_step, float(np.linalg.norm(p - self.p)))
            ang = quat_angle(q, self.q)
            self.r.max_angle_step = max(self.r.max_angle_step, ang)
        self.p_prev, self.q_prev = self.p, self.q
        self.p, self.q = p_new, q_new = np.array(p, dtype=np.float64), np.array(q, dtype=np.float64)
        self.dt_prev = dt
        return p_new, q_new
