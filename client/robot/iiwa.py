"""The paper's robot, simulated: a KUKA LBR iiwa 14 R820 in pybullet under Cartesian impedance.

:class:`Iiwa14Robot` is a :class:`~meshdmp.client.robot.base.RobotBackend`: the bridge calls
``command(t, pose)`` once per 1 kHz tick and the simulation advances to ``t`` in
1 ms steps.  Every step runs, in Python, the controller a torque-controlled arm
runs on its real-time side (paper §IV-B)::

    e   = [x_d - x ; log(R_d R^T)]                    pose error (world frame, TCP)
    F   = Lambda (a_d - Jdot qdot) + K e + D (v_d - J qdot)
    tau = J^T F + n(q, qdot) + N^T (k_0 (q_0 - q) - d_0 qdot)          clipped at tau_max

with ``K = R_d blkdiag(2500, 2500, 1200 N/m; 180, 180, 180 Nm/rad) R_d^T`` (the
paper's stiffness in the commanded tool frame), ``Lambda = (J M^-1 J^T)^-1`` the
task-space inertia and ``D = Lambda^1/2 K^1/2 + K^1/2 Lambda^1/2`` (critical damping
per direction), ``n`` gravity and Coriolis from pybullet's inverse dynamics, ``N^T
= I - J^T (M^-1 J^T Lambda)^T`` the dynamically consistent nullspace projector with
a posture term towards ``q_0`` (the configuration at the start of the plan).
``v_d, a_d`` are finite differences of the commanded TCP pose (the task-space
acceleration feed-forward: DESIGN-NOTES "Robot simulation" measured 2.5 -> 1.6 mm).

The model
---------
* ``pybullet_data/kuka_iiwa/model.urdf`` (inside the pybullet wheel; nothing is
  downloaded), loaded with its own inertias (``URDF_USE_INERTIA_FROM_FILE``); link
  and joint damping set to zero (the controller damps); the default velocity motors
  disabled; ``TORQUE_CONTROL`` each step.  A tool link is added to the URDF on the
  fly: a 0.1 m shaft on the flange (z = 0.045 m in link 7) ending in a sphere
  (radius 10 mm) that is the only colliding part of the tool; the TCP is the
  sphere's front point on the tool z axis.
* The workpiece is a static concave triangle-mesh collider
  (``GEOM_FORCE_CONCAVE_TRIMESH``, mass 0) at ``part_pose`` (the mesh frame in the
  robot's base frame; default: the part's centre 0.6 m in front of the robot, its
  top 0.3 m above the base), friction 0.3, ``contactBreakingThreshold`` 1 mm (the
  default 20 mm gives 150 N spikes on a trimesh).
* The set-point is pressed ``press_depth`` into the surface along the tool z axis
  (``contact_force / K_z``: 10 N / 1200 N/m = 8.3 mm), so the z stiffness presses
  ~10 N; the depth ramps in over the first ``press_ramp`` seconds.

Poses in and out are in the **mesh frame** (what the planner and the bridge use);
the backend converts with ``part_pose``.

Limits (:data:`IIWA14_LIMITS`)
------------------------------
The real LBR iiwa 14 R820's torque (320, 320, 176, 176, 110, 40, 40 Nm) and speed
(85, 85, 100, 75, 130, 135, 135 deg/s) limits, and the URDF's position limits (the
URDF's own torque and speed values, 300 Nm and 10 rad/s, are wrong).  Every step
checks the commanded torque (before clipping), the joint speeds and positions; the
first violation is a *fault*: the reference stops following the commands and
brakes to rest along its last velocity within ``stop_time`` (linear ramp), every
violation is recorded (:attr:`Iiwa14Robot.violations`), and :meth:`fault` tells
the bridge, which stops the stream.

Reach
-----
:meth:`Iiwa14Robot.check_reach` runs inverse kinematics along a plan (every
``every``-th sample, each solve seeded with the previous one) on a separate
kinematic copy of the arm and raises :class:`UnreachableError` naming the first
sample that cannot be reached within 1 mm / 1 deg inside the joint limits.
"""

from __future__ import annotations

import math
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numba import njit

from meshdmp.errors import CollisionError, MeshDMPError, UnreachableError
from meshdmp.rotations import matrix_to_rotvec, quat_angle_many, quat_from_matrix_many, \
    quat_from_rotvec, quat_to_matrix, quat_to_matrix_many

from .base import PAPER_STIFFNESS, Pose, RobotBackend, RobotState, TrackingError, pose_arrays
from .workpiece import PartPatch, arm_part_intersections

__all__ = [
    "IIWA14_LIMITS",
    "Iiwa14Robot",
    "IiwaTracking",
    "JointLimits",
    "JointLimitViolation",
    "PlanRun",
    "StartPoseCollisionError",
    "Tool",
    "UnreachableError",
    "default_part_pose",
    "follow_plan",
    "impedance_torque",
]

_jit = njit(cache=True, nogil=True)

N_JOINTS = 7


class StartPoseCollisionError(CollisionError):
    """The part meets the arm where it rests before moving; names the link."""


@dataclass(frozen=True)
class JointLimits:
    """Joint limits of an arm (SI: rad, rad/s, Nm), shape (7,) each."""

    lower: np.ndarray
    upper: np.ndarray
    speed: np.ndarray
    torque: np.ndarray


#: KUKA's specification of the LBR iiwa 14 R820 (speed, torque) and the URDF's position limits
#: (+-170, +-120, +-170, +-120, +-170, +-120, +-175 deg)
IIWA14_LIMITS = JointLimits(
    lower=-np.radians([170.0, 120.0, 170.0, 120.0, 170.0, 120.0, 175.0]),
    upper=np.radians([170.0, 120.0, 170.0, 120.0, 170.0, 120.0, 175.0]),
    speed=np.radians([85.0, 85.0, 100.0, 75.0, 130.0, 135.0, 135.0]),
    torque=np.array([320.0, 320.0, 176.0, 176.0, 110.0, 40.0, 40.0]),
)


@dataclass(frozen=True)
class Tool:
    """The polishing tool on the flange: a shaft along the flange z axis ending in a sphere.

    Attributes
    ----------
    length : float
        Flange to the sphere's centre (m).
    tip_radius : float
        Sphere radius (m); the TCP is the sphere's front point, ``length + tip_radius``
        from the flange.
    shaft_radius : float
        Visual only (m).
    mass : float
        kg, at the shaft's middle.
    """

    length: float = 0.10
    tip_radius: float = 0.01
    shaft_radius: float = 0.02
    mass: float = 0.5

    @property
    def tcp(self) -> float:
        """Flange to TCP along z (m)."""
        return self.length + self.tip_radius


@dataclass(frozen=True)
class JointLimitViolation:
    """One joint limit exceeded at one step.

    Attributes
    ----------
    t : float
        Backend time (s).
    joint : int
        1-based joint number (A1 ... A7).
    kind : str
        ``"torque"`` (commanded, before clipping), ``"speed"`` or ``"position"``.
    value, limit : float
        SI units; for positions the limit is the bound that was crossed.
    """

    t: float
    joint: int
    kind: str
    value: float
    limit: float

    def __str__(self) -> str:
        unit = {"torque": "Nm", "speed": "rad/s", "position": "rad"}[self.kind]
        return (f"A{self.joint} {self.kind} {self.value:+.3f} {unit} beyond the limit "
                f"{self.limit:+.3f} {unit} at t = {self.t:.3f} s")


@dataclass(frozen=True)
class IiwaTracking(TrackingError):
    """:class:`~meshdmp.client.robot.base.TrackingError` of the simulated iiwa, plus contact and limits.

    ``position_*`` is the **tangential** error: the followed TCP's offset from the
    commanded surface point in the commanded tool's x-y plane (along the tool z axis
    the TCP stays ``press_depth`` short of the set-point by design: ``normal_mean``).
    Force figures use the 20 ms moving mean of the tool's normal contact force, over the
    **contact phase** only: from the first to the last sample pressing at least half the
    target (``contact_seconds``); the time before it (waiting, the approach, pressing in:
    ``approach_seconds``, its largest force ``approach_force_max``) and after it (the
    retreat: ``retreat_seconds``, ``retreat_force_max``) are reported apart.  ``patch_*``:
    the part's collision patch (:mod:`.workpiece`): faces now, bodies built, build seconds.
    ``sim_seconds`` simulated in ``wall_seconds`` (inside :meth:`Iiwa14Robot.command`) and
    ``cpu_seconds`` of that thread's CPU time: on a shared machine the wall time includes the
    waits for a core, the CPU time is what the simulation itself costs.
    """

    normal_mean: float = 0.0
    force_mean: float = 0.0
    force_std: float = 0.0
    force_target: float = 0.0
    force_within: float = 0.0
    no_contact: float = 0.0
    contact_seconds: float = 0.0
    approach_seconds: float = 0.0
    retreat_seconds: float = 0.0
    approach_force_max: float = 0.0
    retreat_force_max: float = 0.0
    violations: int = 0
    speed_margin: float = 0.0
    torque_margin: float = 0.0
    position_margin: float = 0.0
    sim_seconds: float = 0.0
    wall_seconds: float = 0.0
    cpu_seconds: float = 0.0
    patch_faces: int = 0
    patch_crops: int = 0
    patch_seconds: float = 0.0

    def to_dict(self) -> dict:
        d = super().to_dict()
        for k in ("normal_mean", "force_mean", "force_std", "force_target", "force_within",
                  "no_contact", "contact_seconds", "approach_seconds", "retreat_seconds",
                  "approach_force_max", "retreat_force_max", "violations", "speed_margin",
                  "torque_margin", "position_margin", "sim_seconds", "wall_seconds", "cpu_seconds",
                  "patch_faces", "patch_crops", "patch_seconds"):
            d[k] = getattr(self, k)
        return d


def default_part_pose(mesh, front: float = 0.6, height: float = 0.3, yaw: float = -90.0) -> Pose:
    """Where to put ``mesh`` in front of the robot: its bounding box's centre ``front`` m along
    the base x axis, its top ``height`` m above the base, turned ``yaw`` degrees about z.

    The default turn lays the mesh's x axis (the long side of the built-in ``fender``) across
    in front of the robot (along the base's +y), so that a path along the part keeps its
    distance from the base (the elbow A4 nears its 120 deg limit closer than ~0.45 m, the arm
    stretches out beyond ~0.78 m), and so that the planner's first tool x axis (the world axis
    least aligned with the normal: mesh x on a part facing up) leaves A7 mid-range.
    """
    lo, hi = mesh.vertices.min(axis=0), mesh.vertices.max(axis=0)
    c = 0.5 * (lo + hi)
    a = math.radians(yaw)
    Rz = np.array([[math.cos(a), -math.sin(a), 0.0], [math.sin(a), math.cos(a), 0.0], [0.0, 0.0, 1.0]])
    p = np.array([front, 0.0, height - hi[2]]) - Rz @ np.array([c[0], c[1], 0.0])
    return Pose.of(p, [0.0, 0.0, math.sin(a / 2), math.cos(a / 2)])


def _urdf_with_tool(tool: Tool) -> str:
    """The pybullet_data iiwa URDF with absolute mesh paths and the tool link appended."""
    import pybullet_data

    root = Path(pybullet_data.getDataPath()) / "kuka_iiwa"
    text = (root / "model.urdf").read_text()
    text = text.replace('filename="meshes/', f'filename="{root}/meshes/')
    L, r, rs, m = tool.length, tool.tip_radius, tool.shaft_radius, tool.mass
    ixx = m * (3 * rs ** 2 + L ** 2) / 12
    link = f"""
  <link name="tool">
    <inertial><origin xyz="0 0 {L / 2}"/><mass value="{m}"/>
      <inertia ixx="{ixx}" ixy="0" ixz="0" iyy="{ixx}" iyz="0" izz="{m * rs ** 2 / 2}"/></inertial>
    <visual><origin xyz="0 0 {L / 2}"/><geometry><cylinder radius="{rs}" length="{L}"/></geometry></visual>
    <visual><origin xyz="0 0 {L}"/><geometry><sphere radius="{r}"/></geometry></visual>
    <collision><origin xyz="0 0 {L}"/><geometry><sphere radius="{r}"/></geometry></collision>
  </link>
  <joint name="tool_joint" type="fixed">
    <parent link="lbr_iiwa_link_7"/><child link="tool"/><origin xyz="0 0 0.045" rpy="0 0 0"/>
  </joint>
</robot>"""
    return text.replace("</robot>", link)


@_jit
def _sym_sqrt(A: np.ndarray) -> np.ndarray:
    """Square root of a symmetric positive semi-definite matrix."""
    w, U = np.linalg.eigh(A)
    return (U * np.sqrt(np.maximum(w, 0.0))) @ U.T


@_jit
def _frame_gain(Rd: np.ndarray, k: np.ndarray) -> np.ndarray:
    """``blkdiag(Rd diag(k[:3]) Rd^T, Rd diag(k[3:]) Rd^T)``, shape (6, 6)."""
    G = np.zeros((6, 6))
    G[:3, :3] = (Rd * k[:3]) @ Rd.T
    G[3:, 3:] = (Rd * k[3:]) @ Rd.T
    return G


@_jit
def _update_peaks(q, qd, tau, lower, upper, speed, torque, peak) -> bool:
    """Fold one step into ``peak`` = (max |qd|/speed, max |tau|/torque, min distance to the
    position limits); True when every joint is within its limits."""
    ok = True
    for j in range(q.shape[0]):
        rs = abs(qd[j]) / speed[j]
        rt = abs(tau[j]) / torque[j]
        m = min(q[j] - lower[j], upper[j] - q[j])
        peak[0] = max(peak[0], rs)
        peak[1] = max(peak[1], rt)
        peak[2] = min(peak[2], m)
        if rs > 1.0 or rt > 1.0 or m < 0.0:
            ok = False
    return ok


@_jit
def impedance_torque(J, J_prev, M, n, q, qd, x, R, xd, Rd, vd, ad, K, k0, q0, dt, feedforward):
    """Joint torques of the Cartesian impedance law (module docstring), one control step.

    Parameters
    ----------
    J, J_prev : array, shape (6, 7)
        TCP Jacobian (linear; angular) now and one step earlier (for ``Jdot qdot``).
    M : array, shape (7, 7)
        Joint-space inertia.
    n : array, shape (7,)
        Gravity and Coriolis torques (inverse dynamics at zero acceleration).
    q, qd : array, shape (7,)
    x : array, shape (3,), R : array, shape (3, 3)
        TCP pose (base frame).
    xd, Rd : array, shape (3,), (3, 3)
        Reference TCP pose.
    vd, ad : array, shape (6,)
        Reference twist and its derivative (world frame).
    K : array, shape (6,)
        Stiffness in the reference's tool frame.
    k0 : float
        Nullspace posture stiffness (damping ``2 sqrt(k0)``).
    q0 : array, shape (7,)
        Posture.
    dt : float
    feedforward : bool

    Returns
    -------
    tau : array, shape (7,)
        Unclipped joint torques.
    F : array, shape (6,)
        Task-space wrench (N, Nm; world frame).
    """
    e = np.empty(6)
    e[:3] = xd - x
    e[3:] = matrix_to_rotvec(Rd @ R.T)
    v = J @ qd
    Minv_Jt = np.linalg.solve(M, np.ascontiguousarray(J.T))
    Lam = np.linalg.inv(J @ Minv_Jt)
    Lam = 0.5 * (Lam + Lam.T)
    Ks = _frame_gain(Rd, np.sqrt(K))
    Ls = _sym_sqrt(Lam)
    D = Ls @ Ks + Ks @ Ls
    F = _frame_gain(Rd, K) @ e + D @ (vd - v)
    if feedforward:
        F += Lam @ (ad - (J - J_prev) @ qd / dt)
    Jbar = Minv_Jt @ Lam
    N_T = np.eye(7) - J.T @ Jbar.T
    tau0 = k0 * (q0 - q) - 2.0 * math.sqrt(k0) * qd
    return J.T @ F + n + N_T @ tau0, F


class _Arm:
    """One pybullet client holding the arm (and optionally the part): the shared plumbing."""

    def __init__(self, tool: Tool, dt: float):
        import pybullet as pb

        self.pb = pb
        self.cid = pb.connect(pb.DIRECT)
        with tempfile.TemporaryDirectory() as d:
            path = Path(d) / "iiwa14_tool.urdf"
            path.write_text(_urdf_with_tool(tool))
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

    def close(self) -> None:
        try:
            self.pb.disconnect(self.cid)
        except Exception:  # already gone
            pass


class Iiwa14Robot(RobotBackend):
    """KUKA LBR iiwa 14 R820 in pybullet under torque-level Cartesian impedance (module docstring).

    Parameters
    ----------
    mesh : Mesh, optional
        The workpiece (a static concave trimesh collider); None: free space, no contact.
    part_pose : Pose, optional
        The mesh frame in the robot's base frame (default :func:`default_part_pose`).
    stiffness : sequence of 6 floats
        ``K`` diagonal in the commanded tool frame (N/m x3, Nm/rad x3), the paper's by default.
    contact_force : float
        Target normal force (N): the set-point is pressed ``contact_force / K_z`` into the
        surface (``press_depth`` overrides).
    press_depth : float, optional
        Metres along the tool z axis.
    press_ramp : float
        Seconds over which the depth ramps in from 0 after the first command (smoothstep).
    tool : Tool
    friction : float
        Coulomb friction of tool and part.
    dt : float
        Simulation step (s).
    feedforward : bool
        Task-space acceleration feed-forward ``Lambda (a_d - Jdot qdot)``.
    feedforward_cutoff : float
        First-order low-pass on ``a_d`` (Hz): a path on a triangle mesh turns at every edge it
        crosses, so the raw second difference has a spike per edge.
    nullspace_stiffness : float
        ``k_0`` (Nm/rad); damping ``2 sqrt(k_0)``.
    stop_time : float
        Braking ramp after a limit violation (s).
    limits : JointLimits
    q_home : array, shape (7,), optional
        Start configuration; default one above the part's centre (inverse kinematics).
    keep_history : bool
        Keep per-command samples for :meth:`history` and :meth:`tracking_error`.
    patch_radius, patch_margin, patch_max_faces
        The part's collision patch (:class:`~meshdmp.client.robot.workpiece.PartPatch`).
    defer_start_check : bool
        If the part meets the arm at its home pose: False raises
        :class:`StartPoseCollisionError` here; True records it in :attr:`start_blocked`, reports
        no pose (a bridge then commands nothing) and refuses to step until :meth:`prepare` has
        placed the arm clear of the part at the plan's start.
    """

    def __init__(self, mesh=None, *, part_pose: Pose | None = None, stiffness=PAPER_STIFFNESS,
                 contact_force: float = 10.0, press_depth: float | None = None,
                 press_ramp: float = 0.2, tool: Tool = Tool(), friction: float = 0.3,
                 dt: float = 0.001, feedforward: bool = True, feedforward_cutoff: float = 20.0, nullspace_stiffness: float = 10.0,
                 stop_time: float = 0.2, limits: JointLimits = IIWA14_LIMITS,
                 q_home=None, keep_history: bool = True, patch_radius: float = 0.1,
                 patch_margin: float = 0.05, patch_max_faces: int = 60_000,
                 defer_start_check: bool = False):
        pb = _import_pybullet()
        K = np.asarray(stiffness, dtype=np.float64)
        if K.shape != (6,) or not (K > 0).all():
            raise ValueError(f"stiffness must be 6 positive numbers, got {stiffness!r}")
        if not (dt > 0 and press_ramp >= 0 and stop_time > 0 and contact_force >= 0):
            raise ValueError("dt and stop_time must be positive, press_ramp and contact_force >= 0")
        self.K, self.dt, self.tool, self.limits = K, float(dt), tool, limits
        self.press_depth = float(contact_force / K[2] if press_depth is None else press_depth)
        self.contact_force = float(K[2] * self.press_depth)
        self.press_ramp, self.feedforward, self.stop_time = float(press_ramp), feedforward, stop_time
        self.k0 = float(nullspace_stiffness)
        self.mesh = mesh
        if part_pose is None:
            part_pose = default_part_pose(mesh) if mesh is not None else Pose.of([0.6, 0.0, 0.3])
        self.part_pose = part_pose
        self._Rp = quat_to_matrix_many(part_pose.orientation)
        self._pp = np.asarray(part_pose.position, dtype=np.float64)
        self._arm = _Arm(tool, self.dt)
        self._pb, self._cid, self._body = pb, self._arm.cid, self._arm.body
        self._tool_link = self._arm.tool_link
        pb.setPhysicsEngineParameter(contactBreakingThreshold=0.001, physicsClientId=self._cid)
        self._patch: PartPatch | None = None
        if mesh is not None:  # the faces near the followed set-points (.workpiece)
            self._patch = PartPatch(pb, self._cid, mesh, self._pp, part_pose.orientation,
                                    friction=friction, radius=patch_radius, margin=patch_margin,
                                    max_faces=patch_max_faces)
        pb.changeDynamics(self._body, self._tool_link, lateralFriction=friction,
                          physicsClientId=self._cid)
        # velocity motors off: torque control from now on
        pb.setJointMotorControlArray(self._body, self._arm.joints, pb.VELOCITY_CONTROL,
                                     forces=[0.0] * N_JOINTS, physicsClientId=self._cid)
        self._kin: _Arm | None = None  # kinematic copy for inverse kinematics (lazy)
        self._resting_on_part = False  # the tool's tip on the plan's first set-point
        self._prepared = False         # start_at / prepare placed the arm for a plan
        self._followed = False         # ... and it has been commanded since
        if q_home is None:
            q_home = self._home()
        self.q_home = np.asarray(q_home, dtype=np.float64)
        self._arm.set_q(self.q_home)
        #: why the arm must not move from where it rests (the part meets it), or None
        self.start_blocked: str | None = None
        try:
            self.check_start()  # before the first physics step
        except StartPoseCollisionError as exc:
            if not defer_start_check:
                raise
            self.start_blocked = str(exc)
        self.q0 = self.q_home.copy()
        self._q, self._qd = self.q_home.copy(), np.zeros(N_JOINTS)
        self._n_cmd = 0
        self._ff_alpha = self.dt / (self.dt + 1.0 / (2 * math.pi * feedforward_cutoff))
        self._lock = threading.Lock()
        self._t = 0.0
        self._t_first: float | None = None
        self._cmd: Pose | None = None
        self._xd: np.ndarray | None = None   # reference TCP (base frame), rotation, velocities
        self._xd_full: np.ndarray | None = None  # the same fully pressed (before the ramp)
        self._Rd: np.ndarray | None = None
        self._vd = np.zeros(6)
        self._ad = np.zeros(6)
        self._J_prev: np.ndarray | None = None
        self._tau = np.zeros(N_JOINTS)
        self._wrench = np.zeros(6)
        self._force = 0.0
        self._fault: str | None = None
        self._stop_left = 0.0
        self._stop_v = np.zeros(6)
        self.violations: list[JointLimitViolation] = []
        self.keep_history = keep_history
        self._hist: list[tuple] = []
        self._peak = np.zeros(3)  # max |qdot|/limit, max |tau|/limit, min position margin (rad)
        self._peak[2] = np.inf
        self._steps = 0
        self._wall = 0.0
        self._cpu = 0.0
        self._x, self._R = self._arm.tcp()
        self._v = np.zeros(6)
        # compile / load the kernel now, not in the first 1 kHz tick (numba caches it on disk)
        J = np.hstack([np.eye(6), np.zeros((6, 1))])
        impedance_torque(J, J, np.eye(N_JOINTS), np.zeros(N_JOINTS), self.q0, np.zeros(N_JOINTS),
                         self._x, self._R, self._x, self._R, np.zeros(6), np.zeros(6), self.K,
                         self.k0, self.q0, self.dt, self.feedforward)
        lim = self.limits
        _update_peaks(self.q0, np.zeros(N_JOINTS), np.zeros(N_JOINTS), lim.lower, lim.upper,
                      lim.speed, lim.torque, np.array([0.0, 0.0, np.inf]))
        if self._patch is not None:
            self._patch.crop_around(self._to_part(self._x, self._R)[0])

    # -- frames ---------------------------------------------------------------------------
    def _to_base(self, p: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self._pp + self._Rp @ p, self._Rp @ R

    def _to_part(self, p: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self._Rp.T @ (p - self._pp), self._Rp.T @ R

    def pose_to_base(self, pose: Pose) -> Pose:
        """A mesh-frame pose in the robot's base frame."""
        p, R = self._to_base(np.asarray(pose.position, float), quat_to_matrix_many(pose.orientation))
        return Pose(p, quat_from_matrix_many(R))

    # -- set-up ---------------------------------------------------------------------------
    def _kinematics(self) -> _Arm:
        if self._kin is None:
            self._kin = _Arm(self.tool, self.dt)
        return self._kin

    #: where the arm parks before it knows the plan, near this point of its base frame (m)
    PARK_NEAR = np.array([0.6, 0.0, 0.3])
    #: the arm waits this far off the surface, back along the tool axis (m)
    STANDOFF = 0.05
    #: shoulder (A2's axis) in the base frame, and the farthest a TCP gets from it (m):
    #: 0.42 + 0.40 + 0.126 (A6 to the flange) plus the tool
    SHOULDER = np.array([0.0, 0.0, 0.36])
    ARM_REACH = 0.42 + 0.40 + 0.126

    def _home(self) -> np.ndarray:
        """Where the arm waits before it knows the plan: ``STANDOFF`` off the part's surface near
        ``PARK_NEAR``, tool z into the surface (on the side facing the arm), x along the part's x.

        It never assumes the part's frame origin lies on the part (CAD exports keep the car's
        coordinates): it uses the part's faces.  :meth:`prepare` moves it above the plan's
        first set-point before anything moves.
        """
        seed = np.array([0.0, 0.6, 0.0, -1.4, 0.0, 1.1, 0.0])
        if self.mesh is None:
            target = self._pp + self._Rp @ np.array([0.0, 0.0, self.STANDOFF])
            seed[0] = math.atan2(target[1], target[0])
            q, err, ang = self._solve(target, self._Rp @ np.diag([1.0, -1.0, -1.0]), seed)
            if err > 1e-3 or ang > math.radians(1.0):
                raise UnreachableError(f"the frame at {np.round(self._pp, 3).tolist()} is out of "
                                       "the arm's reach: choose another part_pose")
            return q
        C = np.asarray(self.mesh.face_centroids) @ self._Rp.T + self._pp
        N = np.asarray(self.mesh.face_normals) @ self._Rp.T
        d_sh = np.linalg.norm(C - self.SHOULDER, axis=1)
        reach = self.ARM_REACH + self.tool.tcp
        inside = np.flatnonzero(d_sh < reach - self.STANDOFF)
        if len(inside) == 0:
            raise UnreachableError(
                f"the part is out of the arm's reach: its nearest face is "
                f"{d_sh.min():.3f} m from the shoulder (reach {reach:.3f} m); the part's frame is "
                f"at {np.round(self._pp, 3).tolist()} m in the base frame: choose another "
                "part_pose (or the cell's [parts] pose)")
        order = inside[np.argsort(np.linalg.norm(C[inside] - self.PARK_NEAR, axis=1))]
        best = None
        for k in sorted({0, len(order) // 64, len(order) // 16, len(order) // 4}):
            i = order[k]
            n = N[i] if N[i] @ (self.SHOULDER - C[i]) >= 0 else -N[i]
            target = C[i] + self.STANDOFF * n
            z = -n
            x = self._Rp[:, 0] - (self._Rp[:, 0] @ z) * z
            if np.linalg.norm(x) < 1e-6:
                x = self._Rp[:, 1] - (self._Rp[:, 1] @ z) * z
            x /= np.linalg.norm(x)
            seed[0] = math.atan2(target[1], target[0])
            q, err, ang = self._solve(target, np.column_stack([x, np.cross(z, x), z]), seed)
            if err <= 1e-3 and ang <= math.radians(1.0):
                return q
            best = (err, i) if best is None or err < best[0] else best
        assert best is not None
        raise UnreachableError(
            f"the arm cannot wait above the part: {self.STANDOFF * 1e3:.0f} mm off its surface "
            f"near {np.round(C[best[1]], 3).tolist()} m (base frame) inverse kinematics missed "
            f"by {best[0] * 1e3:.1f} mm: choose another part_pose")

    def start_collisions(self, clearance: float = 0.0) -> list[tuple[str, float, np.ndarray]]:
        """The arm's links that meet the whole part in the arm's current pose (before it moves).

        Returns ``(link name, signed distance (m, negative: penetration), point on the part in
        the base frame)``, deepest first; empty when the arm is clear.  The tool's tip is left
        out while it rests on the plan's first set-point (:meth:`start_at`: touching is meant).
        """
        if self.mesh is None:
            return []
        kin = self._kinematics()
        js = self._pb.getJointStates(self._body, self._arm.joints, physicsClientId=self._cid)
        kin.set_q([s[0] for s in js])
        links = list(range(-1, self._tool_link + (0 if self._resting_on_part else 1)))
        hits = arm_part_intersections(kin.pb, kin.cid, kin.body, links, self.mesh, self._pp,
                                      self.part_pose.orientation, clearance=clearance)
        return [(self.link_name(j), d, pt) for j, d, pt in hits]

    def link_name(self, j: int) -> str:
        """The URDF name of link ``j`` (-1: the base)."""
        if j < 0:
            return "lbr_iiwa_link_0"
        return self._pb.getJointInfo(self._body, j, physicsClientId=self._cid)[12].decode()

    def check_start(self) -> None:
        """Raise :class:`StartPoseCollisionError` if the part meets the arm where it rests now."""
        hits = self.start_collisions()
        if hits:
            name, d, pt = hits[0]
            q = self._pb.getJointStates(self._body, self._arm.joints, physicsClientId=self._cid)
            raise StartPoseCollisionError(
                f"the part intersects the arm in its start pose: {name} "
                + (f"penetrates it by {-d * 1e3:.1f} mm" if d < 0 else "touches it")
                + f" near {np.round(pt, 3).tolist()} m (base frame)"
                + (f"; also {', '.join(h[0] for h in hits[1:])}" if len(hits) > 1 else "")
                + f"; joints {np.round(np.degrees([s[0] for s in q]), 1).tolist()} deg. The "
                "first physics step would explode: move the part (part_pose, or the cell's "
                "[parts] pose) or the plan's start")

    def prepare(self, positions, orientations) -> Pose:
        """Before the arm moves: wait above the plan's start, check it there and along the plan.

        Called by the bridge with the set-points it has buffered (mesh frame) before its
        approach.  Until the arm has followed a set-point of a plan, the simulated arm is put
        at rest ``STANDOFF`` back along the tool axis from the first set-point (the home pose
        above the part's geometry where the plan starts, not above its frame origin); then the
        arm's pose is checked against the whole part (:meth:`check_start`), the set-points
        against the arm's reach (:meth:`check_reach`, every 10th), and the collision patch is
        cut around them.  Returns the pose the arm holds (mesh frame).

        Raises
        ------
        UnreachableError, StartPoseCollisionError
            Nothing has moved.
        """
        P = np.asarray(positions, float).reshape(-1, 3)
        Q = np.asarray(orientations, float).reshape(-1, 4)
        if len(P) == 0:
            raise ValueError("prepare needs at least one set-point")
        if not self._followed:
            x0, R0 = self._to_base(P[0], quat_to_matrix_many(Q[0]))
            target = x0 - self.STANDOFF * R0[:, 2]
            q, err, ang = self._solve(target, R0, self.q_home)
            if err > 1e-3 or ang > math.radians(1.0):
                raise UnreachableError(
                    f"plan sample 0 at {np.round(P[0], 4).tolist()} (mesh frame): the arm cannot "
                    f"wait {self.STANDOFF * 1e3:.0f} mm above it (inverse kinematics missed by "
                    f"{err * 1e3:.1f} mm, {math.degrees(ang):.1f} deg inside the joint limits)")
            self._rest_at(q, on_part=False)
            self.q_home = q.copy()
        self.check_start()
        self.start_blocked = None
        self.check_reach(P, Q, every=10)
        if self._patch is not None:
            self._patch.crop_around(P)
        pose = self.state().pose
        assert pose is not None  # the arm's TCP is always known
        return pose

    def _holds_rest(self, p: np.ndarray, q: np.ndarray) -> bool:
        """``(p, q)`` (mesh frame) is the TCP pose the arm rests at now."""
        x, R = self._to_part(self._x, self._R)
        return bool(np.abs(p - x).max() < 1e-9
                    and abs(abs(float(q @ quat_from_matrix_many(R))) - 1.0) < 1e-12)

    def _rest_at(self, q: np.ndarray, on_part: bool) -> None:
        """Put the arm at rest at ``q``; the reference restarts at the next command."""
        with self._lock:
            self._arm.set_q(q)
            self.q0 = q.copy()
            self._q, self._qd = q.copy(), np.zeros(N_JOINTS)
            self._x, self._R = self._arm.tcp()
            self._xd = self._xd_full = self._Rd = self._J_prev = None
            self._vd, self._ad = np.zeros(6), np.zeros(6)
            self._n_cmd = 0
            self._t_first = None
            self._resting_on_part = on_part
            self._prepared, self._followed = True, False

    def _solve(self, x: np.ndarray, R: np.ndarray, seed: np.ndarray) -> tuple[np.ndarray, float, float]:
        """:meth:`_ik` from ``seed``, then (if it missed) from ``seed`` and the home posture
        with A1 turned towards the target: the first solution within 1 mm / 1 deg, or the best."""
        best = self._ik(x, R, seed)
        if best[1] <= 1e-3 and best[2] <= math.radians(1.0):
            return best
        a1 = math.atan2(x[1], x[0])
        for s0 in (seed, self.q_home if hasattr(self, "q_home") else seed):
            s1 = np.array(s0, float)
            s1[0] = a1
            sol = self._ik(x, R, s1)
            if sol[1] + sol[2] < best[1] + best[2]:
                best = sol
            if best[1] <= 1e-3 and best[2] <= math.radians(1.0):
                break
        return best

    def _ik(self, x: np.ndarray, R: np.ndarray, seed: np.ndarray, iterations: int = 200
            ) -> tuple[np.ndarray, float, float]:
        """Damped least-squares inverse kinematics of the TCP on the kinematic copy.

        Returns the solution (7,), its position error (m) and angle error (rad); the solution
        stays within the position limits (clipped every iteration).
        """
        kin = self._kinematics()
        pb, lim = kin.pb, self.limits
        q = np.clip(np.asarray(seed, float), lim.lower, lim.upper)
        zeros = [0.0] * N_JOINTS
        err = ang = np.inf
        for _ in range(iterations):
            kin.set_q(q)
            p, Rc = kin.tcp()
            e = np.concatenate([x - p, matrix_to_rotvec(R @ Rc.T)])
            err, ang = float(np.linalg.norm(e[:3])), float(np.linalg.norm(e[3:]))
            if err < 1e-5 and ang < 1e-4:
                break
            lin, rot = pb.calculateJacobian(kin.body, kin.tool_link, kin.jacobian_point, q.tolist(),
                                            zeros, zeros, physicsClientId=kin.cid)
            J = np.vstack([np.asarray(lin), np.asarray(rot)])
            # small nullspace pull towards the middle of the joint ranges
            dq = J.T @ np.linalg.solve(J @ J.T + 1e-4 * np.eye(6), e)
            mid = 0.5 * (lim.lower + lim.upper)
            Jp = np.linalg.pinv(J)
            dq += 0.05 * (np.eye(N_JOINTS) - Jp @ J) @ (mid - q)
            q = np.clip(q + dq, lim.lower + 1e-3, lim.upper - 1e-3)
        return q, err, ang

    def start_at(self, pose: Pose) -> np.ndarray:
        """Put the arm at rest with its TCP at ``pose`` (mesh frame; before the first command).

        Uses inverse kinematics seeded from the home configuration; the posture term then
        pulls towards this configuration.  Returns the joint angles (7,).
        """
        x, R = self._to_base(np.asarray(pose.position, float), quat_to_matrix_many(pose.orientation))
        q, err, ang = self._solve(x, R, self.q_home)
        if err > 1e-3 or ang > math.radians(1.0):
            raise UnreachableError(f"start pose {np.round(pose.position, 4).tolist()} unreachable "
                                   f"(inverse kinematics missed by {err * 1e3:.1f} mm, "
                                   f"{math.degrees(ang):.1f} deg)")
        self._rest_at(q, on_part=True)
        self.check_start()
        self.start_blocked = None
        return q

    def tool_orientation_at(self, normal) -> np.ndarray:
        """The tool orientation (mesh frame, quaternion (4,)) with its z axis into a surface of
        outward ``normal`` and its x axis the current tool x axis carried onto that tangent plane:
        the ``initial`` for :class:`~meshdmp.orientation.OrientationFilter` that starts a plan
        where the arm is, without a turn (a first-order filter started off the surface normal
        turns the tool at angle * 2 pi f_c at once)."""
        n = np.asarray(normal, float)
        z = -n / np.linalg.norm(n)
        with self._lock:
            x = self._Rp.T @ self._R[:, 0]
        x = x - (x @ z) * z
        if np.linalg.norm(x) < 1e-6:
            x = np.eye(3)[int(np.argmin(np.abs(z)))] - z * z[int(np.argmin(np.abs(z)))]
        x /= np.linalg.norm(x)
        return quat_from_matrix_many(np.column_stack([x, np.cross(z, x), z]))

    def check_reach(self, positions, orientations, every: int = 10) -> np.ndarray:
        """Inverse kinematics along a plan (mesh frame); raise on the first unreachable sample.

        Parameters
        ----------
        positions : array, shape (n, 3)
        orientations : array, shape (n, 4)
            Quaternions ``(x, y, z, w)``, tool z into the surface.
        every : int
            Check every ``every``-th sample (and the last).

        Returns
        -------
        q : array, shape (m, 7)
            The joint solutions at the checked samples.

        Raises
        ------
        UnreachableError
            Naming the first sample (index and position) out of reach within 1 mm / 1 deg
            inside the joint limits.
        """
        P = np.asarray(positions, float)
        Q = np.asarray(orientations, float)
        if P.ndim != 2 or P.shape[1] != 3 or Q.shape != (len(P), 4):
            raise ValueError(f"positions (n, 3) and orientations (n, 4) expected, got "
                             f"{P.shape} and {Q.shape}")
        idx = list(range(0, len(P), max(1, int(every))))
        if idx and idx[-1] != len(P) - 1:
            idx.append(len(P) - 1)
        seed = self.q0
        out = []
        for i in idx:
            x, R = self._to_base(P[i], quat_to_matrix_many(Q[i]))
            q, err, ang = self._solve(x, R, seed)
            if err > 1e-3 or ang > math.radians(1.0):
                raise UnreachableError(
                    f"plan sample {i} at {np.round(P[i], 4).tolist()} (mesh frame) is out of "
                    f"the iiwa14's reach: inverse kinematics missed by {err * 1e3:.1f} mm, "
                    f"{math.degrees(ang):.1f} deg inside the joint limits; move the part "
                    "(part_pose) or the path")
            out.append(q)
            seed = q
        return np.array(out)

    # -- the 1 kHz interface --------------------------------------------------------------
    def command(self, t: float, pose: Pose) -> None:
        """Simulate up to ``t`` under the previous command, then take ``pose`` (mesh frame).

        Raises
        ------
        ValueError
            ``t`` earlier than the previous command, or a non-finite pose.
        """
        p, q = pose_arrays(pose)
        w0, c0 = time.perf_counter(), time.thread_time()
        with self._lock:
            if self._t_first is None:
                self._t_first = self._t = float(t)
            if t < self._t - 1e-12:
                raise ValueError(f"command time went backwards: {t} < {self._t}")
            if self.start_blocked is not None:
                raise StartPoseCollisionError(self.start_blocked)
            if not self._prepared and self._xd is None and self._holds_rest(p, q):
                # at rest where it was built, told to stay there (a bridge waiting for its
                # stream): nothing to simulate until a plan places the arm or moves it
                self._t = float(t)
                self._cmd = Pose(p, q)
                self._wall += time.perf_counter() - w0
                return
            if self._prepared:
                self._followed = True
            patch = self._patch
            if patch is not None:  # keep the faces near the command in the collision body
                patch.note(float(t), p)
                if patch.needs_crop(p):
                    patch.crop_around(p)
            if self._xd is not None and t > self._t:
                n = max(1, int(math.ceil((t - self._t) / self.dt - 1e-9)))
                for _ in range(n):
                    self._step()
            self._t = float(t)
            self._take(p, q)
            if self.keep_history:  # base frame here, mesh frame in history()
                self._hist.append((self._t, p, q, self._x, self._R, self._force,
                                   self._q, self._qd, self._tau))
        self._wall += time.perf_counter() - w0
        self._cpu += time.thread_time() - c0

    def _take(self, p: np.ndarray, q: np.ndarray) -> None:
        """The new command as the TCP reference (base frame), with finite-difference v_d, a_d."""
        self._cmd = Pose(p, q)
        if self._fault is not None:
            return  # stopping or stopped: commands are ignored
        R_cmd = self._arm.matrix(q)
        # v_d, a_d from the fully pressed target; the press depth ramps in (smoothstep) as an
        # offset outside them, so the ramp adds no damping or feed-forward force against the part
        x, R = self._to_base(p + self.press_depth * R_cmd[:, 2], R_cmd)
        if self._xd_full is not None and self._Rd is not None:  # set together, below
            h = self.dt
            v = np.concatenate([(x - self._xd_full) / h, matrix_to_rotvec(R @ self._Rd.T) / h])
            if self._n_cmd > 1:  # low-passed: the path turns at every mesh edge
                self._ad += self._ff_alpha * ((v - self._vd) / h - self._ad)
            self._vd = v
        self._xd_full = x
        t_first = self._t if self._t_first is None else self._t_first  # set by command()
        s = 1.0 if self.press_ramp <= 0 else min(1.0, (self._t - t_first) / self.press_ramp)
        lag = (1.0 - s * s * (3.0 - 2.0 * s)) * self.press_depth
        self._xd, self._Rd = x - lag * (self._Rp @ R_cmd[:, 2]), R
        self._n_cmd += 1

    def _step(self) -> None:
        pb, cid, body = self._pb, self._cid, self._body
        js = pb.getJointStates(body, self._arm.joints, physicsClientId=cid)
        q = np.array([s[0] for s in js])
        qd = np.array([s[1] for s in js])
        ql, qdl = q.tolist(), qd.tolist()
        zeros = [0.0] * N_JOINTS
        ls = pb.getLinkState(body, self._tool_link, computeForwardKinematics=1,
                             physicsClientId=cid)
        R = self._arm.matrix(ls[1])
        x = np.asarray(ls[0]) + R @ self._arm.tcp_in_com
        lin, rot = pb.calculateJacobian(body, self._tool_link, self._arm.jacobian_point, ql, qdl,
                                        zeros, physicsClientId=cid)
        J = np.array(lin + rot)
        M = np.array(pb.calculateMassMatrix(body, ql, physicsClientId=cid))
        n = np.array(pb.calculateInverseDynamics(body, ql, qdl, zeros, physicsClientId=cid))
        v = J @ qd
        # reference: the command, or the braking ramp after a fault
        if self._fault is not None:
            if self._stop_left > 0:
                a = max(0.0, self._stop_left - self.dt) / self.stop_time
                vd = self._stop_v * a
                assert self._xd is not None and self._Rd is not None  # a fault needs a command
                self._xd = self._xd + vd[:3] * self.dt
                self._Rd = self._arm.matrix(quat_from_rotvec(vd[3:] * self.dt)) @ self._Rd
                self._stop_left -= self.dt
            else:
                vd = np.zeros(6)
            ad = np.zeros(6)
        else:
            vd, ad = self._vd, self._ad
        Jp = self._J_prev if self._J_prev is not None else J
        tau, F = impedance_torque(J, Jp, M, n, q, qd, x, R, self._xd, self._Rd, vd, ad, self.K,
                                  self.k0, self.q0, self.dt, self.feedforward)
        self._J_prev = J
        self._check_limits(q, qd, tau)
        lim = self.limits.torque
        tau = np.minimum(np.maximum(tau, -lim), lim)
        pb.setJointMotorControlArray(body, self._arm.joints, pb.TORQUE_CONTROL,
                                     forces=tau.tolist(), physicsClientId=cid)
        pb.stepSimulation(physicsClientId=cid)
        self._steps += 1
        force = 0.0
        part = self._patch.body if self._patch is not None else None
        if part is not None:
            for c in pb.getContactPoints(body, part, physicsClientId=cid):
                force += c[9]
        self._force = force
        self._q, self._qd, self._tau = q, qd, tau
        self._x, self._R, self._v = x, R, v
        self._wrench = F

    def _check_limits(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> None:
        lim = self.limits
        if _update_peaks(q, qd, tau, lim.lower, lim.upper, lim.speed, lim.torque, self._peak):
            return
        rs = np.abs(qd) / lim.speed
        rt = np.abs(tau) / lim.torque
        margin = np.minimum(q - lim.lower, lim.upper - q)
        t = self._t + self.dt
        found = []
        for j in np.flatnonzero(rs > 1.0):
            found.append(JointLimitViolation(t, int(j) + 1, "speed", float(qd[j]),
                                        float(math.copysign(lim.speed[j], qd[j]))))
        for j in np.flatnonzero(rt > 1.0):
            found.append(JointLimitViolation(t, int(j) + 1, "torque", float(tau[j]),
                                        float(math.copysign(lim.torque[j], tau[j]))))
        for j in np.flatnonzero(margin < 0.0):
            b = lim.lower[j] if q[j] < lim.lower[j] else lim.upper[j]
            found.append(JointLimitViolation(t, int(j) + 1, "position", float(q[j]), float(b)))
        self.violations.extend(found)
        if self._fault is None:
            self._fault = f"joint limit: {found[0]}"
            self._stop_left = self.stop_time
            self._stop_v = self._vd.copy()

    # -- reporting ------------------------------------------------------------------------
    def fault(self) -> str | None:
        """Why the robot stopped itself (the first limit violation), or None."""
        return self._fault

    def state(self) -> RobotState:
        """Followed TCP pose (mesh frame), last command, TCP velocity and commanded wrench."""
        with self._lock:
            if self.start_blocked is not None:  # not where it may move from: no pose
                return RobotState(self._t, None, self._cmd)
            p, R = self._to_part(self._x, self._R)
            Rp = self._Rp.T
            vel = np.concatenate([Rp @ self._v[:3], Rp @ self._v[3:]])
            wr = np.concatenate([Rp @ self._wrench[:3], Rp @ self._wrench[3:]])
            return RobotState(self._t, Pose(p, quat_from_matrix_many(R)), self._cmd, vel, wr)

    def joint_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Joint positions (rad), speeds (rad/s) and commanded torques (Nm), shape (7,) each."""
        with self._lock:
            js = self._pb.getJointStates(self._body, self._arm.joints, physicsClientId=self._cid)
            return np.array([s[0] for s in js]), np.array([s[1] for s in js]), self._tau.copy()

    def link_poses(self) -> list[tuple[str, np.ndarray, np.ndarray]]:
        """``(name, position (3,), quaternion (4,))`` of the base, links 1-7 and the tool, in the
        robot's base frame (for recordings)."""
        pb, out = self._pb, [("iiwa_link_0", np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]))]
        with self._lock:
            for j in range(self._tool_link + 1):
                ls = pb.getLinkState(self._body, j, computeForwardKinematics=1,
                                     physicsClientId=self._cid)
                name = f"iiwa_link_{j + 1}" if j < N_JOINTS else "iiwa_tool"
                out.append((name, np.asarray(ls[4]), np.asarray(ls[5])))
        return out

    def base_pose(self) -> Pose:
        """The robot's base in the mesh frame (the inverse of ``part_pose``)."""
        return Pose(-self._Rp.T @ self._pp, quat_from_matrix_many(self._Rp.T))

    #: joint names in recordings (KUKA's axis names)
    JOINT_NAMES = tuple(f"A{i}" for i in range(1, N_JOINTS + 1))

    def arm_points(self) -> np.ndarray:
        """Joint origins of the arm in its base frame, then the flange and the TCP, shape (10, 3)."""
        P = [p for _, p, _ in self.link_poses()[:N_JOINTS + 1]]
        with self._lock:
            R = self._R
            x = self._x
        P.append(x - R[:, 2] * self.tool.tcp)
        P.append(x)
        return np.array(P)

    def record(self, recorder, t: float, every: float = 0.02) -> None:
        """Joint states, link frames and the arm's scene, at most every ``every`` s of
        simulated time (the bridge calls this on each recorded tick)."""
        if self._t - getattr(self, "_rec_last", -np.inf) < every - 1e-9:
            return
        self._rec_last = self._t
        q, qd, tau = self.joint_state()
        recorder.record_joint_state(t, self.JOINT_NAMES, q, qd, tau)
        b = self.base_pose()
        frames = [("world", "iiwa_base", b.position, b.orientation)]
        frames += [("iiwa_base", name, p, qq) for name, p, qq in self.link_poses()[1:]]
        recorder.record_frames(t, frames)
        recorder.record_arm(t, self.arm_points() @ quat_to_matrix_many(b.orientation).T
                            + b.position, frame_id="world")

    def history(self) -> dict[str, np.ndarray]:
        """Samples kept at each command (mesh frame).

        Returns
        -------
        dict
            ``t`` (n,), ``commanded_position`` (n, 3), ``commanded_orientation`` (n, 4),
            ``followed_position`` (n, 3) (the TCP), ``followed_orientation`` (n, 4),
            ``force`` (n,) normal contact force (N), ``q``, ``qd``, ``tau`` (n, 7).
        """
        with self._lock:
            h = list(self._hist)
        names = ("t", "commanded_position", "commanded_orientation", "followed_position",
                 "followed_orientation", "force", "q", "qd", "tau")
        if not h:
            shapes = ((0,), (0, 3), (0, 4), (0, 3), (0, 4), (0,), (0, 7), (0, 7), (0, 7))
            return {k: np.empty(s) for k, s in zip(names, shapes)}
        out = {k: np.array(col) for k, col in zip(names, zip(*h))}
        out["followed_position"] = (out["followed_position"] - self._pp) @ self._Rp
        out["followed_orientation"] = quat_from_matrix_many(
            np.einsum("ji,njk->nik", self._Rp, out["followed_orientation"]))
        return out

    def tracking_error(self) -> IiwaTracking | None:
        """Tangential / orientation error, contact force and limit margins over the history."""
        h = self.history()
        if len(h["t"]) < 2:
            return None
        cp, fp = h["commanded_position"], h["followed_position"]
        Rz = np.array([quat_to_matrix_many(qq)[:, 2] for qq in h["commanded_orientation"]])
        d = fp - cp
        along = np.einsum("ij,ij->i", d, Rz)
        tang = np.linalg.norm(d - along[:, None] * Rz, axis=1)
        eq = quat_angle_many(h["commanded_orientation"], h["followed_orientation"])
        f = moving_mean(h["force"], max(1, int(round(0.02 / self.dt))))
        target = self.contact_force
        # the contact phase: from the first to the last sample pressing half the target or
        # more; before it the approach (waiting, moving to the start, pressing in), after it
        # the retreat; force figures are over the contact phase only
        pressing = np.flatnonzero(f >= 0.5 * target) if target > 0 else np.arange(len(f))
        a, b = (int(pressing[0]), int(pressing[-1]) + 1) if len(pressing) else (len(f), len(f))
        fc = f[a:b]
        within = np.abs(fc - target) <= 0.3 * target if target > 0 else np.ones(len(fc), bool)
        dt_h = float(np.median(np.diff(h["t"]))) if len(h["t"]) > 1 else self.dt
        lim = self.limits
        pm = self._patch
        return IiwaTracking(
            n=len(tang), position_rms=float(np.sqrt(np.mean(tang ** 2))),
            position_max=float(tang.max()), orientation_rms=float(np.sqrt(np.mean(eq ** 2))),
            orientation_max=float(eq.max()), normal_mean=float(along.mean()),
            force_mean=float(fc.mean()) if len(fc) else 0.0,
            force_std=float(fc.std()) if len(fc) else 0.0, force_target=target,
            force_within=float(within.mean()) if len(fc) else 0.0,
            no_contact=float((h["force"][a:b] <= 0).mean()) if b > a else 1.0,
            contact_seconds=(b - a) * dt_h, approach_seconds=a * dt_h,
            retreat_seconds=(len(f) - b) * dt_h,
            approach_force_max=float(f[:a].max()) if a else 0.0,
            retreat_force_max=float(f[b:].max()) if b < len(f) else 0.0,
            violations=len(self.violations), speed_margin=float(1.0 - self._peak[0]),
            torque_margin=float(1.0 - self._peak[1]),
            position_margin=float(self._peak[2]) if np.isfinite(self._peak[2]) else float(
                np.min(np.minimum(self.q0 - lim.lower, lim.upper - self.q0))),
            patch_faces=pm.n_faces if pm is not None else 0,
            patch_crops=pm.crops if pm is not None else 0,
            patch_seconds=pm.crop_seconds if pm is not None else 0.0,
            sim_seconds=self._steps * self.dt, wall_seconds=self._wall, cpu_seconds=self._cpu)

    def close(self) -> None:
        """Disconnect the pybullet clients."""
        self._arm.close()
        if self._kin is not None:
            self._kin.close()


@dataclass
class PlanRun:
    """What :func:`follow_plan` measured.

    Attributes
    ----------
    tracking : IiwaTracking or None
        None for an empty plan.
    history : dict
        :meth:`Iiwa14Robot.history`.
    arm_t : array, shape (m,)
        Times of the arm snapshots (s).
    arm : array, shape (m, 10, 3)
        :meth:`Iiwa14Robot.arm_points` in the mesh frame (base, joints, flange, TCP).
    completed : bool
        Every sample was followed (no limit violation stopped the arm).
    fault : str or None
    wall_seconds : float
        Wall time of the whole run (physics, control, recording).
    """

    tracking: IiwaTracking | None
    history: dict
    arm_t: np.ndarray
    arm: np.ndarray
    completed: bool
    fault: str | None
    wall_seconds: float


def follow_plan(robot: Iiwa14Robot, t, positions, orientations, *, recorder=None,
                record_every: int = 10, arm_every: float = 0.02,
                check_reach: bool = True) -> PlanRun:
    """Drive ``robot`` through a plan as fast as the computer allows (no bridge, no clock).

    The arm is first put at rest at the plan's first pose (:meth:`Iiwa14Robot.start_at`)
    after the reach check over the plan (:meth:`Iiwa14Robot.check_reach`, every 10th sample),
    then commanded sample by sample.

    Parameters
    ----------
    t : array, shape (n,)
        Sample times (s), uniform at the robot's ``dt``.
    positions : array, shape (n, 3)
    orientations : array, shape (n, 4)
    recorder : Recorder, optional
        Gets ``/setpoints`` and ``/robot/pose`` every ``record_every`` samples and the arm's
        channels (:meth:`Iiwa14Robot.record`) every ``arm_every`` s, on the plan's time line.
    """
    t = np.asarray(t, float)
    P = np.asarray(positions, float)
    Q = np.asarray(orientations, float)
    w0 = time.perf_counter()
    if check_reach:
        robot.check_reach(P, Q, every=10)
    robot.start_at(Pose(P[0], Q[0]))
    b = robot.base_pose()
    Rb = quat_to_matrix_many(b.orientation)
    arm_t, arm = [], []
    next_arm = t[0]
    for i in range(len(t)):
        robot.command(float(t[i]), Pose(P[i], Q[i]))
        if t[i] >= next_arm - 1e-9:
            arm_t.append(t[i])
            arm.append(robot.arm_points() @ Rb.T + b.position)
            next_arm += arm_every
            if recorder is not None:
                robot.record(recorder, float(t[i]), every=arm_every)
        if recorder is not None and i % record_every == 0:
            st = robot.state().pose
            recorder.record_setpoints(float(t[i]), P[i], Q[i])
            if st is not None:
                recorder.record_robot_pose(float(t[i]), st.position, st.orientation)
        if robot.fault() is not None and robot._stop_left <= 0:
            break
    tr = robot.tracking_error()
    return PlanRun(tr, robot.history(), np.array(arm_t), np.array(arm),
                   robot.fault() is None, robot.fault(), time.perf_counter() - w0)


def moving_mean(x: np.ndarray, n: int) -> np.ndarray:
    """Trailing moving mean over ``n`` samples (shorter at the start), shape of ``x``."""
    x = np.asarray(x, float)
    c = np.cumsum(np.concatenate([[0.0], x]))
    k = np.arange(1, len(x) + 1)
    lo = np.maximum(0, k - n)
    return (c[k] - c[lo]) / (k - lo)


def _import_pybullet():
    try:
        import pybullet
    except ImportError as exc:  # pragma: no cover - pybullet is a dependency
        raise MeshDMPError("the iiwa14 backend needs pybullet (pip install pybullet)") from exc
    return pybullet
