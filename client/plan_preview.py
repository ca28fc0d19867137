"""What the operator's page shows of a plan, without the page: the path's colours, the
speeds they are judged by, the bridge's verdict and the preview's text.

The legend (:func:`path_colours`): boundary hits red, tool gouging or collision magenta,
speed against the bridge's limits green at rest, yellow at the limit, orange beyond. The
limits are the bridge's, judged per 1 kHz set-point (:func:`step_limits` scales the per-step
jumps to a coarser preview).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from meshdmp.limits import MotionLimits, motion_peaks
from meshdmp.rotations import angular_speed_many

__all__ = [
    "MAX_SEGMENTS",
    "cell_summary",
    "gouging_samples",
    "limits_verdict",
    "path_colours",
    "path_segments",
    "plan_speeds",
    "preview_text",
    "step_limits",
]

#: a previewed path is drawn with at most this many segments
MAX_SEGMENTS = 3000

_GREEN = np.array([40, 170, 80])
_YELLOW = np.array([235, 200, 40])
_ORANGE = np.array([245, 120, 20])
_RED = np.array([220, 30, 30])
_MAGENTA = np.array([200, 40, 200])


def cell_summary(cell: Mapping[str, Any]) -> str:
    """One line of a plan's robot-cell margins (the plan reply's ``cell``, protocol/README.md
    "Robot cells")."""
    margins = ", ".join(f"{j} {m:.0f}" for j, m in zip(cell["joints"],
                                                        cell["position_margin_deg"]))
    t = cell.get("position_margin_t")
    at = f" at t = {t:.2f} s" if t is not None else ""
    return (f"robot {cell['robot']}: tool spin {cell['spin_deg']:.0f} deg"
            f"{' (chosen)' if cell.get('spin_chosen') else ''}; smallest joint margin "
            f"{cell['position_margin_min_deg']:.1f} deg ({cell['position_margin_joint']}{at}); "
            f"margins {margins} deg; joint speed peak {cell['speed_fraction_peak']:.0%} of "
            f"{cell['speed_joint']}'s limit; link clearance "
            f"{'>= ' if cell.get('clearance_capped') else ''}{cell['clearance'] * 1e3:.0f} mm "
            f"({cell['clearance_link']})")


def path_colours(speed: np.ndarray, angular_speed: np.ndarray, hit_boundary: np.ndarray,
                 gouging: np.ndarray, max_speed: float, max_angular_speed: float) -> np.ndarray:
    """RGB (uint8) per sample: the legend of the module docstring.

    Parameters
    ----------
    speed, angular_speed : ndarray, shape (n,)
        m/s and rad/s along the plan.
    hit_boundary, gouging : ndarray of bool, shape (n,)
    max_speed, max_angular_speed : float
        The bridge's limits (m/s, rad/s).

    Returns
    -------
    ndarray of uint8, shape (n, 3)
    """
    frac = np.maximum(speed / max_speed, angular_speed / max_angular_speed)
    a = np.clip(frac, 0.0, 1.0)[:, None]
    rgb = (1 - a) * _GREEN + a * _YELLOW
    rgb[frac > 1.0] = _ORANGE
    rgb[gouging] = _MAGENTA
    rgb[hit_boundary] = _RED
    return rgb.astype(np.uint8)


def plan_speeds(traj: Any) -> tuple[np.ndarray, np.ndarray]:
    """Linear (m/s, from the velocities) and angular speed (rad/s, from the set-point
    quaternions; zeros without them) per sample of a plan, shapes (n,)."""
    speed = np.linalg.norm(traj.velocities, axis=1)
    ang = np.zeros(len(speed))
    if traj.orientations is not None and len(speed) > 1:
        step = angular_speed_many(traj.orientations[:-1], traj.orientations[1:], traj.dt)
        ang[1:] = step
        ang[0] = step[0]
    return speed, ang


def gouging_samples(traj: Any) -> np.ndarray:
    """Samples (bool, shape (n,)) near a gouging or colliding sample the plan's tool
    clearance reports (within the check's stride ``every``)."""
    gouging = np.zeros(len(traj), bool)
    clearance = traj.clearance or {}
    every = int((clearance.get("tool") or {}).get("every", 10) or 10)
    for i in list(clearance.get("first_gouging") or []) + list(
            clearance.get("first_collisions") or []):
        gouging[max(0, i - every):i + every] = True
    return gouging


def path_segments(traj: Any, rgb: np.ndarray, lift: float) -> tuple[np.ndarray, np.ndarray]:
    """At most :data:`MAX_SEGMENTS` line segments along the plan, ``lift`` m off the surface
    (along the normals): positions (float32, shape (k, 2, 3)) and each segment's colour
    (its first sample's, shape (k, 2, 3))."""
    n = len(traj)
    idx = np.unique(np.linspace(0, n - 1, min(n, MAX_SEGMENTS + 1)).astype(int))
    P = traj.positions[idx] + traj.normals[idx] * lift
    seg = np.stack([P[:-1], P[1:]], axis=1)
    col = np.stack([rgb[idx[:-1]], rgb[idx[:-1]]], axis=1)
    return seg.astype(np.float32), col


def step_limits(dt: float) -> dict[str, float]:
    """The bridge's default per-set-point jumps (:class:`~meshdmp.limits.MotionLimits`),
    scaled from its 1 kHz set-points to samples ``dt`` s apart."""
    d = MotionLimits()
    k = dt / 0.001
    return {"max_jump": d.max_jump * k, "max_angle_jump": d.max_angle_jump * k}


def limits_verdict(traj: Any, vmax: float, wmax: float) -> str:
    """What the bridge's limits (:class:`meshdmp.limits.MotionLimits`, the bridge's own
    check) say of a plan at 1 kHz: "" if it fits, else the limits it exceeds and the
    slow-down that would fit."""
    if traj.orientations is None or len(traj) < 2:
        return ""
    limits = MotionLimits(max_speed=vmax, max_angular_speed=wmax, **step_limits(traj.dt))
    peaks = motion_peaks(traj.t, traj.positions, traj.orientations, traj.velocities)
    bad = limits.violations(peaks)
    if not bad:
        return ""
    return ("; ".join(v.describe() for v in bad)
            + f"; slowing down by x{limits.time_scale(peaks):.2f} (the cycle period) fits")


def preview_text(traj: Any, speed: np.ndarray, ang: np.ndarray, vmax: float, wmax: float,
                 refused: Any = None) -> str:
    """The preview's markdown: the verdict first (refused and drawn anyway, over the
    bridge's limits ``vmax`` m/s / ``wmax`` rad/s, or OK), then samples, peaks, boundary
    hits, tool clearance, the robot cell's margins and any slow-down."""
    n = len(traj)
    clearance = traj.clearance or {}
    lines = [f"{n} samples over {traj.t[-1]:.2f} s (dt {traj.dt:g} s) by {traj.server}",
             f"peak speed {speed.max():.3g} m/s (bridge limit {vmax:g})",
             f"peak angular speed {ang.max():.3g} rad/s (bridge limit {wmax:g})",
             f"boundary hits: {int(traj.hit_boundary.sum())} samples"]
    if clearance:
        lines.append(f"tool clearance: {clearance.get('n_gouging', 0)} gouging, "
                     f"{clearance.get('n_collisions', 0)} colliding of "
                     f"{clearance.get('n_checked', 0)} checked samples")
    cell = (traj.report or {}).get("cell")
    if cell:
        lines.append(cell_summary(cell))
    verdict = limits_verdict(traj, vmax, wmax)
    scaled = (traj.report or {}).get("time_scaling")
    if scaled:
        lines.append(f"slowed down: {scaled.get('what') or scaled}")
    if refused is not None:
        lines.insert(0, f"**Refused** ({refused.code}): {refused.server_message} — drawn "
                     "anyway: gouging magenta, over the limits orange")
    elif verdict:
        lines.insert(0, "**The bridge would refuse this** (orange): " + verdict)
    else:
        lines.insert(0, "**Plan OK** within the bridge's limits")
    return "  \n".join(lines)
