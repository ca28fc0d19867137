"""The part over the wire (issue 20, part 4): a served mesh's geometry and content hash.

One ``meshdmp serve`` process serves a file-based part (the fender written as an OBJ in a
folder of the server's). Then the folder is moved away, so nothing here can read the
server's files, and:

* the operator's page (a real viser page, driven through its methods: no browser is needed
  for what is checked here) draws the part from the geometry reply, equal to the server's
  mesh vertex for vertex, and previews a plan on it;
* a robot-side bridge given a re-meshed copy of the part refuses the stream before anything
  moves, naming both content hashes; the stream header carries the server's hash.
"""

from __future__ import annotations

import shutil
import threading

import numpy as np

from meshdmp import load_mesh, surfaces
from meshdmp.server.process import free_port, start_server_process, stop_server_process, \
    wait_for_server
from meshdmp.client.bridge import BridgeConfig, run_bridge
from meshdmp.client.client import Client
from meshdmp.client.gui import OperatorPage
from meshdmp.protocol import binary_parts
from meshdmp.protocol.zconfig import client_config


def _write_obj(path, mesh):
    with open(path, "w") as f:
        f.writelines(f"v {x!r} {y!r} {z!r}\n" for x, y, z in mesh.vertices.tolist())
        f.writelines(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in mesh.faces.tolist())


def test_a_part_served_from_a_file_reaches_the_page_and_guards_the_bridge(tmp_path):
    files = tmp_path / "server-files"
    files.mkdir()
    obj = files / "fender.obj"
    _write_obj(obj, surfaces.fender())
    served = load_mesh(obj)  # what the server loads from it (the same code path)
    ep = f"tcp/127.0.0.1:{free_port()}"
    with open(tmp_path / "server.log", "w") as log:
        server = start_server_process(ep, tmp_path / "s.sqlite", "wire-part",
                                      [f"part={obj}"], log=log)
    try:
        with Client([ep], timeout=120.0) as client:
            wait_for_server(client, "wire-part", server)
            info = client.meshes("part")[0]
            assert info["source"] == str(obj)
            assert info["hash"] == binary_parts.mesh_hash(served.vertices, served.faces)
            shutil.move(files, tmp_path / "moved-away")  # the page cannot read the source now
            assert not obj.exists()

            page = OperatorPage(client, port=free_port())
            try:
                page.refresh()
                assert page.state.mesh == "part"
                assert np.array_equal(page.mesh.vertices, served.vertices)
                assert np.array_equal(page.mesh.faces, served.faces)
                skill = client.fit("part")["skill"]["id"]
                page._refresh_skills(select=skill)
                centre = served.vertices.mean(axis=0)
                page.state.centre = np.asarray(page.mesh.project(centre).position)
                traj = page.preview()
                assert len(traj) > 100 and page.md_preview.content.startswith("**Plan OK**"), \
                    page.md_preview.content
                _, _, _, dist = page.mesh.project_many(traj.positions)
                assert np.abs(dist).max() < 1e-6  # the preview lies on the page's part
            finally:
                page.close()

            remeshed = surfaces.fender(spacing=0.006)  # the same part, another triangulation
            ready = threading.Event()
            out = {}

            def bridge():
                out["report"] = run_bridge(client_config([ep], mode="client"), "robot-other",
                                           config=BridgeConfig(start_timeout=30.0),
                                           mesh=remeshed, ready=ready, timeout=60.0)

            th = threading.Thread(target=bridge, daemon=True)
            th.start()
            # the bridge builds its copy's search tree and compiles its walk before it
            # subscribes: seconds on a loaded machine
            assert ready.wait(180) and th.is_alive(), out
            rep = client.start_stream("part", skill, stream_id="robot-other", duration=1.0)
            assert rep["header"]["mesh_hash"] == info["hash"]
            th.join(60)
            assert not th.is_alive()
    finally:
        stop_server_process(server)
    report = out["report"]
    mine = binary_parts.mesh_hash(remeshed.vertices, remeshed.faces)
    assert report.outcome == "refused", (report.outcome, report.message)
    assert info["hash"] in report.message and mine in report.message
    assert report.commanded == 0  # refused before anything moved
