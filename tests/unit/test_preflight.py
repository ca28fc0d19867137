"""meshdmp.preflight: a plan checked against a robot cell (reach as one joint path, position
margins, speeds, link clearance, approach from home, the tool's free spin)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cell_shapes import folded_sheet_arrays
from meshdmp import Mesh, surfaces
from meshdmp.cell import parse_cell
from meshdmp.errors import CollisionError, UnreachableError
from meshdmp.orientation import tool_orientation
from meshdmp.preflight import preflight, spin_orientations
from meshdmp.rotations import quat_to_matrix_many

DT = 0.001


def circle_plan(centre, radius=0.05, duration=2.0, period=2.0):
    """A circle on a flat part (z = 0 in its frame), tool z into it."""
    t = np.arange(0.0, duration, DT)
    a = 2 * np.pi * t / period
    P = np.column_stack([centre[0] + radius * np.cos(a), centre[1] + radius * np.sin(a),
                         np.zeros_like(a)])
    normals = np.broadcast_to([0.0, 0.0, 1.0], P.shape)
    return t, P, tool_orientation(P, normals, DT).quaternions


def sheet(size=0.6, n=13):
    """A flat square sheet of side ``size`` at z = 0, centred on the origin."""
    u = np.linspace(-size / 2, size / 2, n)
    X, Y = np.meshgrid(u, u, indexing="ij")
    V = np.column_stack([X.ravel(), Y.ravel(), np.zeros(n * n)])
    F = [[i * n + j, (i + 1) * n + j, i * n + j + 1] for i in range(n - 1) for j in range(n - 1)]
    F += [[(i + 1) * n + j, (i + 1) * n + j + 1, i * n + j + 1]
          for i in range(n - 1) for j in range(n - 1)]
    return Mesh(V, np.array(F), name="sheet")


def folded_sheet():
    """An L: a floor along +x (z = 0, x in [0, 0.6]) folded up into a wall 1.4 m high at x = 0."""
    V, F = folded_sheet_arrays()
    return Mesh(V, F, name="folded")


def cell_with(pose, **limits):
    return parse_cell({"parts": {"part": {"pose": list(pose)}}, "limits": limits},
                      path="cell.toml")


@pytest.fixture(scope="module")
def flat():
    return sheet()


def test_reachable_plan_reports_margins(flat):
    cell = cell_with([0.6, 0.0, 0.15, 0, 0, 0])
    t, P, Q = circle_plan([0.0, 0.0])
    r = preflight(cell, "part", flat, t, P, Q, robot="robot1", spin=0.0)
    d = r.to_dict()
    assert d["robot"] == "robot1" and d["spin"] == 0.0 and not d["spin_chosen"]
    assert len(d["position_margin_deg"]) == 7 and d["position_margin_min_deg"] > 5
    assert 0 < d["speed_fraction_peak"] < 1
    assert d["reach_error_mm"] < 1.0 and d["interpolation_error_mm"] < 1.0
    assert d["clearance"] > 0.01 and d["solved_samples"] == 201   # every 10 ms + the last
    # the joint path is continuous and its TCP is on the plan
    assert np.abs(np.diff(r.q, axis=0)).max() < 0.05
    arm = cell.arm()
    p, R = arm.tcp(r.q[50])
    np.testing.assert_allclose(p, cell.part("part").to_base(P[r.samples[50]]), atol=1e-3)
    assert R[:, 2] @ [0, 0, -1.0] > math.cos(math.radians(1))   # tool z into the part


def test_spin_orientations_turn_about_the_tool_axis():
    _, _, Q = circle_plan([0.0, 0.0], duration=0.1)
    S = spin_orientations(Q, 0.7)
    R0, R1 = quat_to_matrix_many(Q), quat_to_matrix_many(S)
    np.testing.assert_allclose(R1[:, :, 2], R0[:, :, 2], atol=1e-12)
    cos = np.einsum("ij,ij->i", R0[:, :, 0], R1[:, :, 0])
    np.testing.assert_allclose(cos, math.cos(0.7), atol=1e-12)


def test_chosen_spin_is_at_least_as_good_as_none(flat):
    """The search's spin keeps the smallest joint margin at least that of spin 0, and the plan
    says which one it chose."""
    cell = cell_with([0.55, 0.25, 0.15, 0, 0, 2.2])
    t, P, Q = circle_plan([0.0, 0.0])
    r0 = preflight(cell, "part", flat, t, P, Q, spin=0.0)
    r = preflight(cell, "part", flat, t, P, Q)
    assert r.spin_chosen and -math.pi <= r.spin <= math.pi
    assert r.position_margin.min() >= r0.position_margin.min() - 1e-3
    assert len(r.spins_tried) >= 12


def test_out_of_reach_is_refused_naming_sample_joint_and_margin(flat):
    cell = cell_with([1.3, 0.0, 0.1, 0, 0, 0])
    t, P, Q = circle_plan([0.0, 0.0])
    with pytest.raises(UnreachableError) as e:
        preflight(cell, "part", flat, t, P, Q, robot="robot1", spin=0.0)
    text = str(e.value)
    assert "robot1 (cell.toml)" in text and "out of the arm's reach" in text
    assert "sample 0 (t = 0.000 s)" in text and "joint A" in text and "from its limit" in text
    assert "[parts.part] pose" in text
    ref = e.value.report["refused"]
    assert ref["what"] in ("reach", "approach") and "sample" in ref


def test_joint_margin_refusal_names_the_joint(flat):
    """A cell that asks for more margin than the arm has there is refused on that joint."""
    cell = cell_with([0.6, 0.0, 0.15, 0, 0, 0], joint_margin_deg=60.0)
    t, P, Q = circle_plan([0.0, 0.0])
    r = preflight(cell_with([0.6, 0.0, 0.15, 0, 0, 0]), "part", flat, t, P, Q, spin=0.0)
    with pytest.raises(UnreachableError) as e:
        preflight(cell, "part", flat, t, P, Q, spin=0.0)
    j = int(np.argmin(r.position_margin))
    ref = e.value.report["refused"]
    assert ref["what"] == "position" and ref["joint"] == f"A{j + 1}"
    assert ref["margin_deg"] == pytest.approx(math.degrees(r.position_margin[j]), abs=0.5)
    assert f"joint A{j + 1} comes within" in str(e.value)


def test_joint_speed_refusal(flat):
    cell = cell_with([0.6, 0.0, 0.15, 0, 0, 0])
    t, P, Q = circle_plan([0.0, 0.0], duration=0.6, period=0.3)  # 1 m/s
    with pytest.raises(UnreachableError) as e:
        preflight(cell, "part", flat, t, P, Q, spin=0.0)
    ref = e.value.report["refused"]
    assert ref["what"] == "speed" and ref["speed_fraction"] > 1.0
    assert "its speed limit" in str(e.value)


def test_link_through_the_part_is_a_collision():
    """A wall between the robot and the pattern: the plan on the floor is within reach, but
    the arm's links pass through the wall."""
    mesh = folded_sheet()
    # the wall at x = 0.3 m, 1.4 m high; the arm's home upright (the default home, bent
    # forward, is itself in the wall: test_part_through_the_home_pose_is_a_collision)
    cell = parse_cell({"robot": {"home_deg": [0, 0, 0, 0, 0, 0, 0]},
                       "parts": {"part": {"pose": [0.3, 0.0, 0.1, 0, 0, 0]}}}, path="cell.toml")
    t, P, Q = circle_plan([0.3, 0.0])            # the circle 0.6 m in front of the base
    with pytest.raises(CollisionError) as e:
        preflight(cell, "part", mesh, t, P, Q, robot="robot1", spin=0.0)
    ref = e.value.report["refused"]
    assert ref["what"] == "collision" and not ref["approach"]
    assert ref["link"].startswith("lbr_iiwa_link_") and ref["clearance"] < 0.01
    assert f"link {ref['link']} passes" in str(e.value)
    assert f"plan sample {ref['sample']} (t = {ref['t']:.3f} s)" in str(e.value)


def test_part_through_the_home_pose_is_a_collision(flat):
    cell = cell_with([0.3, 0.0, 0.4, 0, 0, 0])   # a sheet cutting through the arm at home
    t, P, Q = circle_plan([0.0, 0.0])
    with pytest.raises(CollisionError, match="home pose intersects the part"):
        preflight(cell, "part", flat, t, P, Q, spin=0.0)


def test_fixed_spin_when_the_tool_is_not_symmetric(flat):
    cell = parse_cell({"tool": {"symmetric": False},
                       "parts": {"part": {"pose": [0.6, 0.0, 0.15, 0, 0, 0]}}})
    t, P, Q = circle_plan([0.0, 0.0], duration=0.5)
    r = preflight(cell, "part", flat, t, P, Q)
    assert r.spin == 0.0 and not r.spin_chosen and r.spins_tried == []


def test_fender_plan_in_reach():
    """The built-in fender's figure-8 plan placed across in front of the robot (the bridge's
    default placement: its long side along the base's y axis) passes."""
    mesh = surfaces.builtin("fender")
    t, X = surfaces.figure8_demo(mesh, period=5.0)   # at most 0.16 m/s
    normals = mesh.smooth_normals(*mesh.project_many(X)[:2])
    Q = tool_orientation(X, normals, DT).quaternions
    lo, hi = mesh.vertices.min(0), mesh.vertices.max(0)
    c = 0.5 * (lo + hi)
    cell = cell_with([0.6 - c[1], c[0], 0.3 - hi[2], 0, 0, -math.pi / 2])
    r = preflight(cell, "part", mesh, t, X, Q)
    assert r.position_margin.min() > math.radians(5) and r.clearance > 0.01


def test_another_branch_runs_where_the_home_branch_parks_a7(flat):
    """A home pose with A3 turned to 160 deg: the joint path seeded from it drives A7 inside
    its margin (refused with branches=False, as the pre-flight did before); the branch search
    starts on another branch (the elbow and wrist flipped), keeps every joint >= 10 deg inside
    its limits, and the joint-space approach from home to that start is checked."""
    cell = parse_cell({"robot": {"home_deg": [0, 30, 160, -90, 0, 60, 0]},
                       "parts": {"part": {"pose": [0.6, 0.0, 0.15, 0, 0, 0]}}}, path="cell.toml")
    t, P, Q = circle_plan([0.0, 0.0], radius=0.1)
    with pytest.raises(UnreachableError) as e:
        preflight(cell, "part", flat, t, P, Q, spin=0.0, branches=False)
    ref = e.value.report["refused"]
    assert ref["what"] == "position" and ref["joint"] == "A7" and ref["margin_deg"] < 5.0
    assert "start configuration home [" in str(e.value)
    r = preflight(cell, "part", flat, t, P, Q, spin=0.0)
    assert r.branch != "home" and "flipped" in r.branch
    assert r.position_margin.min() >= math.radians(10.0)
    d = r.to_dict()
    assert d["branch"] == r.branch and d["approach"]["kind"] == "joint"
    np.testing.assert_allclose(d["start_deg"], np.degrees(r.q[0]))
    assert d["approach"]["clearance"] >= cell.limits.clearance
    # the start configuration is on the plan's first set-point, on another branch than home's
    arm = cell.arm()
    p, _ = arm.tcp(r.q_start)
    np.testing.assert_allclose(p, cell.part("part").to_base(P[0]), atol=1e-3)
    assert np.sign(r.q_start[3]) != np.sign(cell.home[3]) or \
        np.sign(r.q_start[5]) != np.sign(cell.home[5])


def test_branch_flips_keep_the_tcp_pose():
    """The iiwa's shoulder, elbow and wrist flips (q_i + pi, -q_i+1, q_i+2 + pi) are exact."""
    from meshdmp.kinematics import ArmModel

    arm = ArmModel.load("iiwa14", tool_length=0.12)
    assert arm.branch_flips == [0, 2, 4]
    q = np.radians([20, 40, -30, -80, 25, 60, -40])
    p0, R0 = arm.tcp(q)
    found = arm.branches(q)
    assert len(found) == 8
    for label, f in found:
        p, R = arm.tcp(f)
        np.testing.assert_allclose(p, p0, atol=1e-9)
        np.testing.assert_allclose(R, R0, atol=1e-9)
        assert np.all(f >= arm.lower) and np.all(f <= arm.upper), label
    # the self-motion keeps the pose and moves the elbow
    for a, qs in arm.redundancy_sweep(p0, R0, q, (-0.6, 0.6)):
        p, R = arm.tcp(qs)
        assert np.linalg.norm(p - p0) < 1e-4 and np.abs(qs - q).max() > 0.1, a
