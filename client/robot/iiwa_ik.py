"""Inverse kinematics of the simulated iiwa's TCP, on a kinematic copy of the arm
(:class:`~meshdmp.client.robot.pybullet_arm.PybulletArm`), and the reach check along a plan.

:func:`ik` is damped least squares with a small nullspace pull towards the middle of the joint
ranges, clipped to the position limits every iteration; :func:`solve` retries from seeds with A1
turned towards the target; :func:`home_configuration` finds where the arm waits before it knows
the plan; :func:`reach_along` solves a plan's samples in order, each seeded
with the previous solution (one continuous joint path, not a jump between elbow or wrist
branches that are each reachable), and raises :class:`~meshdmp.errors.UnreachableError` naming
the first sample out of reach within 1 mm / 1 deg inside the joint limits.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from meshdmp.errors import UnreachableError
from meshdmp.rotations import matrix_to_rotvec, quat_to_matrix_many

from .joint_limits import N_JOINTS, JointLimits
from .pybullet_arm import PybulletArm

__all__ = ["ARM_REACH", "PARK_NEAR", "SHOULDER", "STANDOFF", "home_configuration", "ik", "reach_along",
           "solve"]

#: where the arm parks before it knows the plan, near this point of its base frame (m)
PARK_NEAR = np.array([0.6, 0.0, 0.3])
#: the arm waits this far off the surface, back along the tool axis (m)
STANDOFF = 0.05
#: shoulder (A2's axis) in the base frame, and the farthest a TCP gets from it (m):
#: 0.42 + 0.40 + 0.126 (A6 to the flange) plus the tool
SHOULDER = np.array([0.0, 0.0, 0.36])
ARM_REACH = 0.42 + 0.40 + 0.126


def ik(kin: PybulletArm, lim: JointLimits, x: np.ndarray, R: np.ndarray, seed: np.ndarray,
       iterations: int = 200) -> tuple[np.ndarray, float, float]:
    """Damped least-squares inverse kinematics of the TCP to position ``x`` (3,) and rotation
    ``R`` (3, 3) (base frame) on the kinematic copy ``kin``, from ``seed`` (7,).

    Returns the solution (7,), its position error (m) and angle error (rad); the solution
    stays within the position limits (clipped every iteration).
    """
    pb = kin.pb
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


def solve(kin: PybulletArm, lim: JointLimits, x: np.ndarray, R: np.ndarray, seed: np.ndarray,
          home: np.ndarray | None = None) -> tuple[np.ndarray, float, float]:
    """:func:`ik` from ``seed``, then (if it missed) from ``seed`` and ``home`` (the home
    posture; None: ``seed`` again) with A1 turned towards the target: the first solution within
    1 mm / 1 deg, or the best."""
    best = ik(kin, lim, x, R, seed)
    if best[1] <= 1e-3 and best[2] <= math.radians(1.0):
        return best
    a1 = math.atan2(x[1], x[0])
    for s0 in (seed, seed if home is None else home):
        s1 = np.array(s0, float)
        s1[0] = a1
        sol = ik(kin, lim, x, R, s1)
        if sol[1] + sol[2] < best[1] + best[2]:
            best = sol
        if best[1] <= 1e-3 and best[2] <= math.radians(1.0):
            break
    return best


def reach_along(kin: PybulletArm, lim: JointLimits,
                to_base: Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]],
                positions, orientations, every: int, seed: np.ndarray,
                home: np.ndarray | None = None) -> np.ndarray:
    """Inverse kinematics along a plan; raise on the first unreachable sample.

    Parameters
    ----------
    kin, lim
        The kinematic copy and the joint limits.
    to_base : callable
        ``(p (3,), R (3, 3))`` of the plan's frame to the robot's base frame.
    positions : array, shape (n, 3)
    orientations : array, shape (n, 4)
        Quaternions ``(x, y, z, w)``, tool z into the surface.
    every : int
        Check every ``every``-th sample (and the last).
    seed, home : array, shape (7,)
        The first solve's seed; the home posture :func:`solve` retries from.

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
    out = []
    for i in idx:
        x, R = to_base(P[i], quat_to_matrix_many(Q[i]))
        q, err, ang = solve(kin, lim, x, R, seed, home)
        if err > 1e-3 or ang > math.radians(1.0):
            raise UnreachableError(
                f"plan sample {i} at {np.round(P[i], 4).tolist()} (mesh frame) is out of "
                f"the iiwa14's reach: inverse kinematics missed by {err * 1e3:.1f} mm, "
                f"{math.degrees(ang):.1f} deg inside the joint limits; move the part "
                "(part_pose) or the path")
        out.append(q)
        seed = q
    return np.array(out)


def home_configuration(solve_from: Callable[[np.ndarray, np.ndarray, np.ndarray],
                                           tuple[np.ndarray, float, float]],
                       mesh, Rp: np.ndarray, pp: np.ndarray, tcp: float) -> np.ndarray:
    """Where the arm waits before it knows the plan: ``STANDOFF`` off the part's surface near
    ``PARK_NEAR``, tool z into the surface (on the side facing the arm), x along the part's x.

    It never assumes the part's frame origin lies on the part (CAD exports keep the car's
    coordinates): it uses the part's faces.  ``Iiwa14Robot.prepare`` moves it above the plan's
    first set-point before anything moves.

    ``solve_from(x, R, seed)`` is the arm's inverse kinematics (:func:`solve`); ``mesh`` the part
    (None: free space, wait above its frame), ``Rp`` (3, 3) and ``pp`` (3,) its pose in the base
    frame, ``tcp`` the flange-to-TCP length (m).  Returns the joint angles (7,).
    """
    seed = np.array([0.0, 0.6, 0.0, -1.4, 0.0, 1.1, 0.0])
    if mesh is None:
        target = pp + Rp @ np.array([0.0, 0.0, STANDOFF])
        seed[0] = math.atan2(target[1], target[0])
        q, err, ang = solve_from(target, Rp @ np.diag([1.0, -1.0, -1.0]), seed)
        if err > 1e-3 or ang > math.radians(1.0):
            raise UnreachableError(f"the frame at {np.round(pp, 3).tolist()} is out of "
                                   "the arm's reach: choose another part_pose")
        return q
    C = np.asarray(mesh.face_centroids) @ Rp.T + pp
    N = np.asarray(mesh.face_normals) @ Rp.T
    d_sh = np.linalg.norm(C - SHOULDER, axis=1)
    reach = ARM_REACH + tcp
    inside = np.flatnonzero(d_sh < reach - STANDOFF)
    if len(inside) == 0:
        raise UnreachableError(
            f"the part is out of the arm's reach: its nearest face is "
            f"{d_sh.min():.3f} m from the shoulder (reach {reach:.3f} m); the part's frame is "
            f"at {np.round(pp, 3).tolist()} m in the base frame: choose another "
            "part_pose (or the cell's [parts] pose)")
    order = inside[np.argsort(np.linalg.norm(C[inside] - PARK_NEAR, axis=1))]
    best = None
    for k in sorted({0, len(order) // 64, len(order) // 16, len(order) // 4}):
        i = order[k]
        n = N[i] if N[i] @ (SHOULDER - C[i]) >= 0 else -N[i]
        target = C[i] + STANDOFF * n
        z = -n
        x = Rp[:, 0] - (Rp[:, 0] @ z) * z
        if np.linalg.norm(x) < 1e-6:
            x = Rp[:, 1] - (Rp[:, 1] @ z) * z
        x /= np.linalg.norm(x)
        seed[0] = math.atan2(target[1], target[0])
        q, err, ang = solve_from(target, np.column_stack([x, np.cross(z, x), z]), seed)
        if err <= 1e-3 and ang <= math.radians(1.0):
            return q
        best = (err, i) if best is None or err < best[0] else best
    assert best is not None
    raise UnreachableError(
        f"the arm cannot wait above the part: {STANDOFF * 1e3:.0f} mm off its surface "
        f"near {np.round(C[best[1]], 3).tolist()} m (base frame) inverse kinematics missed "
        f"by {best[0] * 1e3:.1f} mm: choose another part_pose")
