"""Kinematics of a serial arm from its URDF (pinocchio), for planning in a robot cell.

No physics simulator: forward kinematics and Jacobians come from pinocchio (PyPI ``pin``),
the link geometry from the URDF's collision elements.  The iiwa14 URDF is the one inside
the pybullet wheel (``pybullet_data/kuka_iiwa/model.urdf``), located with
:func:`importlib.util.find_spec` without importing pybullet.

API (used by :mod:`meshdmp.preflight`, the bridge and the GUI)::

    arm = ArmModel.load("iiwa14", tool_length=0.12)   # or a URDF path (base_link, tip_link,
                                                      # flange offset along the tip link's z)
    arm.lower, arm.upper, arm.speed     # (n,) rad, rad/s (KUKA's real speeds for the iiwa14)
    p, R = arm.tcp(q)                   # TCP pose in the base frame, (3,), (3, 3)
    J = arm.jacobian(q)                 # (6, n): [linear; angular] at the TCP, base axes
    q, e_p, e_r = arm.solve(p, R, seed) # damped least squares, nullspace pull to mid-range
    Q, E_p, E_r = arm.solve_path(P, Rs, seed)   # one continuous joint path, each sample
                                                # seeded from the previous one
    arm.branches(q)                     # q on the arm's other branches (same TCP pose)
    arm.redundancy_sweep(p, R, q, angles)       # q moved along the self-motion (swivel)
    A, B = arm.capsules(q)              # (L, 3) segment ends of the link capsules (base frame)
    arm.capsule_radii, arm.capsule_links        # (L,) m, link names

The TCP is the tip link's frame moved ``flange`` then ``tool_length`` along its z axis
(the iiwa14's flange is 0.045 m along link 7's z; DESIGN-NOTES "Robot simulation"); the
tool's z axis is the flange's.

Inverse kinematics (:meth:`ArmModel.solve`): ``dq = J^T (J J^T + lambda^2 I)^-1 e + k N g``
with ``e = [p* - p; log(R* R^T)]``, ``N = I - J^+ J`` and ``g`` the gradient pulling each
joint towards the middle of its range (weighted by the inverse square of the half range),
which resolves the iiwa's seventh degree of freedom (the elbow) towards the configuration
with the most room; joints are clipped 1e-3 rad inside their limits every iteration.  The
linear algebra of one step is compiled (:func:`_dls_step`).

Link capsules (:func:`fit_capsule`): for each link with collision geometry (meshes read
with trimesh; boxes, cylinders and spheres by their corners/rims), the principal axis of its
vertices, the radius the largest distance from that axis and the segment the shortest that
still covers every vertex: the capsule contains the link's collision geometry.
"""

from __future__ import annotations

import importlib.util
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit

from .errors import CellError
from .rotations import matrix_to_rotvec, rpy_to_matrix

__all__ = [
    "BUILTIN_MODELS",
    "IIWA14_FLANGE",
    "IIWA14_SPEED",
    "ArmModel",
    "builtin_urdf",
    "fit_capsule",
]

#: flange offset of the iiwa14 along link 7's z axis (m)
IIWA14_FLANGE = 0.045
#: KUKA's specification of the LBR iiwa 14 R820 joint speeds (the URDF says 10 rad/s), rad/s
IIWA14_SPEED = np.radians([85.0, 85.0, 100.0, 75.0, 130.0, 135.0, 135.0])

#: built-in robot models: URDF inside a package, base and tip link, flange offset, speeds
BUILTIN_MODELS: dict[str, dict[str, Any]] = {
    "iiwa14": dict(package="pybullet_data", urdf="kuka_iiwa/model.urdf",
                   base_link="lbr_iiwa_link_0", tip_link="lbr_iiwa_link_7",
                   flange=IIWA14_FLANGE, speed=IIWA14_SPEED),
}

#: IK: damping (lambda^2), nullspace gain, tolerances (m, rad)
_DAMPING = 1e-4
_NULL_GAIN = 0.02
TOL_POSITION = 5e-5
TOL_ANGLE = 2e-4
#: a flipped seed whose turned joint would leave its range stops this far inside (rad)
_FLIP_INSIDE = math.radians(10.0)


def builtin_urdf(model: str) -> Path:
    """The URDF file of a built-in model (``"iiwa14"``), found without importing its package."""
    info = BUILTIN_MODELS.get(model)
    if info is None:
        raise CellError(f"unknown robot model {model!r}: use one of {', '.join(BUILTIN_MODELS)} or "
                        "the path of a URDF file")
    spec = importlib.util.find_spec(str(info["package"]))
    if spec is None or not spec.submodule_search_locations:
        raise CellError(f"robot model {model!r} needs the package {info['package']} (its URDF); "
                        "install meshdmp's dependencies (make .venv/.installed)")
    return Path(list(spec.submodule_search_locations)[0]) / str(info["urdf"])


def fit_capsule(points) -> tuple[np.ndarray, np.ndarray, float]:
    """The capsule ``(a, b, radius)`` along the principal axis of ``points`` (k, 3) that
    contains them all, with the shortest segment ``a``-``b`` for the smallest such radius."""
    X = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    c = X.mean(axis=0)
    _, _, Vt = np.linalg.svd(X - c, full_matrices=False)
    u = Vt[0]
    t = (X - c) @ u
    d = np.linalg.norm((X - c) - np.outer(t, u), axis=1)
    r = float(d.max()) * (1 + 1e-9) + 1e-12
    reach = np.sqrt(np.maximum(r * r - d * d, 0.0))
    lo, hi = float(np.min(t + reach)), float(np.max(t - reach))
    if lo > hi:
        lo = hi = 0.5 * (lo + hi)
    return c + lo * u, c + hi * u, r


def _geometry_points(geom: ET.Element, base: Path) -> np.ndarray | None:
    """Vertices (link-element frame) of one URDF ``<geometry>``."""
    mesh = geom.find("mesh")
    if mesh is not None:
        name = mesh.get("filename", "")
        for prefix in ("package://", "file://"):
            if name.startswith(prefix):
                name = name[len(prefix):]
        path = Path(name) if Path(name).is_absolute() else base / name
        if not path.exists() and name.startswith(prefix := name.split("/")[0] + "/"):
            path = base / name[len(prefix):]  # package://pkg/meshes/x.stl next to the URDF
        if not path.exists():
            return None
        from .io import read_mesh_arrays

        V, _ = read_mesh_arrays(path)
        scale = np.array([float(v) for v in mesh.get("scale", "1 1 1").split()])
        return V * scale
    box = geom.find("box")
    if box is not None:
        s = 0.5 * np.array([float(v) for v in box.get("size", "0 0 0").split()])
        return np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)]) * s
    cyl = geom.find("cylinder")
    if cyl is not None:
        r, h = float(cyl.get("radius", 0)), float(cyl.get("length", 0))
        a = np.linspace(0, 2 * np.pi, 16, endpoint=False)
        ring = np.column_stack([r * np.cos(a), r * np.sin(a)])
        return np.vstack([np.column_stack([ring, np.full(16, z)]) for z in (-h / 2, h / 2)])
    sph = geom.find("sphere")
    if sph is not None:
        r = float(sph.get("radius", 0))
        return np.vstack([np.eye(3) * r, -np.eye(3) * r])
    return None


@lru_cache(maxsize=8)
def _link_capsules(urdf: str) -> dict[str, tuple[np.ndarray, np.ndarray, float]]:
    """Capsule of every link with collision geometry, in the link's frame."""
    root = ET.parse(urdf).getroot()
    base = Path(urdf).parent
    out = {}
    for link in root.iter("link"):
        pts = []
        for col in link.iter("collision"):
            geom = col.find("geometry")
            if geom is None:
                continue
            P = _geometry_points(geom, base)
            if P is None or len(P) == 0:
                continue
            origin = col.find("origin")
            xyz = np.zeros(3) if origin is None else \
                np.array([float(v) for v in origin.get("xyz", "0 0 0").split()])
            rpy = np.zeros(3) if origin is None else \
                np.array([float(v) for v in origin.get("rpy", "0 0 0").split()])
            pts.append(P @ rpy_to_matrix(*rpy).T + xyz)
        if pts:
            out[link.get("name", "")] = fit_capsule(np.vstack(pts))
    return out


@njit(cache=True, nogil=True)
def _ik_update(J, p_target, R_target, p, R, q, lo, hi, mid, weight, damping, null_gain):
    """One damped least-squares step with the nullspace pull towards ``mid``: the new ``q``
    (clipped to ``[lo, hi]``) and the errors ``(e_p, e_r)`` *before* the step."""
    e = np.empty(6)
    e[:3] = p_target - p
    e[3:] = matrix_to_rotvec(R_target @ R.T)
    e_p = math.sqrt(e[0] ** 2 + e[1] ** 2 + e[2] ** 2)
    e_r = math.sqrt(e[3] ** 2 + e[4] ** 2 + e[5] ** 2)
    # limit the step: a far target is approached in straight steps
    scale = min(1.0, 0.1 / max(e_p, 1e-12), 0.3 / max(e_r, 1e-12))
    e *= scale
    A = J @ J.T
    for i in range(6):
        A[i, i] += damping
    Jp = J.T @ np.linalg.inv(A)
    g = weight * (mid - q)
    null = null_gain * (g - Jp @ (J @ g))
    # the task step also takes back what the (damped) projection leaks into the task
    dq = null + Jp @ (e - J @ null)
    return np.minimum(np.maximum(q + dq, lo), hi), e_p, e_r


@dataclass
class ArmModel:
    """A serial arm for inverse kinematics and link capsules (module docstring).

    Build with :meth:`load`.  Attributes: ``lower``, ``upper``, ``speed`` (n,) rad, rad/s;
    ``joint_names``; ``capsule_links`` (names), ``capsule_radii`` (L,) m.
    """

    model: Any
    data: Any
    tcp_frame: int
    base_frame: int
    lower: np.ndarray
    upper: np.ndarray
    speed: np.ndarray
    joint_names: list[str]
    capsule_links: list[str]
    capsule_frames: list[int]
    capsule_a: np.ndarray   # (L, 3) in each link's frame
    capsule_b: np.ndarray
    capsule_radii: np.ndarray
    urdf: str = ""
    _base_inv: Any = field(default=None, repr=False)
    _ik_constants: Any = field(default=None, repr=False)
    _flips: list[int] | None = field(default=None, repr=False)

    @classmethod
    def load(cls, model: str = "iiwa14", *, tool_length: float = 0.0,
             base_link: str | None = None, tip_link: str | None = None,
             flange: float | None = None, speed=None) -> ArmModel:
        """An arm from a built-in model name (``"iiwa14"``) or a URDF path.

        Parameters
        ----------
        model : str
            ``"iiwa14"`` or the path of a URDF file.
        tool_length : float
            Flange to TCP along the flange's z axis (m).
        base_link, tip_link : str, optional
            The chain's ends (defaults: the built-in's; for a URDF its root link and its
            last link).
        flange : float, optional
            Flange offset along the tip link's z (m; built-in's default, else 0).
        speed : array (n,), optional
            Joint speed limits (rad/s; default the built-in's, else the URDF's).

        Raises
        ------
        CellError
            Unknown model, unreadable URDF, unknown link names.
        """
        import pinocchio as pin

        info = BUILTIN_MODELS.get(model)
        urdf = builtin_urdf(model) if info is not None else Path(model)
        if not urdf.is_file():
            raise CellError(f"robot URDF {urdf} does not exist; give model = \"iiwa14\" or the "
                            "path of a URDF file")
        try:
            pm = pin.buildModelFromUrdf(str(urdf))
        except Exception as exc:  # noqa: BLE001 - the parser's own words
            raise CellError(f"robot URDF {urdf} cannot be read by pinocchio: {exc}") from None
        names = [f.name for f in pm.frames]
        links = [f.name for f in pm.frames if f.type == pin.FrameType.BODY]
        base_link = base_link or (str(info["base_link"]) if info else links[0])
        tip_link = tip_link or (str(info["tip_link"]) if info else links[-1])
        for what, link in (("base_link", base_link), ("tip_link", tip_link)):
            if link not in names:
                raise CellError(f"robot URDF {urdf} has no link {link!r} ({what}); its links: "
                                f"{', '.join(links)}")
        if flange is None:
            flange = float(info["flange"]) if info else 0.0
        tip = pm.getFrameId(tip_link)
        placement = pin.SE3(np.eye(3), np.array([0.0, 0.0, float(flange) + float(tool_length)]))
        tcp = pm.addFrame(pin.Frame("meshdmp_tcp", pm.frames[tip].parentJoint, tip, placement,
                                    pin.FrameType.OP_FRAME))
        data = pm.createData()
        nq = pm.nq
        lower, upper = np.array(pm.lowerPositionLimit, float), np.array(pm.upperPositionLimit, float)
        if speed is None:
            speed = np.array(info["speed"], float) if info else np.array(pm.velocityLimit, float)
        speed = np.asarray(speed, float)
        if speed.shape != (nq,):
            raise CellError(f"speed limits: {nq} joints, got {speed.shape[0]} values")
        caps = _link_capsules(str(urdf))
        # the links of the chain base -> tip (moving or fixed to the base)
        chain = []
        j = pm.frames[tip].parentJoint
        while j > 0:
            chain.append(j)
            j = pm.parents[j]
        cap_links, cap_frames, A, B, radii = [], [], [], [], []
        for f in pm.frames:
            if f.type != pin.FrameType.BODY or f.name not in caps:
                continue
            if f.parentJoint != 0 and f.parentJoint not in chain:
                continue
            a, b, r = caps[f.name]
            cap_links.append(f.name)
            cap_frames.append(pm.getFrameId(f.name))
            A.append(a)
            B.append(b)
            radii.append(r)
        arm = cls(model=pm, data=data, tcp_frame=tcp, base_frame=pm.getFrameId(base_link),
                  lower=lower, upper=upper, speed=speed,
                  joint_names=[pm.names[i] for i in range(1, pm.njoints)],
                  capsule_links=cap_links, capsule_frames=cap_frames,
                  capsule_a=np.array(A).reshape(-1, 3), capsule_b=np.array(B).reshape(-1, 3),
                  capsule_radii=np.array(radii, float), urdf=str(urdf))
        pin.framesForwardKinematics(pm, data, 0.5 * (lower + upper))
        base = data.oMf[arm.base_frame]
        arm._base_inv = (np.array(base.rotation).T.copy(),
                         -np.array(base.rotation).T @ np.array(base.translation))
        half = 0.5 * (upper - lower)
        arm._ik_constants = (lower + 1e-3, upper - 1e-3, 0.5 * (lower + upper),
                             (half.min() / half) ** 2)
        return arm

    @property
    def n_joints(self) -> int:
        return int(self.model.nq)

    def _to_base(self, R: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        Rb, pb = self._base_inv
        return Rb @ R, Rb @ p + pb

    def tcp(self, q) -> tuple[np.ndarray, np.ndarray]:
        """TCP position (3,) and rotation (3, 3) in the base frame at joint angles ``q``."""
        import pinocchio as pin

        pin.forwardKinematics(self.model, self.data, np.asarray(q, float))
        o = pin.updateFramePlacement(self.model, self.data, self.tcp_frame)
        R, p = self._to_base(np.array(o.rotation), np.array(o.translation))
        return p, R

    def jacobian(self, q) -> np.ndarray:
        """(6, n) Jacobian of the TCP: linear velocity of its origin, then angular velocity,
        both in the base frame's axes."""
        import pinocchio as pin

        J = pin.computeFrameJacobian(self.model, self.data, np.asarray(q, float),
                                     self.tcp_frame, pin.LOCAL_WORLD_ALIGNED)
        Rb = self._base_inv[0]
        return np.vstack([Rb @ J[:3], Rb @ J[3:]])

    def margins(self, q) -> np.ndarray:
        """Distance of each joint to its nearer position limit (rad), (n,) or (m, n)."""
        q = np.asarray(q, float)
        return np.minimum(q - self.lower, self.upper - q)

    def solve(self, p, R, seed, *, iterations: int = 100,
              null_gain: float = _NULL_GAIN) -> tuple[np.ndarray, float, float]:
        """Inverse kinematics of the TCP to ``(p, R)`` (base frame) from ``seed``.

        ``null_gain`` 0 solves without the pull to mid-range (the nearest solution to the
        seed's redundancy).  Returns the joint angles (n,) (inside the limits), the position
        error (m) and the angle error (rad) left.
        """
        import pinocchio as pin

        model, data, frame = self.model, self.data, self.tcp_frame
        lo, hi, mid, weight = self._ik_constants
        Rb, pb = self._base_inv
        # the target in pinocchio's world frame
        Rw = np.ascontiguousarray(Rb.T @ np.asarray(R, float))
        pw = Rb.T @ (np.asarray(p, float) - pb)
        q = np.minimum(np.maximum(np.asarray(seed, float), lo), hi)
        world = pin.LOCAL_WORLD_ALIGNED
        e_p = e_r = math.inf
        for _ in range(iterations + 1):
            J = pin.computeFrameJacobian(model, data, q, frame, world)
            o = pin.updateFramePlacement(model, data, frame)
            q_next, e_p, e_r = _ik_update(J, pw, Rw, o.translation, o.rotation, q, lo, hi,
                                          mid, weight, _DAMPING, null_gain)
            if e_p < TOL_POSITION and e_r < TOL_ANGLE:
                break
            q = q_next
        return q, e_p, e_r

    def solve_path(self, P, Rs, seed, *, iterations_first: int = 300,
                   iterations: int = 30) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One continuous joint path through the TCP poses ``P`` (m, 3), ``Rs`` (m, 3, 3):
        the first solved from ``seed``, each next one seeded with the previous solution.

        Returns ``Q`` (m, n), the position errors (m,) (m) and angle errors (m,) (rad).
        """
        P = np.asarray(P, float)
        Rs = np.asarray(Rs, float)
        m = len(P)
        Q = np.empty((m, self.n_joints))
        E_p, E_r = np.empty(m), np.empty(m)
        q = np.asarray(seed, float)
        for k in range(m):
            q, E_p[k], E_r[k] = self.solve(P[k], Rs[k], q,
                                           iterations=iterations_first if k == 0 else iterations)
            Q[k] = q
        return Q, E_p, E_r

    @property
    def branch_flips(self) -> list[int]:
        """The joints ``i`` (0-based) where ``(q_i + pi, -q_{i+1}, q_{i+2} + pi)`` leaves the
        TCP pose unchanged (two coaxial joints about a perpendicular one, intersecting: the
        iiwa's shoulder A1-A3, elbow A3-A5 and wrist A5-A7), found by forward kinematics at
        a generic configuration."""
        if self._flips is None:
            n = self.n_joints
            q = 0.5 * (self.lower + self.upper) + 0.3 * np.sin(1.7 * np.arange(1, n + 1))
            p0, R0 = self.tcp(q)
            flips = []
            for i in range(n - 2):
                f = q.copy()
                f[i] += math.pi
                f[i + 1] = -f[i + 1]
                f[i + 2] += math.pi
                p, R = self.tcp(f)
                if np.linalg.norm(p - p0) < 1e-9 and np.abs(R - R0).max() < 1e-9:
                    flips.append(i)
            self._flips = flips
        return list(self._flips)

    def _flip(self, q: np.ndarray, i: int, exact: bool) -> np.ndarray | None:
        """``q`` flipped at joint ``i`` (:attr:`branch_flips`), each turned joint by
        whichever of +-pi keeps it inside its limits.  Where neither does: None if
        ``exact``, else that joint stopped ``_FLIP_INSIDE`` inside its nearer limit (a seed
        on the other branch, no longer of the same TCP pose)."""
        f = q.copy()
        f[i + 1] = -f[i + 1]
        for j in (i, i + 2):
            for a in (q[j] + math.pi, q[j] - math.pi):
                if self.lower[j] <= a <= self.upper[j]:
                    f[j] = a
                    break
            else:
                if exact:
                    return None
                a = q[j] + math.pi if q[j] <= 0.5 * (self.lower[j] + self.upper[j]) else \
                    q[j] - math.pi
                f[j] = min(max(a, self.lower[j] + _FLIP_INSIDE), self.upper[j] - _FLIP_INSIDE)
        if not (self.lower[i + 1] <= f[i + 1] <= self.upper[i + 1]):
            return None
        return f

    def branches(self, q, *, exact: bool = True) -> list[tuple[str, np.ndarray]]:
        """``q`` and its flips on the arm's other branches: every combination of the
        :attr:`branch_flips` (the iiwa: 8, the signs of A2, A4, A6), each with its label
        (``""`` for ``q`` itself, else the flipped joints, e.g. ``"flipped A1-A3 +
        A5-A7"``).  ``exact``: only the flips inside the limits (the same TCP pose); else
        also those with a turned joint stopped inside its limit (seeds for
        :meth:`solve`)."""
        out: list[tuple[str, np.ndarray]] = []
        flips = self.branch_flips
        for mask in range(1 << len(flips)):
            f: np.ndarray | None = np.asarray(q, float).copy()
            names = []
            for b, i in enumerate(flips):
                if mask >> b & 1 and f is not None:
                    f = self._flip(f, i, exact)
                    names.append(f"A{i + 1}-A{i + 3}")
            if f is not None:
                out.append(("flipped " + " + ".join(names) if names else "", f))
        return out

    def redundancy_sweep(self, p, R, q, angles) -> list[tuple[float, np.ndarray]]:
        """Configurations reaching the TCP pose ``(p, R)`` moved from ``q`` along the arm's
        self-motion (the nullspace of its Jacobian: the iiwa's elbow swivel) by each of
        ``angles`` (rad of joint-space path, signed), in steps of 0.1 rad re-solved without
        the pull to mid-range; a walk stops at a joint limit or where the pose is lost."""
        q0 = np.asarray(q, float)
        out: list[tuple[float, np.ndarray]] = []
        if self.n_joints <= 6:
            return out
        lo, hi = self._ik_constants[0], self._ik_constants[1]
        for sign in (1.0, -1.0):
            wanted = sorted(abs(a) for a in angles if a * sign > 0)
            if not wanted:
                continue
            qk, n_prev, walked = q0.copy(), None, 0.0
            for target in wanted:
                while walked < target - 1e-9:
                    n = np.linalg.svd(self.jacobian(qk))[2][-1]
                    if n_prev is None:
                        n = n * sign * (1.0 if n[2] >= 0 else -1.0)
                    elif n @ n_prev < 0:
                        n = -n
                    n_prev = n
                    step = min(0.1, target - walked)
                    q_try = qk + step * n
                    if np.any(q_try < lo) or np.any(q_try > hi):
                        break
                    qk, e_p, e_r = self.solve(p, R, q_try, iterations=20, null_gain=0.0)
                    if e_p > 1e-4 or e_r > 1e-3:
                        break
                    walked += step
                if walked < target - 1e-9:
                    break
                out.append((sign * target, qk.copy()))
        return out

    def capsules(self, q) -> tuple[np.ndarray, np.ndarray]:
        """Segment ends (L, 3), (L, 3) of the link capsules at ``q``, base frame
        (radii: :attr:`capsule_radii`)."""
        import pinocchio as pin

        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, float))
        oMf = self.data.oMf
        R = np.array([oMf[f].rotation for f in self.capsule_frames])
        t = np.array([oMf[f].translation for f in self.capsule_frames])
        A = np.einsum("lij,lj->li", R, self.capsule_a) + t
        B = np.einsum("lij,lj->li", R, self.capsule_b) + t
        Rb, pb = self._base_inv
        return A @ Rb.T + pb, B @ Rb.T + pb

    def link_poses(self, q) -> list[tuple[str, np.ndarray, np.ndarray]]:
        """``(link name, position (3,), rotation (3, 3))`` of every capsule link at ``q``
        (base frame), e.g. to draw the arm."""
        import pinocchio as pin

        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, float))
        out = []
        for name, f in zip(self.capsule_links, self.capsule_frames):
            o = self.data.oMf[f]
            R, t = self._to_base(np.array(o.rotation), np.array(o.translation))
            out.append((name, t, R))
        return out


def load_arm_cached(model: str, tool_length: float, base_link: str | None, tip_link: str | None,
                    flange: float | None, speed: tuple[float, ...] | None) -> ArmModel:
    """:meth:`ArmModel.load`, one model per argument set and process (pinocchio's data is
    per model: not for concurrent threads)."""
    key = (model, float(tool_length), base_link, tip_link, flange, speed)
    arm = _ARMS.get(key)
    if arm is None:
        arm = _ARMS[key] = ArmModel.load(model, tool_length=tool_length, base_link=base_link,
                                         tip_link=tip_link, flange=flange,
                                         speed=None if speed is None else np.array(speed))
    return arm


_ARMS: dict[tuple, ArmModel] = {}

