"""The paper's robot, simulated: a KUKA LBR iiwa 14 R820 in pybullet under Cartesian impedance.

:class:`Iiwa14Robot` is a :class:`~meshdmp.client.robot.base.RobotBackend`: the bridge calls
``command(t, pose)`` once per 1 kHz tick and the simulation advances to ``t`` in 1 ms steps
(the stepping loop of :mod:`.simulated`).  Every step runs, in Python, the controller a
torque-controlled arm runs on its real-time side (paper §IV-B): the Cartesian impedance law of
:mod:`.impedance` with the paper's stiffness in the commanded tool frame, critical damping from
the task-space inertia and a nullspace posture term towards ``q_0`` (the configuration at the
start of the plan).  ``v_d, a_d`` are finite differences of the commanded TCP pose (the
task-space acceleration feed-forward: DESIGN-NOTES "Robot simulation" measured 2.5 -> 1.6 mm).

The model
---------
* ``pybullet_data/kuka_iiwa/model.urdf`` with the tool link (:mod:`.tool`: a 0.1 m shaft on the
  flange ending in a sphere of radius 10 mm, the only colliding part of the tool; the TCP is
  the sphere's front point on the tool z axis), in one pybullet client (:mod:`.pybullet_arm`);
  the default velocity motors disabled; ``TORQUE_CONTROL`` each step.
* The workpiece (:mod:`.workpiece`) is a static concave triangle-mesh collider
  (``GEOM_FORCE_CONCAVE_TRIMESH``, mass 0) at ``part_pose`` (the mesh frame in the robot's base
  frame; default: the part's centre 0.6 m in front of the robot, its top 0.3 m above the base),
  friction 0.3, ``contactBreakingThreshold`` 1 mm (the default 20 mm gives 150 N spikes).
* The set-point is pressed ``press_depth`` into the surface along the tool z axis
  (``contact_force / K_z``: 10 N / 1200 N/m = 8.3 mm), so the z stiffness presses ~10 N; the
  depth ramps in over the first ``press_ramp`` seconds.

Poses in and out are in the **mesh frame** (what the planner and the bridge use); the backend
converts with ``part_pose``.

Limits, reach, reporting
------------------------
Every step checks the commanded torque (before clipping), the joint speeds and positions
against :data:`~.joint_limits.IIWA14_LIMITS`; the first violation is a *fault*: the reference
stops following the commands and brakes to rest along its last velocity within ``stop_time``
(linear ramp), every violation is recorded (:attr:`Iiwa14Robot.violations`), and
:meth:`~Iiwa14Robot.fault` tells the bridge, which stops the stream.
:meth:`Iiwa14Robot.check_reach` runs inverse kinematics along a plan on a kinematic copy of the
arm (:mod:`.iiwa_ik`) and raises :class:`UnreachableError` naming the first sample out of reach.
:meth:`Iiwa14Robot.tracking_error` (:mod:`.iiwa_tracking`) reports the whole and the tangential
position error, orientation, contact force, limit margins and the simulation's speed;
:func:`~.iiwa_run.follow_plan` runs a plan without a bridge.
"""
from __future__ import annotations

import math
import time

import numpy as np

from meshdmp.errors import UnreachableError
from meshdmp.rotations import matrix_to_rotvec, quat_from_matrix_many, quat_from_rotvec, \
    quat_to_matrix_many

from .base import PAPER_STIFFNESS, Pose, RobotState, rms_and_max
from .impedance import impedance_torque
from .iiwa_ik import STANDOFF, home_configuration, reach_along, solve
from .iiwa_tracking import IiwaTracking, contact_figures, tangential_errors
from .joint_limits import (IIWA14_LIMITS, N_JOINTS, JointLimits, JointLimitViolation,
                           limit_violations, update_peaks)
from .pybullet_arm import PybulletArm, import_pybullet
from .simulated import SimulatedRobot, pose_errors
from .tool import Tool
from .workpiece import (PartPatch, StartPoseCollisionError, arm_part_intersections,
                        default_part_pose, start_pose_error)

__all__ = ["Iiwa14Robot", "StartPoseCollisionError", "UnreachableError", "default_part_pose"]


class Iiwa14Robot(SimulatedRobot):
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
                 dt: float = 0.001, feedforward: bool = True, feedforward_cutoff: float = 20.0,
                 nullspace_stiffness: float = 10.0,
                 stop_time: float = 0.2, limits: JointLimits = IIWA14_LIMITS,
                 q_home=None, keep_history: bool = True, patch_radius: float = 0.1,
                 patch_margin: float = 0.05, patch_max_faces: int = 60_000,
                 defer_start_check: bool = False):
        pb = import_pybullet()
        K = np.asarray(stiffness, dtype=np.float64)
        if K.shape != (6,) or not (K > 0).all():
            raise ValueError(f"stiffness must be 6 positive numbers, got {stiffness!r}")
        if not (dt > 0 and press_ramp >= 0 and stop_time > 0 and contact_force >= 0):
            raise ValueError("dt and stop_time must be positive, press_ramp and contact_force >= 0")
        super().__init__(dt, keep_history)
        self.K, self.tool, self.limits = K, tool, limits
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
        self._arm = PybulletArm(tool, self.dt)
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
        self._kin: PybulletArm | None = None  # kinematic copy for inverse kinematics (lazy)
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
        self._t_first: float | None = None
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
        update_peaks(self.q0, np.zeros(N_JOINTS), np.zeros(N_JOINTS), lim.lower, lim.upper,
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
    def _kinematics(self) -> PybulletArm:
        if self._kin is None:
            self._kin = PybulletArm(self.tool, self.dt)
        return self._kin

    #: the arm waits this far off the surface, back along the tool axis (m)
    STANDOFF = STANDOFF

    def _home(self) -> np.ndarray:
        """Where the arm waits before it knows the plan (:func:`.iiwa_ik.home_configuration`);
        :meth:`prepare` moves it above the plan's first set-point before anything moves."""
        return home_configuration(self._solve, self.mesh, self._Rp, self._pp, self.tool.tcp)

    def start_collisions(self, clearance: float = 0.0) -> list[tuple[str, float, np.ndarray]]:
        """The arm's links that meet the whole part in the arm's current pose (before it moves).

        Returns ``(link name, signed distance (m, negative: penetration), point on the part in
        the base frame)``, deepest first; empty when the arm is clear.  The tool's tip is left
        out while it rests on the plan's first set-point (:meth:`start_at`: touching is meant).
        """
        if self.mesh is None:
            return []
        kin = self._kinematics()
        kin.set_q(self._arm.joint_states()[0])
        links = list(range(-1, self._tool_link + (0 if self._resting_on_part else 1)))
        hits = arm_part_intersections(kin.pb, kin.cid, kin.body, links, self.mesh, self._pp,
                                      self.part_pose.orientation, clearance=clearance)
        return [(self._arm.link_name(j), d, pt) for j, d, pt in hits]

    def link_name(self, j: int) -> str:
        """The URDF name of link ``j`` (-1: the base)."""
        return self._arm.link_name(j)

    def check_start(self) -> None:
        """Raise :class:`StartPoseCollisionError` if the part meets the arm where it rests now."""
        hits = self.start_collisions()
        if hits:
            raise start_pose_error(hits, self._arm.joint_states()[0])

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
        """Inverse kinematics of the TCP (base frame) on the kinematic copy from ``seed``, with
        the home posture (once known) as the fallback seed (:func:`.iiwa_ik.solve`)."""
        return solve(self._kinematics(), self.limits, x, R, seed, getattr(self, "q_home", None))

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
        """Inverse kinematics along a plan (mesh frame), from the posture the arm rests in:
        positions (n, 3) and quaternions (n, 4) ``(x, y, z, w)``, every ``every``-th sample and
        the last (:func:`.iiwa_ik.reach_along`).  Returns the joint solutions (m, 7); raises
        :class:`UnreachableError` naming the first sample out of reach within 1 mm / 1 deg
        inside the joint limits.
        """
        return reach_along(self._kinematics(), self.limits, self._to_base, positions, orientations,
                           every, self.q0, getattr(self, "q_home", None))

    # -- the 1 kHz interface --------------------------------------------------------------
    def command(self, t: float, pose: Pose) -> None:
        """Simulate up to ``t`` under the previous command, then take ``pose`` (mesh frame).

        The loop of :mod:`.simulated`, timed: wall and CPU seconds inside it (the CPU time only
        of the commands that simulated).

        Raises
        ------
        ValueError
            ``t`` earlier than the previous command, or a non-finite pose.
        StartPoseCollisionError
            The part meets the arm where it rests and no plan has placed it clear.
        """
        w0, c0 = time.perf_counter(), time.thread_time()
        if self._step_to(t, pose):
            self._cpu += time.thread_time() - c0
        self._wall += time.perf_counter() - w0

    # -- the stepping loop's hooks (.simulated) -------------------------------------------
    def _on_command(self, t: float, p: np.ndarray, q: np.ndarray) -> None:
        if self._t_first is None:
            self._t_first = self._t = float(t)

    def _takes(self, t: float, p: np.ndarray, q: np.ndarray) -> bool:
        if self.start_blocked is not None:
            raise StartPoseCollisionError(self.start_blocked)
        if not self._prepared and self._xd is None and self._holds_rest(p, q):
            # at rest where it was built, told to stay there (a bridge waiting for its
            # stream): nothing to simulate until a plan places the arm or moves it
            return False
        if self._prepared:
            self._followed = True
        patch = self._patch
        if patch is not None:  # keep the faces near the command in the collision body
            patch.note(float(t), p)
            if patch.needs_crop(p):
                patch.crop_around(p)
        return True

    def _has_reference(self) -> bool:
        return self._xd is not None

    def _simulate(self, span: float, n: int) -> None:
        for _ in range(n):  # whole steps of dt
            self._step()

    def _sample(self, p: np.ndarray, q: np.ndarray) -> tuple:
        # base frame here, mesh frame in history()
        return (self._t, p, q, self._x, self._R, self._force, self._q, self._qd, self._tau)

    def _take(self, p: np.ndarray, q: np.ndarray) -> None:
        """The new command as the TCP reference (base frame), with finite-difference v_d, a_d."""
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
        """One control step of ``dt``: the impedance law on the arm's state, the limits checked,
        the torques clipped and applied, the physics stepped."""
        q, qd, x, R, J, M, n = self._arm.dynamics()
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
        self._arm.step_with_torques(tau)
        self._steps += 1
        part = self._patch.body if self._patch is not None else None
        self._force = self._arm.contact_force(part) if part is not None else 0.0
        self._q, self._qd, self._tau = q, qd, tau
        self._x, self._R, self._v = x, R, v
        self._wrench = F

    def _check_limits(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> None:
        lim = self.limits
        if update_peaks(q, qd, tau, lim.lower, lim.upper, lim.speed, lim.torque, self._peak):
            return
        found = limit_violations(self._t + self.dt, q, qd, tau, lim)
        self.violations.extend(found)
        if self._fault is None:
            self._fault = f"joint limit: {found[0]}"
            self._stop_left = self.stop_time
            self._stop_v = self._vd.copy()

    # -- reporting ------------------------------------------------------------------------
    def fault(self) -> str | None:
        """Why the robot stopped itself (the first limit violation), or None."""
        return self._fault

    def stopped(self) -> bool:
        """The robot stopped itself and has come to rest (its braking ramp is over)."""
        return self._fault is not None and self._stop_left <= 0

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
            return (*self._arm.joint_states(), self._tau.copy())

    def link_poses(self) -> list[tuple[str, np.ndarray, np.ndarray]]:
        """``(name, position (3,), quaternion (4,))`` of the base, links 1-7 and the tool, in the
        robot's base frame (for recordings)."""
        out = [("iiwa_link_0", np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]))]
        with self._lock:
            frames = self._arm.link_frames()
        for j, (position, orientation) in enumerate(frames):
            out.append((f"iiwa_link_{j + 1}" if j < N_JOINTS else "iiwa_tool", position, orientation))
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

    #: :meth:`history` adds ``force`` (n,) normal contact force (N), ``q``, ``qd``, ``tau`` (n, 7);
    #: ``followed_position`` is the TCP (mesh frame)
    HISTORY_COLUMNS = SimulatedRobot.HISTORY_COLUMNS + (
        ("force", ()), ("q", (N_JOINTS,)), ("qd", (N_JOINTS,)), ("tau", (N_JOINTS,)))
    MIN_TRACKING_SAMPLES = 2

    def _history_columns(self, out: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """The followed TCP poses kept in the base frame, in the mesh frame."""
        out["followed_position"] = (out["followed_position"] - self._pp) @ self._Rp
        out["followed_orientation"] = quat_from_matrix_many(
            np.einsum("ji,njk->nik", self._Rp, out["followed_orientation"]))
        return out

    def tracking_error(self) -> IiwaTracking | None:
        """Position (whole and tangential) / orientation error, contact force and limit margins
        over the history (:class:`~meshdmp.client.robot.iiwa_tracking.IiwaTracking`)."""
        tr = super().tracking_error()
        assert tr is None or isinstance(tr, IiwaTracking)  # made by _tracking
        return tr

    def _tracking(self, h: dict[str, np.ndarray]) -> IiwaTracking:
        tang, along = tangential_errors(h)
        tangential_rms, tangential_max = rms_and_max(tang)
        lim, pm = self.limits, self._patch
        return IiwaTracking.from_errors(
            *pose_errors(h), tangential_rms=tangential_rms, tangential_max=tangential_max,
            normal_mean=float(along.mean()),
            **contact_figures(h["t"], h["force"], self.dt, self.contact_force),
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
