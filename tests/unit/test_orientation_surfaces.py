"""Tool orientation along real rollouts (issue 13): periodic on the panel, no faster than the
smooth surface requires on the analytic built-in surfaces, gentle on the scanned car panel."""

from __future__ import annotations

import math

import numpy as np
import pytest

from meshdmp import MeshDMP, surfaces
from meshdmp.limits import motion_peaks
from meshdmp.orientation import tool_orientation
from meshdmp.rotations import quat_angle_many, quat_to_matrix_many
from meshdmp.protocol.messages import DEFAULT_MAX_TOOL_CURVATURE

DT = 1e-3
CUTOFF = 5.0
TAU = 1 / (2 * math.pi * CUTOFF)


def _panel_demo(kind: str, period: float):
    m = surfaces.builtin("panel")
    if kind == "figure8":
        t, X = surfaces.figure8_demo(m, period=period)
    else:  # the paper's ellipse, ratio 4, lifted like the figure-8
        t = np.arange(0.0, period, DT)
        uv = surfaces.ellipse(t, period, 1.0, 4.0)
        k = surfaces.PANEL_SCALE
        X = k * np.column_stack([uv, surfaces.paper_function(uv[:, 0], uv[:, 1])])
    return m, t, X


def _orient(m, tr, warm_up=0, **kw):
    N = m.smooth_normals(tr.faces, tr.bary)
    return tool_orientation(tr.positions, N, DT, cutoff_hz=CUTOFF, warm_up=warm_up, **kw)


def _twist_about_tool_axis(q1, q2):
    """Rotation of q2 relative to q1 about q1's tool z axis (rad), per row."""
    R1, R2 = quat_to_matrix_many(q1), quat_to_matrix_many(q2)
    rel = np.einsum("kji,kjl->kil", R1, R2)  # R1^T R2, body frame of q1
    from scipy.spatial.transform import Rotation

    return np.abs(Rotation.from_matrix(rel).as_rotvec()[:, 2])


@pytest.mark.parametrize("kind", ["figure8", "ellipse"])
def test_thirty_cycles_on_the_panel_come_back_with_no_twist(kind):
    m, t, X = _panel_demo(kind, 2.0)
    skill = MeshDMP().fit(m, t, X)
    n1 = int(round(skill.period_ / DT))
    tr = skill.rollout(m, duration=30 * skill.period_, dt=DT)
    res = _orient(m, tr, warm_up=n1)
    q = res.quaternions
    c1 = np.arange(n1)
    c30 = c1 + 29 * n1
    twist = _twist_about_tool_axis(q[c1], q[c30])
    pose = quat_angle_many(q[c1], q[c30])
    # the rollout's first cycle is itself a transient (up to 1.6e-4 m on the figure-8 over its
    # first 20 ms, 1e-6 m until 1.5 s): cycle 1's pose is compared where the positions
    # return to 1e-6 m; from cycle 2 on the positions repeat and so must the whole pose
    back = np.linalg.norm(tr.positions[c1] - tr.positions[c30], axis=1) < 1e-6
    assert back.sum() > n1 / 4
    per = max(quat_angle_many(q[c1 + i * n1], q[c1 + (i + 1) * n1]).max()
              for i in range(1, 29))
    print(f"\n{kind}: cycle 30 vs 1: twist about the tool axis {np.degrees(twist.max()):.2e} "
          f"deg; pose {pose[back].max():.2e} rad where the positions return "
          f"({int(back.sum())} of {n1} samples; {pose.max():.2e} rad over all); every cycle "
          f"vs the next: {per:.2e} rad")
    assert np.degrees(twist.max()) <= 0.1
    assert pose[back].max() <= 1e-3 and per <= 1e-3
    # z axis into the surface: the tool follows the smooth normal up to the filter lag
    assert np.median(res.axis_error) < math.radians(10)


def _analytic_normals(name: str, P: np.ndarray) -> np.ndarray:
    if name == "plane":
        return np.tile([0.0, 0.0, 1.0], (len(P), 1))
    if name == "cylinder":
        n = P * [1.0, 1.0, 0.0]
    elif name == "sphere":
        n = P.copy()
    else:  # z = k f(x / k, y / k): the slopes are f's at (x / k, y / k)
        k = surfaces.PANEL_SCALE if name == "panel" else 1.0
        x, y = P[:, 0] / k, P[:, 1] / k
        e1, e2 = np.exp(-((x - 1) ** 2) * y**2), np.exp(-((x + 1) ** 2) * y**2)
        fx = -2 * (x - 1) * y**2 * e1 + (x + 1) * y**2 * e2
        fy = -2 * (x - 1) ** 2 * y * e1 + (x + 1) ** 2 * y * e2
        n = np.column_stack([-fx, -fy, np.ones_like(x)])
    return n / np.linalg.norm(n, axis=1, keepdims=True)


@pytest.mark.parametrize("name, period", [("plane", 2.0), ("cylinder", 2.0), ("sphere", 2.0),
                                          ("paper_surface", 2.0), ("panel", 2.0),
                                          ("panel", 8.0)])
def test_tool_turns_no_faster_than_the_smooth_surface_requires(name, period):
    """Tool angular speed <= 1.5 x the rate of the analytic normal along the same positions
    (|dn/dt|, i.e. speed x the surface's normal-turn per metre), taken as the largest over
    the filter's memory (5 tau) before each sample."""
    m = surfaces.builtin(name)
    t, X = surfaces.figure8_demo(m, period=period)
    skill = MeshDMP().fit(m, t, X)
    tr = skill.rollout(m, duration=skill.period_, dt=DT)
    res = _orient(m, tr, max_curvature=DEFAULT_MAX_TOOL_CURVATURE)  # as the server plans
    q = res.quaternions
    tool_rate = quat_angle_many(q[1:], q[:-1]) / DT
    Na = _analytic_normals(name, tr.positions)
    need = np.arctan2(np.linalg.norm(np.cross(Na[1:], Na[:-1]), axis=1),
                      np.sum(Na[1:] * Na[:-1], axis=1)) / DT
    w = int(round(5 * TAU / DT))
    need_window = np.array([need[max(0, k - w):k + 1].max() for k in range(len(need))])
    ratio = tool_rate / np.maximum(need_window, 1e-9)
    worst = int(np.argmax(tool_rate - 1.5 * need_window))
    speed = float(np.linalg.norm(tr.velocities, axis=1).max())
    print(f"\n{name} (period {period} s, peak {speed:.2f} m/s): tool peak {tool_rate.max():.3f} "
          f"rad/s, surface needs {need.max():.3f} rad/s; worst ratio to the windowed need "
          f"{ratio[need_window > 1e-6].max() if (need_window > 1e-6).any() else 0:.3f}")
    if name == "plane":
        assert tool_rate.max() < 1e-9  # a flat part never turns the tool
    assert (tool_rate <= 1.5 * need_window + 1e-6).all(), (
        f"sample {worst}: tool {tool_rate[worst]:.3f} rad/s, surface {need_window[worst]:.3f}")
    assert not res.limited.any()  # the plan's turn limiter stays off on smooth surfaces


def test_panel_periodic_motion_peaks_are_reported_consistently():
    m, t, X = _panel_demo("figure8", 8.0)
    skill = MeshDMP().fit(m, t, X)
    tr = skill.rollout(m, duration=skill.period_, dt=DT)
    res = _orient(m, tr)
    pk = motion_peaks(tr.t, tr.positions, res.quaternions, tr.velocities)
    step = quat_angle_many(res.quaternions[1:], res.quaternions[:-1])
    assert pk.angle_step.value == pytest.approx(step.max(), rel=1e-6)
    assert pk.angular_speed.value == pytest.approx(step.max() / DT, rel=1e-6)


@pytest.fixture(scope="module")
def car_panel(shared_meshes):
    from meshdmp import load_mesh

    return load_mesh(shared_meshes / "bench" / "noether_raw_mesh.ply", repair=True)


@pytest.mark.parametrize("period", [4.7, 2.35])
def test_no_millisecond_step_turns_the_tool_over_half_a_degree_on_the_car_panel(car_panel,
                                                                               period):
    from scipy.spatial import cKDTree

    m = car_panel
    # a figure-8 (0.08 m) around the vertex farthest from the scan's holes and border:
    # 0.15 m/s peak at 4.7 s, 0.3 m/s at 2.35 s
    B = np.unique(m.boundary_edges)
    d, _ = cKDTree(m.vertices[B]).query(m.vertices)
    centre = m.vertices[int(np.argmax(d))]
    t, X = surfaces.figure8_demo(m, centre=centre, period=period, amplitude=0.08)
    skill = MeshDMP().fit(m, t, X)
    tr = skill.rollout(m, duration=skill.period_, dt=DT)
    res = _orient(m, tr, max_curvature=100.0)
    step = np.degrees(quat_angle_many(res.quaternions[1:], res.quaternions[:-1]))
    face = tool_orientation(tr.positions, tr.normals, DT, cutoff_hz=None)
    raw = np.degrees(quat_angle_many(face.quaternions[1:], face.quaternions[:-1]))
    speed = float(np.linalg.norm(tr.velocities, axis=1).max())
    print(f"\ncar panel, {speed:.2f} m/s: largest 1 ms tool turn {step.max():.3f} deg "
          f"(raw face normals, unfiltered: {raw.max():.2f} deg); limiter held "
          f"{int(res.limited.sum())} samples")
    assert step.max() <= 0.5


def test_vertex_normals_are_angle_weighted_and_the_field_is_continuous():
    from meshdmp import Mesh

    # a cube corner whose three faces are split into triangles differently (1, 2 and 3
    # triangles at the corner): angle weighting gives (1, 1, 1)/sqrt 3 whatever the split
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0], [0, 1, 1], [1, 0, 1],
                  [0.5, 0, 1]], float)
    F = np.array([[0, 2, 4], [0, 4, 1],          # z = 0 face: two triangles at the corner
                  [0, 3, 5], [0, 5, 2],          # x = 0 face: two triangles
                  [0, 1, 6], [0, 6, 7], [0, 7, 3]])  # y = 0 face: three triangles
    m = Mesh(V, F, name="corner")
    n0 = m.vertex_normals[0]
    np.testing.assert_allclose(np.abs(n0), np.full(3, 1 / math.sqrt(3)), atol=1e-12)
    # a sphere: vertex normals radial, the interpolated field within the faces too
    s = surfaces.builtin("sphere")
    np.testing.assert_allclose(s.vertex_normals, s.vertices, atol=2e-3)
    rng = np.random.default_rng(2235)
    faces = rng.integers(0, len(s.faces), 500)
    bary = rng.dirichlet([1.0, 1.0, 1.0], 500)
    P = np.einsum("kj,kji->ki", bary, s.vertices[s.faces[faces]])
    N = s.smooth_normals(faces, bary)
    err = np.arccos(np.clip(np.sum(N * P / np.linalg.norm(P, axis=1, keepdims=True), 1), -1, 1))
    face_err = np.arccos(np.clip(np.sum(s.face_normals[faces] * P / np.linalg.norm(
        P, axis=1, keepdims=True), 1), -1, 1))
    assert err.max() < 2e-3 and err.max() < face_err.max() / 5  # smooth beats the facets
    # continuity: at a shared edge both faces give the same normal
    f = 0
    g = int(s.adjacency[f, 0])  # across the edge opposite local vertex 0: (v1, v2)
    v1, v2 = s.faces[f, 1], s.faces[f, 2]
    bf = np.zeros(3)
    bf[1], bf[2] = 0.3, 0.7
    bg = np.zeros(3)
    bg[list(s.faces[g]).index(v1)], bg[list(s.faces[g]).index(v2)] = 0.3, 0.7
    np.testing.assert_allclose(s.smooth_normals([f], [bf]), s.smooth_normals([g], [bg]),
                               atol=1e-15)
    # a plane: exactly the plane's normal
    p = surfaces.builtin("plane")
    np.testing.assert_allclose(p.vertex_normals, np.tile([0, 0, 1.0], (len(p.vertices), 1)),
                               atol=1e-15)
