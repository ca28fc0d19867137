"""The stepping loop the simulated robot backends share, and their per-command history.

A simulated backend (:class:`~meshdmp.client.robot.point_mass.SimulatedImpedanceRobot`,
:class:`~meshdmp.client.robot.iiwa.Iiwa14Robot`) is a :class:`SimulatedRobot`: the bridge's
``command(t, pose)`` advances the simulation from the previous command's time to ``t`` under the
previous command (a zero-order hold), in ``ceil((t - t_prev) / dt)`` steps, then takes ``pose``
and keeps one sample for :meth:`~SimulatedRobot.history` and
:meth:`~SimulatedRobot.tracking_error`.  A backend says what one step is and what a sample holds
through the hooks below; the loop, its checks (time never goes backwards, the pose is finite),
the lock and the history are written once, here::

    command(t, pose)
      _on_command(t, p, q)       first command: spawn / start the clock
      t < t_prev: ValueError
      _takes(t, p, q)?           False: hold (no simulation; only t and the command change)
      _has_reference() and t > t_prev: _simulate(t - t_prev, n)
      t_prev = t; command = pose; _take(p, q); history += _sample(p, q)
"""

from __future__ import annotations

import math
import threading

import numpy as np

from meshdmp.rotations import quat_angle_many

from .base import Pose, RobotBackend, TrackingError, pose_arrays

__all__ = ["SimulatedRobot", "pose_errors"]


def pose_errors(history: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Commanded vs followed error of each sample of a :meth:`SimulatedRobot.history`: the
    position error norm (n,) (m) and the rotation angle between the orientations (n,) (rad)."""
    ep = np.linalg.norm(history["commanded_position"] - history["followed_position"], axis=1)
    eq = quat_angle_many(history["commanded_orientation"], history["followed_orientation"])
    return ep, eq


class SimulatedRobot(RobotBackend):
    """A simulated backend advanced by :meth:`command` (module docstring).

    Parameters
    ----------
    dt : float
        Simulation step (s).
    keep_history : bool
        Keep a sample at each command for :meth:`history` and :meth:`tracking_error`.
    """

    #: :meth:`history`'s columns: name and the shape of one sample (the first five are every
    #: backend's; a backend adds its own after them)
    HISTORY_COLUMNS: tuple[tuple[str, tuple[int, ...]], ...] = (
        ("t", ()), ("commanded_position", (3,)), ("commanded_orientation", (4,)),
        ("followed_position", (3,)), ("followed_orientation", (4,)))
    #: :meth:`tracking_error` needs this many samples
    MIN_TRACKING_SAMPLES = 1

    def __init__(self, dt: float, keep_history: bool):
        self.dt = float(dt)
        self.keep_history = keep_history
        self._lock = threading.Lock()
        self._t = 0.0
        self._cmd: Pose | None = None
        self._hist: list[tuple] = []

    # -- the loop -------------------------------------------------------------------------
    def command(self, t: float, pose: Pose) -> None:
        """Simulate up to ``t`` under the previous command, then take ``pose``.

        Raises
        ------
        ValueError
            ``t`` earlier than the previous command, or a non-finite pose.
        """
        self._step_to(t, pose)

    def _step_to(self, t: float, pose: Pose) -> bool:
        """:meth:`command`'s loop; False when the backend held instead (:meth:`_takes`)."""
        p, q = pose_arrays(pose)
        with self._lock:
            self._on_command(t, p, q)
            if t < self._t - 1e-12:
                raise ValueError(f"command time went backwards: {t} < {self._t}")
            if not self._takes(t, p, q):
                self._t = float(t)
                self._cmd = Pose(p, q)
                return False
            if self._has_reference() and t > self._t:
                span = float(t) - self._t
                self._simulate(span, max(1, int(math.ceil(span / self.dt - 1e-9))))
            self._t = float(t)
            self._cmd = Pose(p, q)
            self._take(p, q)
            if self.keep_history:
                self._hist.append(self._sample(p, q))
        return True

    # -- the hooks (called under the lock) ------------------------------------------------
    def _on_command(self, t: float, p: np.ndarray, q: np.ndarray) -> None:
        """Before anything else (the first command may spawn the robot or start its clock)."""

    def _takes(self, t: float, p: np.ndarray, q: np.ndarray) -> bool:
        """Whether to follow this command (default: always); False holds still."""
        return True

    def _has_reference(self) -> bool:
        """Whether there is a command to simulate towards (default: a previous command)."""
        return self._cmd is not None

    def _simulate(self, span: float, n: int) -> None:
        """Advance ``span`` seconds in ``n`` steps under the previous command."""
        raise NotImplementedError

    def _take(self, p: np.ndarray, q: np.ndarray) -> None:
        """Take the new command (position (3,), unit quaternion (4,)) as the reference
        (``self._cmd`` is already set)."""

    def _sample(self, p: np.ndarray, q: np.ndarray) -> tuple:
        """One history row, the columns of :data:`HISTORY_COLUMNS` in order."""
        raise NotImplementedError

    def _history_columns(self, out: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """The stacked samples as :meth:`history` returns them (a backend keeping its own
        frame converts here); default: as kept."""
        return out

    def _tracking(self, history: dict[str, np.ndarray]) -> TrackingError:
        """:meth:`tracking_error` of a history with enough samples."""
        return TrackingError.from_errors(*pose_errors(history))

    # -- reporting ------------------------------------------------------------------------
    def history(self) -> dict[str, np.ndarray]:
        """Samples kept at each command.

        Returns
        -------
        dict
            ``t`` (n,), ``commanded_position`` (n, 3), ``commanded_orientation`` (n, 4),
            ``followed_position`` (n, 3), ``followed_orientation`` (n, 4), then the backend's
            own columns (:data:`HISTORY_COLUMNS`).  The followed pose is the one reached at
            ``t`` under the previous command.
        """
        with self._lock:
            h = list(self._hist)
        if not h:
            return {k: np.empty((0, *shape)) for k, shape in self.HISTORY_COLUMNS}
        return self._history_columns(
            {k: np.array(col) for (k, _), col in zip(self.HISTORY_COLUMNS, zip(*h))})

    def tracking_error(self) -> TrackingError | None:
        """RMS and max of the commanded vs followed error over the history (None: too few
        samples)."""
        h = self.history()
        if len(h["t"]) < self.MIN_TRACKING_SAMPLES:
            return None
        return self._tracking(h)
