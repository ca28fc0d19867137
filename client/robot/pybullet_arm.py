"""The pybullet plumbing of the simulated iiwa: one physics client holding the arm with its
tool (:class:`PybulletArm`).

The URDF (:func:`~meshdmp.client.robot.tool.urdf_with_tool`) is loaded with its own inertias
(``URDF_USE_INERTIA_FROM_FILE``; otherwise pybullet estimates them from the collision shapes),
link and joint damping set to zero (the controller damps).
:class:`~meshdmp.client.robot.iiwa.Iiwa14Robot` holds two: the simulated arm, and a kinematic copy for inverse kinematics and the
start-pose check (:mod:`.iiwa_ik`).
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from meshdmp.errors import MeshDMPError
from meshdmp.rotations import quat_to_matrix

from .joint_limits import N_JOINTS
from .tool import Tool, urdf_with_tool

__all__ = ["PybulletArm", "import_pybullet"]


def import_pybullet():
    """The pybullet module, or a :class:`~meshdmp.errors.MeshDMPError` that says to install it."""
    try:
        import pybullet
    except ImportError as exc:  # pragma: no cover - pybullet is a dependency
        raise MeshDMPError("the iiwa14 backend needs pybullet (pip install pybullet)") from exc
    return pybullet


class PybulletArm:
    """One pybullet client holding the arm (and optionally the part): the shared plumbing."""

    def __init__(self, tool: Tool, dt: float):
        import pybullet as pb

        self.pb = pb
        self.cid = pb.connect(pb.DIRECT)
        with tempfile.TemporaryDirectory() as d:
            path = Path(d) / "iiwa14_tool.urdf"
            path.write_text(urdf_with_tool(tool))
            self.body = pb.loadURDF(str(path), useFixedBase=True,
                                    flags=pb.URDF_USE_INERTIA_FROM_FILE, physicsClientId=self.cid)
        self.tool_link = pb.getNumJoints(self.body, physicsClientId=self.cid) - 1
        self.joints = list(range(N_JOINTS))
        pb.setGravity(0, 0, -9.81, physicsClientId=self.cid)
        pb.setTimeStep(dt, physicsClientId=self.cid)
        for j in range(-1, self.tool_link + 1):
            pb.changeDynamics(self.body, j, linearDamping=0.0, angularDamping=0.0,
                              jointDamping=0.0, physicsClientId=self.cid)
        # the TCP in the tool link's centre-of-mass frame: getLinkState's CoM pose is double
        # precision (its link-frame pose is rounded to float32)
        com = pb.getDynamicsInfo(self.body, self.tool_link, physicsClientId=self.cid)[3]
        self.tcp_in_link = np.array([0.0, 0.0, tool.tcp])
        self.tcp_in_com = self.tcp_in_link - np.asarray(com)
        self.jacobian_point = self._jacobian_convention()

    def _jacobian_convention(self) -> list[float]:
        """``calculateJacobian``'s ``localPosition`` for the TCP, checked against a central
        difference of the forward kinematics: from the link frame or from the centre of mass
        (DESIGN-NOTES says the latter for link 7; the fixed tool link takes the former)."""
        q = np.array([0.1, 0.5, -0.2, -1.2, 0.3, 0.9, 0.4])
        qd = np.array([0.3, -0.2, 0.5, 0.4, 0.8, -0.6, 0.9])
        h = 1e-6
        self.set_q(q + h * qd)
        xp = self.tcp()[0]
        self.set_q(q - h * qd)
        xm = self.tcp()[0]
        fd = (xp - xm) / (2 * h)
        zeros = [0.0] * N_JOINTS
        best: list[float] | None = None
        err = np.inf
        for lp in (self.tcp_in_link, self.tcp_in_com):
            lin, _ = self.pb.calculateJacobian(self.body, self.tool_link, lp.tolist(), q.tolist(),
                                               zeros, zeros, physicsClientId=self.cid)
            e = float(np.linalg.norm(np.asarray(lin) @ qd - fd))
            if e < err:
                best, err = lp.tolist(), e
        if best is None or err > 1e-6:
            raise MeshDMPError(f"pybullet's Jacobian does not match its kinematics ({err:.2e} m/s)")
        self.set_q(np.zeros(N_JOINTS))
        return best

    def set_q(self, q) -> None:
        for j, v in zip(self.joints, q):
            self.pb.resetJointState(self.body, j, float(v), 0.0, physicsClientId=self.cid)

    def tcp(self) -> tuple[np.ndarray, np.ndarray]:
        """TCP position (3,) and rotation matrix (3, 3) in the base frame, at the current state."""
        ls = self.pb.getLinkState(self.body, self.tool_link, computeForwardKinematics=1,
                                  physicsClientId=self.cid)
        R = self.matrix(ls[1])
        return np.asarray(ls[0]) + R @ self.tcp_in_com, R

    def matrix(self, q) -> np.ndarray:
        """Rotation matrix (3, 3) of one quaternion ``(x, y, z, w)`` (the compiled kernel,
        about a microsecond per call)."""
        return quat_to_matrix(np.asarray(q, dtype=np.float64))

    def joint_states(self) -> tuple[np.ndarray, np.ndarray]:
        """Joint positions (rad) and speeds (rad/s) now, shape (7,) each."""
        js = self.pb.getJointStates(self.body, self.joints, physicsClientId=self.cid)
        return np.array([s[0] for s in js]), np.array([s[1] for s in js])

    def link_name(self, j: int) -> str:
        """The URDF name of link ``j`` (-1: the base)."""
        if j < 0:
            return "lbr_iiwa_link_0"
        return self.pb.getJointInfo(self.body, j, physicsClientId=self.cid)[12].decode()

    def link_frames(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """Position (3,) and quaternion (4,) of the frames of links 1-7 and the tool (base frame)."""
        out = []
        for j in range(self.tool_link + 1):
            ls = self.pb.getLinkState(self.body, j, computeForwardKinematics=1,
                                      physicsClientId=self.cid)
            out.append((np.asarray(ls[4]), np.asarray(ls[5])))
        return out

    def dynamics(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                np.ndarray, np.ndarray]:
        """What one control step needs, at the current state: joint positions ``q`` and speeds
        ``qd`` (7,), the TCP position (3,) and rotation (3, 3) (base frame), its Jacobian (6, 7)
        (linear; angular), the joint-space inertia (7, 7) and the gravity and Coriolis torques
        (7,) (inverse dynamics at zero acceleration)."""
        pb, cid, body = self.pb, self.cid, self.body
        js = pb.getJointStates(body, self.joints, physicsClientId=cid)
        q = np.array([s[0] for s in js])
        qd = np.array([s[1] for s in js])
        ql, qdl = q.tolist(), qd.tolist()
        zeros = [0.0] * N_JOINTS
        ls = pb.getLinkState(body, self.tool_link, computeForwardKinematics=1,
                             physicsClientId=cid)
        R = self.matrix(ls[1])
        x = np.asarray(ls[0]) + R @ self.tcp_in_com
        lin, rot = pb.calculateJacobian(body, self.tool_link, self.jacobian_point, ql, qdl,
                                        zeros, physicsClientId=cid)
        J = np.array(lin + rot)
        M = np.array(pb.calculateMassMatrix(body, ql, physicsClientId=cid))
        n = np.array(pb.calculateInverseDynamics(body, ql, qdl, zeros, physicsClientId=cid))
        return q, qd, x, R, J, M, n

    def step_with_torques(self, tau: np.ndarray) -> None:
        """Command the joint torques ``tau`` (7,) (Nm) and advance the physics one step."""
        self.pb.setJointMotorControlArray(self.body, self.joints, self.pb.TORQUE_CONTROL,
                                          forces=tau.tolist(), physicsClientId=self.cid)
        self.pb.stepSimulation(physicsClientId=self.cid)

    def contact_force(self, other: int) -> float:
        """The summed normal force (N) of the arm's contacts with body ``other``."""
        force = 0.0
        for c in self.pb.getContactPoints(self.body, other, physicsClientId=self.cid):
            force += c[9]
        return force

    def close(self) -> None:
        try:
            self.pb.disconnect(self.cid)
        except Exception:  # already gone
            pass
