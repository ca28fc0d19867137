"""Set-point validation: what may reach the robot (runs on the ingest thread).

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

Every check compares with the *accepted path* only (see :mod:`.ingest`): a rejected set-point
changes nothing here.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from meshdmp.errors import OffSurfaceError
from meshdmp.protocol import setpoints
from meshdmp.rotations import angular_speed, quat_angle

from .config import BridgeConfig

__all__ = ["REJECT_REASONS", "SetpointValidator"]


REJECT_REASONS = ("non_finite", "bad_quaternion", "speed", "angular_speed", "jump",
                  "time_order", "seq_window", "off_surface")


class SetpointValidator:
    """Decides, set-point by set-point, what may reach the robot.

    A set-point is judged against the *accepted path* only: a rejected one changes
    nothing here (see "Sequence handling" in :mod:`.ingest`).

    Parameters
    ----------
    config : BridgeConfig
    mesh : Mesh, optional
        Enables the surface check: exact distance by the mesh's own bounding-box tree
        (:meth:`~meshdmp.mesh.Mesh.distance_within`, a few us per set-point:
        ``tests/benchmarks/bench_surface_check.py``; the same tree serves the stop ramp's
        projections), else its ``project(x)`` (``.distance``, raising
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
        self._surface: Callable[[np.ndarray, float], float] | None = getattr(
            mesh, "distance_within", None)
        if self._surface is not None:  # build the tree and load the compiled query now
            self._surface(np.zeros(3), 0.0)
        # and the quaternion kernels: numba loads (or compiles) them on first use, holding the
        # GIL for up to a second: the first set-point's check would overrun the 1 kHz loop
        q1 = np.array([0.0, 0.0, 0.0, 1.0])
        quat_angle(q1, q1), angular_speed(q1, q1, 1.0)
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

    def use_header(self, header: setpoints.StreamHeader) -> None:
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
            if angular_speed(q0, q, dt) > c.max_angular_speed * (1 + 1e-6) + 1e-9 / dt:
                return "angular_speed"
        if self._surface is not None:
            if self._surface(p, c.surface_tolerance) > c.surface_tolerance:
                return "off_surface"
        elif self.mesh is not None:
            try:
                dist = float(self.mesh.project(p).distance)
            except OffSurfaceError:
                return "off_surface"
            if dist > c.surface_tolerance:
                return "off_surface"
        return None
