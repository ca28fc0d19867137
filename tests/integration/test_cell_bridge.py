"""Issue 19's robot-side acceptance: the scanned car panel in millimetres, a robot cell, the real
server and bridge on real zenoh sessions, the pybullet iiwa14.

* the panel (``../shared/meshes/bench/noether_raw_mesh.ply``, repaired) written in millimetres
  by the test, served with ``--units mm`` and ``--cell robot1=cell.toml``; the cell places the
  ellipse's patch 0.6 m in front of the arm; ``meshdmp bridge robot1 --cell cell.toml --mesh
  panel=FILE --units mm`` (a separate process, the bridge's default limits) plays 15 s of the
  fender-like ellipse (ratio 4, 2.5 s): 0 joint-limit violations, the force within 10 N +- 30 %
  for >= 95 % of the contact time, the simulation >= 1x real time;
* the same panel subdivided to 231k faces: the simulation stays >= 1x real time (5 s);
* a bridge whose own cell puts the part out of reach, and one whose cell puts the part through
  the arm, refuse the stream at its start (the server, with its own cell, streamed it): the
  message names the sample / link and the margin, and the arm never moves.

Real time: simulated seconds per CPU second of the thread running the arm's physics and
control (:attr:`~meshdmp.client.robot.iiwa_tracking.IiwaTracking.cpu_seconds`), printed beside the wall
figure: the machine is shared, the wall time includes the waits for a core.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import trimesh

from meshdmp import Mesh, load_mesh, surfaces
from meshdmp.server.process import free_port, start_server_process, stop_server_process, wait_for_server
from meshdmp.experiment import fender_point
from meshdmp.cell import load_cell
from meshdmp.client.bridge import BridgeConfig, run_bridge
from meshdmp.client.bridge.cell_check import CellCheck
from meshdmp.client.client import Client
from meshdmp.client.robot import Iiwa14Robot, Pose

pytestmark = [pytest.mark.shared_meshes, pytest.mark.slow]

ROBOT = "robot1"
#: where on the panel the ellipse runs (its centre seen from above, mesh frame, m), its major axis
WHERE, AXIS = (0.0, 1.0), (0.0, 1.0, 0.0)  # beside the crest, clear of the scan's holes


def cell_text(pose) -> str:
    """A cell file: the iiwa14 with a disc, ``[parts.panel]`` and ``[parts.panel_dense]`` (the
    panel subdivided) at ``pose`` (6 numbers)."""
    at = ", ".join(f"{v:.9g}" for v in pose)
    return ("[robot]\nmodel = \"iiwa14\"\n[tool]\nlength = 0.12\nradius = 0.02\nsymmetric = true\n"
            f"[parts.panel]\npose = [{at}]\n[parts.panel_dense]\npose = [{at}]\n")


def placing(centre, at, yaw_deg: float) -> list[float]:
    """The cell pose putting the mesh point ``centre`` at ``at`` (base frame), turned about z."""
    a = math.radians(yaw_deg)
    Rz = np.array([[math.cos(a), -math.sin(a), 0.0], [math.sin(a), math.cos(a), 0.0],
                   [0.0, 0.0, 1.0]])
    p = np.asarray(at, float) - Rz @ np.asarray(centre, float)
    return [*p.tolist(), 0.0, 0.0, a]


@pytest.fixture(scope="module")
def cell_run(tmp_path_factory, shared_meshes):
    """The server (panel in mm, robot1's cell), a fitted ellipse skill, and the files."""
    tmp = tmp_path_factory.mktemp("cell")
    panel = load_mesh(shared_meshes / "bench" / "noether_raw_mesh.ply", repair=True)
    mm = tmp / "panel_mm.ply"
    trimesh.Trimesh(panel.vertices * 1000.0, panel.faces, process=False).export(mm)
    V, F = trimesh.remesh.subdivide(panel.vertices, panel.faces)
    dense_mm = tmp / "panel_dense_mm.ply"
    trimesh.Trimesh(V * 1000.0, F, process=False).export(dense_mm)
    g = fender_point(panel, WHERE)
    good = tmp / "cell.toml"
    good.write_text(cell_text(placing(g.position, [0.6, 0.0, 0.25], -90.0)))
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    log = open(tmp / "server.log", "w")
    proc = start_server_process(endpoint, tmp / "skills.sqlite", "cell-srv",
                                [f"panel={mm}", f"panel_dense={dense_mm}"], log=log,
                                extra=["--units", "mm", "--cell", f"{ROBOT}={good}"])
    try:
        with Client([endpoint], timeout=120.0) as c:
            wait_for_server(c, "cell-srv", proc)
            info = c.meshes("panel")[0]
            t, X = surfaces.fender_ellipse_demo(panel, centre=g.position, axis=AXIS)
            fit = c.fit("panel", t, X, alpha=10.0, n_basis=20, name="panel ellipse")
            yield {"endpoint": endpoint, "client": c, "skill": fit["skill"]["id"], "tmp": tmp,
                   "panel": panel, "mm": mm, "dense_mm": dense_mm, "cell": good, "centre": g,
                   "info": info}
    finally:
        stop_server_process(proc)
        log.close()


def _start_stream(run, name: str, duration: float) -> dict:
    """Start robot1's stream once the server's previous one has ended (a refusing bridge
    leaves the server's stream running to its end)."""
    c = run["client"]
    deadline = time.monotonic() + 60.0
    while any((st if isinstance(st, str) else st.get("stream_id")) == ROBOT
              for s in c.status() for st in s["streams"]):
        assert time.monotonic() < deadline, "the previous robot1 stream did not end"
        time.sleep(0.2)
    return c.start_stream(name, run["skill"], stream_id=ROBOT, duration=duration)


def _bridge_cli(run, name: str, mesh_file: Path, duration: float) -> dict:
    """``meshdmp bridge robot1 --cell ... --units mm`` in its own process; its JSON report."""
    cmd = [sys.executable, "-m", "meshdmp.apps.cli", "bridge", ROBOT, "--connect", run["endpoint"],
           "--cell", str(run["cell"]), "--mesh", f"{name}={mesh_file}", "--units", "mm",
           "--prebuffer", "1.0", "--start-timeout", "120", "--json"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines: list[str] = []
    try:
        assert proc.stdout is not None
        for line in proc.stdout:  # wait until it subscribed
            lines.append(line)
            if line.startswith("bridge: waiting for stream"):
                break
        else:
            pytest.fail("the bridge exited before subscribing:\n" + "".join(lines))
        rep = _start_stream(run, name, duration)
        assert rep["stream_id"] == ROBOT
        out, _ = proc.communicate(timeout=240 + 10 * duration)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    text = "".join(lines) + out
    start = text.index("\n{\n")
    return json.loads(text[start + 1:text.rindex("}") + 1])


def _realtime(tr: dict) -> tuple[float, float]:
    return tr["sim_seconds"] / tr["cpu_seconds"], tr["sim_seconds"] / tr["wall_seconds"]


def test_the_panel_in_millimetres_runs_15_s_in_its_cell_within_the_force_band(cell_run):
    info = cell_run["info"]
    assert info["file_units"] == "mm" and info["units"] == "m"  # read in mm, served in metres
    r = _bridge_cli(cell_run, "panel", cell_run["mm"], 15.0)
    assert r["outcome"] == "completed", r["message"]
    assert r["rejected_total"] == 0 and r["played"] >= 14_500
    tr = r["tracking"]
    cpu_x, wall_x = _realtime(tr)
    print(f"\n15 s panel run: {tr['violations']} violations, force {tr['force_mean']:.2f} +- "
          f"{tr['force_std']:.2f} N, {100 * tr['force_within']:.1f} % of the "
          f"{tr['contact_seconds']:.2f} s of contact within 10 N +- 30 % (approach "
          f"{tr['approach_seconds']:.2f} s, retreat {tr['retreat_seconds']:.2f} s apart); "
          f"patch {tr['patch_faces']} of {info['n_faces']} faces; simulation {cpu_x:.2f}x real "
          f"time per CPU second ({wall_x:.2f}x per wall second); loop lateness p99 "
          f"{r['p99_lateness'] * 1e3:.1f} ms")
    assert tr["violations"] == 0
    assert tr["contact_seconds"] > 14.0 and tr["force_within"] >= 0.95
    assert cpu_x >= 1.0
    events = [m for _, kind, m in r["events"] if kind == "preflight"]
    assert events and "buffered set-points checked" in events[0]


def test_the_panel_subdivided_to_231k_faces_stays_real_time(cell_run):
    r = _bridge_cli(cell_run, "panel_dense", cell_run["dense_mm"], 5.0)
    assert r["outcome"] == "completed", r["message"]
    tr = r["tracking"]
    cpu_x, wall_x = _realtime(tr)
    print(f"\n231k-face panel, 5 s: patch {tr['patch_faces']} faces, {tr['patch_crops']} bodies "
          f"built in {tr['patch_seconds']:.2f} s; simulation {cpu_x:.2f}x real time per CPU "
          f"second ({wall_x:.2f}x per wall second); force within {100 * tr['force_within']:.1f} %")
    assert tr["violations"] == 0 and tr["patch_faces"] < 100_000
    assert cpu_x >= 1.0


def _refused(run, cell_file: Path) -> tuple[dict, Iiwa14Robot]:
    """The bridge with its own cell (the server streams with robot1's good cell): its report."""
    cell = load_cell(cell_file)
    placed = cell.part("panel")
    panel = load_mesh(run["mm"], units="mm")  # the server's part, read as the server reads it
    robot = Iiwa14Robot(panel, part_pose=Pose.of(placed.position, placed.orientation),
                        defer_start_check=True)
    cfg = BridgeConfig(prebuffer=1.0, max_lateness=30.0, start_timeout=120.0)
    ready = threading.Event()
    out: dict = {}

    def go():
        out["report"] = run_bridge(run["client"].session, ROBOT, robot, config=cfg, mesh=panel,
                                   ready=ready, checks=[CellCheck(cell, "panel", panel, ROBOT)])

    th = threading.Thread(target=go, daemon=True)
    th.start()
    assert ready.wait(60.0)
    _start_stream(run, "panel", 3.0)
    th.join(120.0)
    return out["report"], robot


@pytest.mark.parametrize("case", ["out_of_reach", "through_the_arm"])
def test_a_bridge_whose_cell_cannot_execute_the_stream_refuses_it_and_never_moves(cell_run,
                                                                                  case):
    g = cell_run["centre"].position
    if case == "out_of_reach":  # the ellipse 1.2 m out along the panel's length
        pose = placing(g, [1.2, 0.0, 0.25], 0.0)
        expect = ("plan sample", "reach", "joint A", "from its limit")
    else:  # the panel 0.1 m up across the base: the arm's first links through it
        pose = placing(g, [0.45, 0.0, 0.1], 0.0)
        expect = ("link lbr_iiwa_link_", " mm ")
    f = cell_run["tmp"] / f"cell_{case}.toml"
    f.write_text(cell_text(pose))
    r, robot = _refused(cell_run, f)
    try:
        assert r.outcome == "refused", (r.outcome, r.message)
        print(f"\n{case}: {r.message}")
        assert all(word in r.message for word in expect) and "did not move" in r.message
        # the bridge commanded nothing but the pose the arm held (or nothing at all)
        assert r.played == 0 and r.stop_duration is None and r.max_step == 0.0
        h = robot.history()
        moved = float(np.ptp(h["followed_position"], axis=0).max()) if len(h["t"]) else 0.0
        assert moved <= robot.press_depth + 1e-3
    finally:
        robot.close()
