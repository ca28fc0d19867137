"""Robot cells on a real service (issue 19): mesh units, cell files, and the pre-flight of
plans and streams naming a robot (zenoh on 127.0.0.1, multicast scouting off, `meshdmp serve`
in a child process, the Python client)."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
import trimesh

from cell_shapes import folded_sheet_arrays
from meshdmp.client.client import Client
from meshdmp.errors import RequestRefusedError
from meshdmp.protocol import keys
from meshdmp.rotations import quat_to_matrix_many

from test_service import RunningServer

FENDER = "fender"
#: the built-in figure-8 at 5 s a cycle: at most 0.16 m/s on the fender (under the iiwa's
#: joint speeds)
PERIOD = 5.0


def folded_sheet_mm():
    """An L of sheet metal in millimetres: a floor 600 mm along +x folded up at x = 0 into a
    wall 1400 mm high (test_preflight's shape, here a mesh file)."""
    V, F = folded_sheet_arrays(600.0, 1400.0, 800.0, 50.0)
    return trimesh.Trimesh(V, F, process=False)


def fender_pose(front=0.6, yaw=0.0):
    """The fender's bounding-box centre ``front`` m in front of the base, its top 0.3 m up."""
    from meshdmp import surfaces

    mesh = surfaces.builtin(FENDER)
    lo, hi = mesh.vertices.min(0), mesh.vertices.max(0)
    c = 0.5 * (lo + hi)
    R = np.array([[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]])
    xy = np.array([front, 0.0]) - R @ c[:2]
    return [float(xy[0]), float(xy[1]), float(0.3 - hi[2]), 0.0, 0.0, yaw]


@pytest.fixture(scope="module")
def cell_server(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("cells")
    folded_sheet_mm().export(tmp / "folded.ply")
    (tmp / "robot1.toml").write_text(f"""
[robot]
model = "iiwa14"
[tool]
length = 0.12
radius = 0.02
symmetric = true
[parts.fender]
pose = {fender_pose()}
""")
    (tmp / "robot3.toml").write_text("""
[robot]
home_deg = [0, 0, 0, 0, 0, 0, 0]   # upright (the default home is inside the wall)
[parts.folded]                     # the wall 0.3 m in front of the base, the floor behind it
pose = [0.3, 0.0, 0.1, 0.0, 0.0, 0.0]
""")
    (tmp / "robot2.toml").write_text(f"""
[parts.fender]                     # 1.5 m away: out of the iiwa14's reach (0.82 m)
pose = {fender_pose(front=1.5)}
""")
    srv = RunningServer(tmp, "cell-test", meshes=[FENDER, f"folded={tmp / 'folded.ply'}"],
                        extra=["--units", "mm", "--cell", f"robot1={tmp / 'robot1.toml'}",
                               "--cell", f"robot2={tmp / 'robot2.toml'}",
                               "--cell", f"robot3={tmp / 'robot3.toml'}"]).start()
    try:
        with Client([srv.endpoint], timeout=120.0) as c:
            srv.wait(c)
            from meshdmp import load_mesh, surfaces

            fender = c.fit(FENDER, period=PERIOD)["skill"]["id"]
            # on the floor of the folded sheet, 0.35 m from the wall
            sheet = load_mesh(tmp / "folded.ply", units="mm")
            t, X = surfaces.figure8_demo(sheet, centre=sheet.project([0.35, 0.0, 0.0]),
                                         period=PERIOD, amplitude=0.05)
            folded = c.fit("folded", t, X, period=PERIOD)["skill"]["id"]
            yield srv, c, fender, folded
    finally:
        srv.stop()


def test_meshes_list_reports_file_units_and_extent(cell_server):
    _, c, _, _ = cell_server
    info = {m["name"]: m for m in c.meshes()}
    assert info["folded"]["file_units"] == "mm" and info["folded"]["units"] == "m"
    assert info["folded"]["extent"] == pytest.approx(1.4, abs=1e-9)  # the 1400 mm wall
    assert info["folded"]["warning"] is None
    assert info[FENDER]["file_units"] == "m"   # built-ins are in metres whatever --units says


def test_chosen_spin_keeps_every_joint_10_deg_inside_where_spin_zero_parks_a7(cell_server):
    """The fender along the base's x axis: the world-axis tool frame (spin 0) drives A7 to
    its limit on the home branch; at spin 0 the plan is refused on A7 or runs from a start
    configuration on another branch; the spin the planner chooses keeps every joint at least
    10 deg inside."""
    _, c, fender, _ = cell_server
    refused: dict = {}
    try:
        at0 = c.plan(FENDER, fender, duration=5.0, robot="robot1", spin=0.0).report["cell"]
    except RequestRefusedError as e:
        assert e.code == "unreachable"
        refused = e.details["cell"]["refused"]
        assert refused["joint"] == "A7" and refused["margin_deg"] < 2.0
        assert "A7" in e.server_message and "sample" in e.server_message
    else:
        # the branch search found a start configuration off the home branch for spin 0
        assert at0["branch"] != "home" and min(at0["position_margin_deg"]) >= 5.0
        refused = {"margin_deg": min(at0["position_margin_deg"]), "branch": at0["branch"]}
    plan = c.plan(FENDER, fender, duration=5.0, robot="robot1")
    cell = plan.report["cell"]
    assert cell["spin_chosen"] and cell["robot"] == "robot1"
    assert min(cell["position_margin_deg"]) >= 10.0
    assert cell["speed_fraction_peak"] < 1.0 and cell["clearance"] >= 0.01
    # the streamed orientations are the plan's turned by the chosen spin about the tool axis
    ref = c.plan(FENDER, fender, duration=5.0)
    R0, R1 = quat_to_matrix_many(ref.orientations), quat_to_matrix_many(plan.orientations)
    np.testing.assert_allclose(R1[:, :, 2], R0[:, :, 2], atol=1e-9)
    cos = np.einsum("ij,ij->i", R0[:, :, 0], R1[:, :, 0])
    np.testing.assert_allclose(cos, math.cos(cell["spin"]), atol=1e-9)
    print(f"\nspin 0: {refused}; chosen spin "
          f"{cell['spin_deg']:.1f} deg: margins {np.round(cell['position_margin_deg'], 1)} deg, "
          f"speed peak {cell['speed_fraction_peak']:.2f}, clearance {cell['clearance']:.3f} m, "
          f"pre-flight {cell['seconds']:.2f} s")


def test_out_of_reach_is_refused_by_plan_and_by_stream_start(cell_server):
    _, c, fender, _ = cell_server
    with pytest.raises(RequestRefusedError) as e:
        c.plan(FENDER, fender, duration=5.0, robot="robot2")
    assert e.value.code == "unreachable"
    ref = e.value.details["cell"]["refused"]
    assert {"sample", "t", "joint", "margin_deg"} <= set(ref)
    assert "out of the arm's reach" in e.value.server_message
    assert "[parts.fender] pose" in e.value.server_message
    # a stream to the robot's id is checked against its cell: refused, nothing published
    _refused_stream(c, FENDER, fender, "robot2", "unreachable")


def test_link_through_the_part_is_refused_by_plan_and_by_stream_start(cell_server):
    _, c, _, folded = cell_server
    with pytest.raises(RequestRefusedError) as e:
        c.plan("folded", folded, duration=5.0, robot="robot3")
    assert e.value.code == "collision"
    ref = e.value.details["cell"]["refused"]
    assert ref["what"] == "collision" and not ref["approach"]
    assert ref["link"].startswith("lbr_iiwa_link_") and ref["clearance"] < 0.01
    assert f"link {ref['link']} passes" in e.value.server_message
    assert f"plan sample {ref['sample']} (t = {ref['t']:.3f} s)" in e.value.server_message
    _refused_stream(c, "folded", folded, "robot3", "collision")


def test_stream_to_a_robot_id_runs_with_the_chosen_spin(cell_server):
    _, c, fender, _ = cell_server
    with c.open_stream("robot1") as rx:
        rep = c.start_stream(FENDER, fender, stream_id="robot1", duration=2.0)
        assert rep["cell"]["robot"] == "robot1" and rep["cell"]["spin_chosen"]
        from meshdmp.protocol import setpoints

        rx.use_header(setpoints.StreamHeader.from_dict(rep["header"]))
        report = rx.run(timeout=10.0)
    assert report.complete


def test_unknown_robot_is_not_found(cell_server):
    _, c, fender, _ = cell_server
    with pytest.raises(RequestRefusedError) as e:
        c.plan(FENDER, fender, duration=1.0, robot="robot9")
    assert e.value.code == "not_found" and "robot1, robot2, robot3" in e.value.server_message


def _refused_stream(c, mesh, skill, robot, code):
    got = []
    sub = c.session.declare_subscriber(f"{keys.PREFIX}/stream/{robot}/**",
                                       lambda s: got.append(str(s.key_expr)))
    try:
        with pytest.raises(RequestRefusedError) as e:
            c.start_stream(mesh, skill, stream_id=robot, duration=5.0)
        assert e.value.code == code
        time.sleep(1.0)
    finally:
        sub.undeclare()
    assert got == [], f"set-points published for a refused stream: {got[:3]}"


@pytest.mark.shared_meshes
def test_scanned_car_panel_in_millimetres(shared_meshes, tmp_path):
    """The scanned panel written in millimetres and served with --units mm: the meshes list
    says so and its extent is the metre file's.  Two robots: robot1's cell places the panel
    across in front of the arm with its steep end (the tool tilted up to 82 deg, pointing back
    at the base) towards the arm, robot2's turned half a turn (yaw +90 deg), 0.7 m in front.
    robot2's plan is accepted (every joint >= the cell's margin inside its limits, the branch
    and start configuration said); robot1's is refused naming sample, joint and margin (no
    start configuration on any branch reaches it there)."""
    from meshdmp import load_mesh

    src = shared_meshes / "bench" / "noether_raw_mesh.ply"
    m = load_mesh(src, repair=True)
    V = m.vertices * 1000.0
    trimesh.Trimesh(V, m.faces, process=False).export(tmp_path / "panel_mm.ply")
    lo, hi = m.vertices.min(0), m.vertices.max(0)
    c0 = 0.5 * (lo + hi)
    # across in front of the arm (its long side along the base's y axis), as the bridge's
    # default placement: the box's centre 0.6 m in front, its top 0.3 m up
    pose = [float(v) for v in (0.6 - c0[1], c0[0], 0.3 - hi[2], 0.0, 0.0, -math.pi / 2)]
    turned = [float(v) for v in (0.7 + c0[1], -c0[0], 0.3 - hi[2], 0.0, 0.0, math.pi / 2)]
    (tmp_path / "cell.toml").write_text(f"[parts.panel]\npose = {pose}\n")
    (tmp_path / "cell2.toml").write_text(f"[parts.panel]\npose = {turned}\n")
    srv = RunningServer(tmp_path, "cell-mm", meshes=[f"panel={tmp_path / 'panel_mm.ply'}"],
                        extra=["--units", "mm", "--repair",
                               "--cell", f"robot1={tmp_path / 'cell.toml'}",
                               "--cell", f"robot2={tmp_path / 'cell2.toml'}"]).start()
    try:
        with Client([srv.endpoint], timeout=120.0) as c:
            srv.wait(c)
            (info,) = c.meshes("panel")
            assert info["file_units"] == "mm" and info["warning"] is None
            assert info["extent"] == pytest.approx(float((hi - lo).max()), rel=1e-6)
            skill = c.fit("panel", period=PERIOD)["skill"]["id"]
            plan = c.plan("panel", skill, duration=5.0, robot="robot2", time_scaling=True)
            cell = plan.report["cell"]
            assert min(cell["position_margin_deg"]) >= cell["limits"]["joint_margin_deg"]
            assert cell["speed_fraction_peak"] <= 1.0 and cell["clearance"] >= 0.01
            assert cell["branch"] and len(cell["start_deg"]) == 7
            assert cell["approach"]["kind"] == "joint"
            print(f"\nscanned panel (mm), turned: spin {cell['spin_deg']:.1f} deg, branch "
                  f"{cell['branch']!r}, margins {np.round(cell['position_margin_deg'], 1)} deg, "
                  f"speed peak {cell['speed_fraction_peak']:.2f}, clearance "
                  f"{cell['clearance']:.3f} m, time scaling "
                  f"{(plan.report.get('time_scaling') or {}).get('factor', 1.0):.3g}x, "
                  f"pre-flight {cell['seconds']:.2f} s")
            with pytest.raises(RequestRefusedError) as e:
                c.plan("panel", skill, duration=5.0, robot="robot1", time_scaling=True)
            assert e.value.code == "unreachable", e.value
            ref = e.value.details["cell"]["refused"]
            assert {"sample", "t", "joint", "margin_deg"} <= set(ref), ref
            assert "start configuration" in e.value.server_message
            print(f"scanned panel (mm), steep end towards the arm: refused: "
                  f"{e.value.server_message}")
    finally:
        srv.stop()
