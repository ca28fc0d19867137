"""A simulated impedance-controlled end effector: a free 6-DoF mass (no arm, no contact).

:class:`SimulatedImpedanceRobot` integrates a free-floating end effector under a
Cartesian impedance law (paper §IV-B), in the frame of the commanded pose
(tool z axis into the surface, like the iiwa's Cartesian impedance mode)::

    M  a = K_t R_d^T (x_d - x) - D_t R_d^T v        (force, tool frame)
    I  w' = K_r R_d^T log(R_d R^T) - D_r R_d^T w     (torque, tool frame)

with ``K = blkdiag(2500, 2500, 1200, 180, 180, 180)`` (N/m, Nm/rad; the paper's
values), apparent mass ``M = 5 kg`` and rotational inertia ``I = 0.05 kg m^2``
(isotropic; typical apparent values of a light arm's end effector) and critical
damping ``D = 2 sqrt(K M)`` per axis.  Natural frequencies: 22.4 rad/s (x, y),
15.5 rad/s (z), 60 rad/s (rotation), so a 1 kHz semi-implicit Euler step is well
inside its stability limit.  There is no contact model: the tracking error is the
lag of the impedance dynamics, the quantity the paper plots in Fig. 3(b)/5(b).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from meshdmp.rotations import quat_conjugate, quat_from_rotvec, quat_multiply, quat_normalize, \
    quat_rotate, quat_to_rotvec

from .base import PAPER_STIFFNESS, Pose, RobotState
from .simulated import SimulatedRobot

__all__ = ["SimulatedImpedanceRobot"]

_jit = njit(cache=True, nogil=True)


@_jit
def _impedance_steps(x, v, q, w, pd, qd, K, D, M, h, n):
    """``n`` semi-implicit Euler steps of length ``h`` of the impedance law (module docstring).

    State: position x (3,), velocity v (3,), orientation q (4,) xyzw, angular velocity w (3,),
    all world frame; command pd (3,), qd (4,).  Returns the new state and the last wrench (6,).
    """
    qd_conj = quat_conjugate(qd)
    wrench = np.zeros(6)
    for _ in range(n):
        # errors in the tool frame of the command
        e_p = quat_rotate(qd_conj, pd - x)
        v_t = quat_rotate(qd_conj, v)
        e_r = quat_rotate(qd_conj, quat_to_rotvec(quat_multiply(qd, quat_conjugate(q))))  # R_d R^T
        w_t = quat_rotate(qd_conj, w)
        f_t = K[:3] * e_p - D[:3] * v_t
        t_t = K[3:] * e_r - D[3:] * w_t
        f = quat_rotate(qd, f_t)
        tau = quat_rotate(qd, t_t)
        v = v + h * f / M[0]
        w = w + h * tau / M[3]
        x = x + h * v
        # q <- exp(h w) q  (world-frame angular velocity)
        q = quat_normalize(quat_multiply(quat_from_rotvec(h * w), q))
        wrench[:3] = f
        wrench[3:] = tau
    return x, v, q, w, wrench


class SimulatedImpedanceRobot(SimulatedRobot):
    """A free-floating end effector under Cartesian impedance control (simulated).

    Parameters
    ----------
    stiffness : sequence of 6 floats, default :data:`PAPER_STIFFNESS`
        ``K`` diagonal, tool frame: N/m (x, y, z) then Nm/rad (rx, ry, rz).
    mass : float, default 5.0
        Apparent translational mass (kg), isotropic.
    inertia : float, default 0.05
        Apparent rotational inertia (kg m^2), isotropic.
    damping : sequence of 6 floats, optional
        ``D`` diagonal; default critical damping ``2 sqrt(K M)``.
    dt : float, default 0.001
        Integration step (s); ``command`` integrates from the previous command's
        time to ``t`` in steps of at most ``dt`` (zero-order hold; the loop of
        :mod:`.simulated`).
    initial_pose : Pose, optional
        Where the end effector starts.  None: it appears at the first commanded
        pose (a simulation convenience; :meth:`state` reports ``pose=None`` until then).
    keep_history : bool, default True
        Keep every ``(t, commanded, followed)`` sample for :meth:`history` and
        :meth:`tracking_error`.
    """

    def __init__(self, stiffness=PAPER_STIFFNESS, mass: float = 5.0, inertia: float = 0.05,
                 damping=None, dt: float = 0.001, initial_pose: Pose | None = None,
                 keep_history: bool = True):
        K = np.asarray(stiffness, dtype=np.float64)
        if K.shape != (6,) or not (K > 0).all():
            raise ValueError(f"stiffness must be 6 positive numbers, got {stiffness!r}")
        if not (mass > 0 and inertia > 0 and dt > 0):
            raise ValueError("mass, inertia and dt must be positive")
        M = np.array([mass] * 3 + [inertia] * 3)
        D = 2.0 * np.sqrt(K * M) if damping is None else np.asarray(damping, dtype=np.float64)
        if D.shape != (6,) or not (D >= 0).all():
            raise ValueError(f"damping must be 6 non-negative numbers, got {damping!r}")
        super().__init__(dt, keep_history)
        self.K, self.M, self.D = K, M, D
        self._x: np.ndarray | None = None
        self._q: np.ndarray | None = None
        self._v = np.zeros(3)
        self._w = np.zeros(3)
        self._wrench = np.zeros(6)
        if initial_pose is not None:
            self._x = np.array(initial_pose.position, dtype=np.float64)
            self._q = np.array(initial_pose.orientation, dtype=np.float64)
        # load the compiled kernel now (~0.6 s from numba's cache), not in the first 1 kHz tick
        z3, q0 = np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0])
        _impedance_steps(z3, z3, q0, z3, z3, q0, self.K, self.D, self.M, self.dt, 1)

    # -- the stepping loop's hooks (.simulated) --------------------------------------------
    def _on_command(self, t: float, p: np.ndarray, q: np.ndarray) -> None:
        if self._x is None:  # spawn at the first command
            self._x, self._q, self._t = p.copy(), q.copy(), float(t)

    def _simulate(self, span: float, n: int) -> None:
        c = self._cmd
        assert c is not None and self._x is not None and self._q is not None  # _has_reference
        self._x, self._v, self._q, self._w, self._wrench = _impedance_steps(
            self._x, self._v, self._q, self._w, c.position, c.orientation,
            self.K, self.D, self.M, span / n, n)

    def _sample(self, p: np.ndarray, q: np.ndarray) -> tuple:
        assert self._x is not None and self._q is not None  # spawned by _on_command
        return (self._t, p, q, self._x.copy(), self._q.copy())

    def state(self) -> RobotState:
        """Followed pose, last command, velocity and impedance wrench at the last command time."""
        with self._lock:
            x, qf = self._x, self._q
            pose = None if x is None or qf is None else Pose(x.copy(), qf.copy())
            return RobotState(self._t, pose, self._cmd, np.concatenate([self._v, self._w]),
                              self._wrench.copy())
