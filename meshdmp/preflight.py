"""Pre-flight of a plan in a robot cell: can this arm execute it, and with what margins?

:func:`preflight` takes a planned trajectory (mesh frame: times, positions, tool
orientations with z into the surface) and a :class:`meshdmp.cell.Cell` with the part's
placement, and checks, before anything moves:

1. **Reach, as one continuous joint path**: inverse kinematics
   (:meth:`meshdmp.kinematics.ArmModel.solve_path`, damped least squares with a nullspace
   pull to mid-range for the seventh degree of freedom) every ``every_s`` of plan time (10 ms
   by default: 1 500 solves for a 15 s plan), each sample seeded with the previous solution,
   the first one being the chosen *start configuration* (below).  Between the solved samples
   the joint path is interpolated linearly; the TCP error of that interpolation is checked at
   every midpoint (``interpolation_error``).
2. **Joint position limits** with the cell's ``joint_margin_deg``.
3. **Joint speed limits** at the plan's timing (finite differences of the joint path).
4. **Links clear of the part**: each link's capsule (:mod:`meshdmp.kinematics`) against the
   part's mesh (its AABB tree, :mod:`meshdmp._bvh`), points along the capsule's axis at most
   ``CAPSULE_SPACING`` apart; the clearance reported is a lower bound (the distance at the
   points minus the radius and half the spacing).  The tool itself is not part of this check
   (it touches the part by design; the plan's ``tool`` check covers its body).
5. **The approach from home**: a joint-space move (linear in the joint angles) from the home
   pose to the start configuration, its joint margins and its links' clearance checked at
   ``_APPROACH_SAMPLES`` points; and the home pose itself clear of the part.

The **start configuration (the arm's branch)**: a 7-DoF arm reaches a TCP pose on several
branches (the iiwa: shoulder, elbow and wrist flipped, and the elbow's swivel about the
shoulder-wrist line), and the continuous path stays on the one it starts on.  Candidates for
plan sample 0: inverse kinematics from the home pose and from the home pose flipped on each
of the arm's branches (:meth:`~meshdmp.kinematics.ArmModel.branches`, 8 for the iiwa), each
also moved along the arm's self-motion by +-1 rad
(:meth:`~meshdmp.kinematics.ArmModel.redundancy_sweep`), duplicates dropped.  Every
candidate at every spin is scored (smallest joint margin over the path) on a rough subsample
(every 500 ms, at most 30 samples), the best ``_REFINE_TOP`` again on the coarse one (every
50 ms), the spin of the best refined with its branch followed, then the full check at the best (and, if that
fails, at the next ones).  The plan reply says which: ``branch`` (``"home"``, ``"home
flipped A3-A5 + A5-A7, swivel -1.0 rad"``, ...) and ``start_deg``; a refusal names the start
configuration it was checked from.  ``branches=False`` checks only the home branch (the
start solved from the home pose).

The **free spin** of a symmetric tool about its axis: the set-point frames are turned by a
constant angle ``spin`` about their z axis (``R_k Rz(spin)``).  With ``spin=None`` and
``cell.tool.symmetric`` it is chosen for the largest joint-position margin: a coarse search
over 12 spins (30 deg apart), jointly with the start configuration (above), refined by a
local search (10, 3, 1 deg steps).  :func:`spin_orientations` applies the
chosen spin to the plan's quaternions (what is then streamed).

API::

    report = preflight(cell, "door", mesh, t, positions, orientations)   # raises on refusal
    report.spin                   # rad, the chosen spin about the tool axis
    report.branch, report.q_start # the chosen start configuration: label, (n,) rad
    report.position_margin        # (n,) rad, each joint's smallest distance to its limits
    report.speed_fraction         # (n,) peak |qdot| / speed limit per joint
    report.clearance              # m, smallest link-part clearance (lower bound)
    report.q_worst                # (n,) the joint angles at the worst sample (for drawing)
    report.to_dict()              # the plan reply's "cell" field
    quats = spin_orientations(orientations, report.spin)

Refusals raise :class:`~meshdmp.errors.UnreachableError` (reach, position margin, speed:
wire code ``unreachable``) or :class:`~meshdmp.errors.CollisionError` (a link, wire code
``collision``), naming the sample, its time, the joint or link and the margin; their
``report`` is the same dictionary as ``to_dict()`` with ``refused`` describing the failure.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numba import njit

from . import _bvh
from .cell import Cell
from .errors import CollisionError, UnreachableError
from .rotations import quat_multiply_many, quat_to_matrix_many

__all__ = ["CAPSULE_SPACING", "CLEARANCE_CAP", "CellReport", "preflight", "spin_orientations"]

#: largest gap between the points at which a link capsule is checked (m)
CAPSULE_SPACING = 0.01
#: clearances are looked for up to this far (m): a reported clearance of this is "at least"
CLEARANCE_CAP = 0.1
#: a solved sample counts as reached within these (m, rad)
REACH_POSITION = 1e-3
REACH_ANGLE = math.radians(0.5)
#: coarse spin search
_SPIN_STEP = math.radians(30.0)
_SPIN_REFINE = (math.radians(10.0), math.radians(3.0), math.radians(1.0))
_COARSE_EVERY_S = 0.05
_COARSE_MAX = 300
#: samples of the approach line from home
_APPROACH_SAMPLES = 40
#: branch search: start configurations distinct by this much (rad, any joint), the elbow
#: swivels tried from each (rad of self-motion), the rough subsample every one is scored on,
#: how many go on to the coarse one and how many to the full check
_DISTINCT = 0.2
_SWIVEL = (-1.0, 1.0)
_ROUGH_EVERY_S = 0.5
_ROUGH_MAX = 30
_REFINE_TOP = 4
_FULL_TOP = 3


def spin_orientations(orientations, spin: float) -> np.ndarray:
    """Quaternions (n, 4) ``(x, y, z, w)`` turned by ``spin`` rad about their own z axis."""
    Q = np.asarray(orientations, dtype=np.float64).reshape(-1, 4)
    if spin == 0.0:
        return Q.copy()
    qz = np.array([0.0, 0.0, math.sin(spin / 2), math.cos(spin / 2)])
    return quat_multiply_many(Q, np.broadcast_to(qz, Q.shape))


def _rz(spin: float) -> np.ndarray:
    c, s = math.cos(spin), math.sin(spin)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@njit(cache=True, nogil=True)
def _capsule_clearances(nodes, tris, order, A, B, radii, spacing, within):
    """Lower bounds of the clearance of each capsule (m, k) (segments ``A``-``B`` (m, k, 3)
    in the mesh frame): min distance of points along the axis minus radius and half the
    point spacing; ``within`` beyond the radius is the farthest distance looked at."""
    m, k = A.shape[0], A.shape[1]
    out = np.empty((m, k))
    x = np.empty(3)
    for i in range(m):
        for j in range(k):
            d = B[i, j] - A[i, j]
            length = math.sqrt(d[0] ** 2 + d[1] ** 2 + d[2] ** 2)
            n = max(1, int(math.ceil(length / spacing)))
            r = radii[j]
            best = r + within
            for s in range(n + 1):
                a = s / n
                x[0] = A[i, j, 0] + a * d[0]
                x[1] = A[i, j, 1] + a * d[1]
                x[2] = A[i, j, 2] + a * d[2]
                dist = _bvh.distance_within(nodes, tris, order, x, best)
                if dist < best:
                    best = dist
            out[i, j] = best - r - 0.5 * length / n
    return out


@dataclass
class CellReport:
    """What the pre-flight found (module docstring); ``to_dict()`` is the wire form."""

    robot: str
    part: str
    spin: float
    spin_chosen: bool
    branch: str                          # the start configuration's label ("home", ...)
    q_start: np.ndarray                  # (n,) rad, the joint path's first configuration
    samples: np.ndarray                  # (m,) plan indices solved
    t: np.ndarray                        # (m,) their times
    q: np.ndarray                        # (m, n) the joint path
    position_margin: np.ndarray          # (n,) rad
    margin_sample: np.ndarray            # (n,) plan index of each joint's smallest margin
    speed_fraction: np.ndarray           # (n,)
    speed_sample: np.ndarray             # (n,) plan index of each joint's peak speed
    clearance: float                     # m (lower bound; capped at the distance looked at)
    clearance_link: str
    clearance_sample: int
    reach_error: tuple[float, float]     # largest (m, rad) IK error at the solved samples
    interpolation_error: float           # m, largest TCP error between solved samples
    approach: dict[str, Any]
    joint_names: list[str]
    limits: dict[str, Any]
    seconds: float = 0.0
    spins_tried: list[tuple[float, float]] = field(default_factory=list)
    branches_tried: list[dict[str, Any]] = field(default_factory=list)
    starts_tried: int = 0
    refused: dict[str, Any] | None = None

    @property
    def worst_joint(self) -> int:
        """0-based index of the joint with the smallest position margin."""
        return int(np.argmin(self.position_margin))

    @property
    def q_worst(self) -> np.ndarray:
        """Joint angles at the sample of the smallest position margin."""
        i = int(np.searchsorted(self.samples, self.margin_sample[self.worst_joint]))
        return self.q[min(i, len(self.q) - 1)]

    def to_dict(self) -> dict[str, Any]:
        j = self.worst_joint
        sj = int(np.argmax(self.speed_fraction))
        dt = float(self.t[1] - self.t[0]) if len(self.t) > 1 else 0.0
        t_of = dict(zip(self.samples.tolist(), self.t.tolist()))
        return {
            "robot": self.robot, "part": self.part,
            "spin": self.spin, "spin_deg": math.degrees(self.spin),
            "spin_chosen": self.spin_chosen,
            "branch": self.branch, "start_deg": np.degrees(self.q_start).tolist(),
            "branches_tried": self.branches_tried, "starts_tried": self.starts_tried,
            "joints": [f"A{i + 1}" for i in range(len(self.joint_names))],
            "joint_names": list(self.joint_names),
            "position_margin_deg": np.degrees(self.position_margin).tolist(),
            "position_margin_min_deg": float(np.degrees(self.position_margin[j])),
            "position_margin_joint": f"A{j + 1}",
            "position_margin_sample": int(self.margin_sample[j]),
            "position_margin_t": t_of.get(int(self.margin_sample[j])),
            "speed_fraction": self.speed_fraction.tolist(),
            "speed_fraction_peak": float(self.speed_fraction[sj]),
            "speed_joint": f"A{sj + 1}",
            "speed_sample": int(self.speed_sample[sj]),
            "clearance": min(self.clearance, CLEARANCE_CAP),
            "clearance_capped": bool(self.clearance >= CLEARANCE_CAP),
            "clearance_link": self.clearance_link,
            "clearance_sample": self.clearance_sample,
            "q_worst_deg": np.degrees(self.q_worst).tolist(),
            "reach_error_mm": self.reach_error[0] * 1e3,
            "reach_error_deg": math.degrees(self.reach_error[1]),
            "interpolation_error_mm": self.interpolation_error * 1e3,
            "solved_samples": int(len(self.samples)), "solve_dt": dt,
            "approach": self.approach, "limits": self.limits,
            "spins_tried_deg": [[math.degrees(s), math.degrees(m)] for s, m in self.spins_tried],
            "seconds": self.seconds, "refused": self.refused,
        }


class _Problem:
    """The fixed inputs of one pre-flight (arm, part, targets in the base frame)."""

    def __init__(self, cell: Cell, robot: str, part: str, mesh: Any, t, positions,
                 orientations):
        self.cell, self.robot, self.part_name, self.mesh = cell, robot, part, mesh
        self.arm = cell.arm()
        self.part = cell.part(part)
        self.t = np.asarray(t, dtype=np.float64).reshape(-1)
        P = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
        Q = np.asarray(orientations, dtype=np.float64).reshape(-1, 4)
        if not (len(self.t) == len(P) == len(Q)) or len(P) == 0:
            raise ValueError(f"t (n,), positions (n, 3) and orientations (n, 4) expected, got "
                             f"{self.t.shape}, {P.shape}, {Q.shape}")
        self.positions = P
        self.P = self.part.to_base(P)
        self.R = self.part.rotation @ quat_to_matrix_many(Q)   # (n, 3, 3), base frame
        self.home = cell.home
        self.name = f"{robot} ({cell.where})"
        self.margin = cell.limits.joint_margin
        self.speed = self.arm.speed * cell.limits.speed_fraction
        self._tree = mesh.face_tree
        self.within = CLEARANCE_CAP + CAPSULE_SPACING

    def indices(self, every_s: float, maximum: int | None = None) -> np.ndarray:
        n = len(self.t)
        dt = float(np.median(np.diff(self.t))) if n > 1 else 1.0
        every = max(1, int(round(every_s / dt)))
        if maximum is not None:
            every = max(every, int(math.ceil(n / maximum)))
        idx = np.arange(0, n, every)
        if idx[-1] != n - 1:
            idx = np.append(idx, n - 1)
        return idx

    def target(self, k: int, spin: float) -> tuple[np.ndarray, np.ndarray]:
        """The TCP pose of plan sample ``k`` at ``spin`` (base frame)."""
        return self.P[k], self.R[k] @ _rz(spin)

    def starts(self, spin: float, branches: bool = True) -> list[tuple[str, np.ndarray]]:
        """Candidate start configurations for plan sample 0 at ``spin``: inverse kinematics
        from the home pose and from the home pose on each of the arm's other branches
        (:meth:`~meshdmp.kinematics.ArmModel.branches`: the iiwa's shoulder, elbow and wrist
        flipped), each also moved along the arm's self-motion (the elbow swivel) by
        ``_SWIVEL`` rad; only those that reach, distinct."""
        p, R = self.target(0, spin)
        out: list[tuple[str, np.ndarray]] = []

        def add(label: str, q: np.ndarray) -> None:
            if self.arm.margins(q).min() < 0:
                return
            if any(np.abs(q - q2).max() < _DISTINCT for _, q2 in out):
                return
            out.append((label, q))

        seeds = self.arm.branches(self.home, exact=False) if branches else [("", self.home)]
        for label, seed in seeds:
            q, e_p, e_r = self.arm.solve(p, R, seed, iterations=300)
            if e_p > REACH_POSITION or e_r > REACH_ANGLE:
                continue
            name = "home" + (f" {label}" if label else "")
            add(name, q)
            for a, qs in self.arm.redundancy_sweep(p, R, q, _SWIVEL if branches else ()):
                add(f"{name}, swivel {a:+.1f} rad", qs)
        return out

    def start_at(self, q_start: np.ndarray, spin: float) -> np.ndarray | None:
        """The start configuration of the branch of ``q_start`` at another ``spin`` (solved
        from it without the pull to mid-range); None if it misses."""
        p, R = self.target(0, spin)
        q, e_p, e_r = self.arm.solve(p, R, q_start, iterations=300, null_gain=0.0)
        if e_p > REACH_POSITION or e_r > REACH_ANGLE or self.arm.margins(q).min() < 0:
            return None
        return q

    def approach(self, q_start: np.ndarray) -> np.ndarray:
        """The joint-space move from home to ``q_start`` (``_APPROACH_SAMPLES`` samples)."""
        a = np.linspace(0.0, 1.0, _APPROACH_SAMPLES)[:, None]
        return (1 - a) * self.home + a * q_start

    def path(self, idx: np.ndarray, spin: float, q_start: np.ndarray) -> tuple[np.ndarray, ...]:
        Rs = self.R[idx] @ _rz(spin)
        return self.arm.solve_path(self.P[idx], Rs, q_start)

    def score(self, idx: np.ndarray, spin: float, q_start: np.ndarray) -> float:
        """The smallest joint-position margin (rad) along the path at ``spin`` from
        ``q_start`` and at home (the joint-space approach between them has no smaller one),
        plus 5 % of the mean of every joint's smallest margin; a path that misses a target
        scores below -1 by the fraction of samples missed."""
        Q, E_p, E_r = self.path(idx, spin, q_start)
        missed = (E_p > REACH_POSITION) | (E_r > REACH_ANGLE)
        if missed.any():
            return -1.0 - float(missed.mean())
        per_joint = np.minimum(self.arm.margins(Q).min(axis=0), self.arm.margins(self.home))
        # the smallest margin first; ties (a joint the spin cannot help) go to more room overall
        return float(per_joint.min() + 0.05 * per_joint.mean())

    def clearances(self, Q: np.ndarray) -> np.ndarray:
        """(m, L) link clearances (lower bounds) at joint angles ``Q`` (m, n)."""
        m = len(Q)
        L = len(self.arm.capsule_radii)
        A, B = np.empty((m, L, 3)), np.empty((m, L, 3))
        for i in range(m):
            A[i], B[i] = self.arm.capsules(Q[i])
        A = self.part.to_part(A.reshape(-1, 3)).reshape(m, L, 3)
        B = self.part.to_part(B.reshape(-1, 3)).reshape(m, L, 3)
        return _capsule_clearances(*self._tree, A, B,  # type: ignore[call-arg]
                                   self.arm.capsule_radii, CAPSULE_SPACING, self.within)


def _deg(x: float) -> str:
    return f"{math.degrees(x):.1f} deg"


def preflight(cell: Cell, part: str, mesh: Any, t, positions, orientations, *,
              robot: str = "robot", spin: float | None = None,
              every_s: float = 0.01, branches: bool = True) -> CellReport:
    """Check a plan against a robot cell (module docstring).

    Parameters
    ----------
    cell : Cell
    part : str
        The part's name in the cell (``[parts.NAME]``; the served mesh's name).
    mesh : meshdmp.Mesh
        The part's mesh (metres, its own frame).
    t : array, shape (n,)
    positions : array, shape (n, 3)
        Set-point positions, mesh frame.
    orientations : array, shape (n, 4)
        Set-point quaternions ``(x, y, z, w)``, tool z into the surface, mesh frame.
    robot : str
        The robot's id (for the messages).
    spin : float, optional
        Fixed spin about the tool axis (rad); None: chosen when the tool is symmetric,
        else 0.
    every_s : float
        Plan time between solved samples (s).
    branches : bool
        Search the arm's branches for the start configuration (module docstring); False:
        only the one solved from the home pose (the home branch).

    Returns
    -------
    CellReport

    Raises
    ------
    UnreachableError
        A sample out of reach, a joint inside the margin of its position limit, or over its
        speed limit (also along the approach).
    CollisionError
        A link closer to the part than ``cell.limits.clearance`` (the home pose, the approach
        or the plan).
    CellError
        The cell places no part named ``part``.
    """
    t0 = time.perf_counter()
    pr = _Problem(cell, robot, part, mesh, t, positions, orientations)
    if every_s <= 0:
        raise ValueError(f"every_s must be positive, got {every_s!r}")
    tried: list[tuple[float, float]] = []
    home_clear = pr.clearances(pr.home[None])[0]
    if home_clear.min() < cell.limits.clearance:
        j = int(np.argmin(home_clear))
        raise CollisionError(
            f"{pr.name}: the arm's home pose intersects the part {part!r}: link "
            f"{pr.arm.capsule_links[j]} is {home_clear[j] * 1e3:.1f} mm from it (clearance "
            f"{cell.limits.clearance * 1e3:g} mm required); move the part ([parts.{part}] pose) "
            "or the home pose ([robot] home_deg)",
            {"robot": robot, "part": part, "refused": {
                "what": "home", "link": pr.arm.capsule_links[j],
                "clearance": float(home_clear[j])}})
    if spin is not None or not cell.tool.symmetric:
        grid = [0.0 if spin is None else float(spin)]
        chosen = False
    else:
        grid = [-math.pi + k * _SPIN_STEP for k in range(int(round(2 * math.pi / _SPIN_STEP)))]
        chosen = True
    rough = pr.indices(_ROUGH_EVERY_S, _ROUGH_MAX)
    coarse = pr.indices(_COARSE_EVERY_S, _COARSE_MAX)
    # 1. every start configuration (branch) at every spin, on a rough subsample of the plan
    found: list[tuple[float, float, str, np.ndarray]] = []
    for s in grid:
        scored_s = [(pr.score(rough, s, q0), s, label, q0)
                    for label, q0 in pr.starts(s, branches)]
        found.extend(scored_s)
        if chosen:
            tried.append((s, max((m for m, *_ in scored_s), default=-2.0)))
    found.sort(key=lambda c: -c[0])
    # 2. the best few on the coarse subsample; the best one's spin refined locally, its
    #    start configuration followed along its branch
    fine = [(pr.score(coarse, s, q0), s, label, q0) for _, s, label, q0 in found[:_REFINE_TOP]]
    fine.sort(key=lambda c: -c[0])
    if fine and chosen:
        best_m, best_s, best_label, best_q = fine[0]
        for step in _SPIN_REFINE:
            improved = True
            while improved:
                improved = False
                for s in (best_s - step, best_s + step):
                    q0 = pr.start_at(best_q, s)
                    if q0 is None:
                        continue
                    m = pr.score(coarse, s, q0)
                    tried.append((s, m))
                    if m > best_m + 1e-9:
                        best_m, best_s, best_q, improved = m, s, q0, True
        fine[0] = (best_m, math.remainder(best_s, 2 * math.pi), best_label, best_q)
    candidates = [(s, label, q0) for _, s, label, q0 in fine[:_FULL_TOP]]
    if not candidates:
        # nothing reaches the first set-point with the margin: the home branch says why
        p0, R0 = pr.target(0, grid[0])
        candidates = [(grid[0], "home", pr.arm.solve(p0, R0, pr.home, iterations=300)[0])]
    ranked = [{"branch": label, "spin_deg": math.degrees(s), "score_deg": math.degrees(m)}
                for m, s, label, _ in fine]
    idx = pr.indices(every_s)
    first_error: Exception | None = None
    for spin_k, label, q_start in candidates:
        try:
            report = _check(pr, idx, spin_k, chosen, label, q_start)
        except (UnreachableError, CollisionError) as exc:
            if first_error is None:
                first_error = exc
            continue
        report.spins_tried = tried
        report.branches_tried = ranked
        report.starts_tried = len(found)
        report.seconds = time.perf_counter() - t0
        return report
    assert first_error is not None
    rep = getattr(first_error, "report", None)
    if isinstance(rep, dict):
        rep["branches_tried"] = ranked
        rep["starts_tried"] = len(found)
    raise first_error


def _check(pr: _Problem, idx: np.ndarray, spin: float, chosen: bool, branch: str,
           q_start: np.ndarray) -> CellReport:
    """The full check at one spin from one start configuration (raises on the first
    failure)."""
    arm, cell, part = pr.arm, pr.cell, pr.part_name
    Q, E_p, E_r = pr.path(idx, spin, q_start)
    Qa = pr.approach(Q[0])
    t = pr.t
    start_deg = np.round(np.degrees(Q[0]), 1).tolist()
    where_spin = (f", tool spin {_deg(spin)}" + (" (the best found)" if chosen else "") +
                  f", start configuration {branch} {start_deg} deg")
    move = f"move the part ([parts.{part}] pose in {cell.where})"
    base: dict[str, Any] = {"robot": pr.robot, "part": part, "spin": spin,
                            "spin_deg": math.degrees(spin), "branch": branch,
                            "start_deg": np.degrees(Q[0]).tolist()}

    def refuse(exc_type: type, message: str, hint: str = "", **what: Any) -> Exception:
        return exc_type(f"{pr.name}{where_spin}: {message}; {hint or move + ' or the path'}",
                        {**base, "refused": what})

    # reach along the plan
    missed = np.flatnonzero((E_p > REACH_POSITION) | (E_r > REACH_ANGLE))
    if missed.size:
        k = int(missed[0])
        i = int(idx[k])
        mq = arm.margins(Q[k])
        j = int(np.argmin(mq))
        raise refuse(UnreachableError,
                     f"plan sample {i} (t = {t[i]:.3f} s) at "
                     f"{np.round(pr.positions[i], 4).tolist()} (mesh frame) is out of the arm's "
                     f"reach: inverse kinematics missed by {E_p[k] * 1e3:.1f} mm, "
                     f"{math.degrees(E_r[k]):.1f} deg, with joint A{j + 1} {_deg(mq[j])} from "
                     "its limit",
                     what="reach", sample=i, t=float(t[i]), joint=f"A{j + 1}",
                     margin_deg=float(math.degrees(mq[j])), error_mm=float(E_p[k] * 1e3),
                     error_deg=float(math.degrees(E_r[k])))
    # joint position margins (plan and approach)
    M = arm.margins(Q)
    margin = M.min(axis=0)
    margin_k = M.argmin(axis=0)
    Ma = arm.margins(Qa).min(axis=0)
    j = int(np.argmin(margin))
    if margin[j] < pr.margin:
        i = int(idx[margin_k[j]])
        raise refuse(UnreachableError,
                     f"joint A{j + 1} comes within {_deg(margin[j])} of its position limit "
                     f"at plan sample {i} (t = {t[i]:.3f} s), inside the cell's margin "
                     f"(joint_margin_deg {cell.limits.joint_margin_deg:g})",
                     what="position", sample=i, t=float(t[i]), joint=f"A{j + 1}",
                     margin_deg=float(math.degrees(margin[j])))
    ja = int(np.argmin(Ma))
    if Ma[ja] < pr.margin:
        raise refuse(UnreachableError,
                     f"joint A{ja + 1} comes within {_deg(Ma[ja])} of its position limit on "
                     f"the joint-space approach from the home pose, inside the cell's margin",
                     what="position", sample=0, t=float(t[0]), joint=f"A{ja + 1}",
                     margin_deg=float(math.degrees(Ma[ja])), approach=True)
    # joint speeds at the plan's timing
    if len(idx) > 1:
        qd = np.abs(np.diff(Q, axis=0)) / np.diff(t[idx])[:, None]
        frac = qd / arm.speed
        speed_fraction = frac.max(axis=0)
        speed_k = frac.argmax(axis=0)
    else:
        speed_fraction = np.zeros(arm.n_joints)
        speed_k = np.zeros(arm.n_joints, dtype=int)
    js = int(np.argmax(speed_fraction))
    if speed_fraction[js] > cell.limits.speed_fraction + 1e-9:
        i = int(idx[speed_k[js]])
        raise refuse(UnreachableError,
                     f"joint A{js + 1} needs {math.degrees(speed_fraction[js] * arm.speed[js]):.0f}"
                     f" deg/s at plan sample {i} (t = {t[i]:.3f} s), "
                     f"{speed_fraction[js]:.2f}x its speed limit "
                     f"{math.degrees(arm.speed[js]):.0f} deg/s (allowed: "
                     f"{cell.limits.speed_fraction:g}x)",
                     hint=f"slow the plan down (a longer period, or time_scaling) or {move}",
                     what="speed", sample=i, t=float(t[i]), joint=f"A{js + 1}",
                     speed_fraction=float(speed_fraction[js]))
    # links clear of the part (plan, then approach)
    Ca = pr.clearances(Qa)
    C = pr.clearances(Q)
    for label, CC, samples in (("", C, idx),
                               ("on the joint-space approach from the home pose", Ca, None)):
        k, li = (int(v) for v in np.unravel_index(int(np.argmin(CC)), CC.shape))
        if CC[k, li] < cell.limits.clearance:
            i = 0 if samples is None else int(samples[k])
            link = arm.capsule_links[li]
            depth = CC[k, li]
            how = (f"passes {-depth * 1e3:.1f} mm into the part" if depth < 0
                   else f"comes {depth * 1e3:.1f} mm from the part")
            at = label or f"at plan sample {i} (t = {t[i]:.3f} s)"
            raise refuse(CollisionError,
                         f"link {link} {how} {at} (clearance "
                         f"{cell.limits.clearance * 1e3:g} mm required)",
                         what="collision", sample=i, t=float(t[i]), link=link,
                         clearance=float(depth), approach=samples is None)
    k, li = (int(v) for v in np.unravel_index(int(np.argmin(C)), C.shape))
    # interpolation between solved samples: TCP error at the midpoints
    interp = 0.0
    for a in range(len(idx) - 1):
        i = (int(idx[a]) + int(idx[a + 1])) // 2
        if i == idx[a]:
            continue
        w = (t[i] - t[idx[a]]) / (t[idx[a + 1]] - t[idx[a]])
        p, _ = arm.tcp((1 - w) * Q[a] + w * Q[a + 1])
        interp = max(interp, float(np.linalg.norm(p - pr.P[i])))
    p_home, _ = arm.tcp(pr.home)
    approach = {"kind": "joint", "distance": float(np.linalg.norm(pr.P[0] - p_home)),
                "start_deg": np.degrees(Q[0]).tolist(),
                "joint_move_deg": float(np.degrees(np.abs(Q[0] - pr.home).max())),
                "position_margin_min_deg": float(math.degrees(Ma.min())),
                "clearance": float(Ca.min()),
                "home_deg": np.degrees(pr.home).tolist()}
    return CellReport(
        robot=pr.robot, part=part, spin=float(spin), spin_chosen=chosen, branch=branch,
        q_start=Q[0].copy(), samples=idx,
        t=t[idx], q=Q, position_margin=margin, margin_sample=idx[margin_k],
        speed_fraction=speed_fraction, speed_sample=idx[speed_k],
        clearance=float(C[k, li]), clearance_link=arm.capsule_links[li],
        clearance_sample=int(idx[k]),
        reach_error=(float(E_p.max()), float(E_r.max())), interpolation_error=interp,
        approach=approach, joint_names=list(arm.joint_names),
        limits={"joint_margin_deg": cell.limits.joint_margin_deg,
                "speed_deg_s": np.degrees(arm.speed).tolist(),
                "speed_fraction": cell.limits.speed_fraction,
                "clearance": cell.limits.clearance,
                "lower_deg": np.degrees(arm.lower).tolist(),
                "upper_deg": np.degrees(arm.upper).tolist()})
