"""The operator page's pieces that need no browser: the part it draws and the path's colours."""

from __future__ import annotations

import numpy as np
import pytest

from meshdmp import surfaces
from meshdmp.client.gui import load_part, path_colours
from meshdmp.errors import MeshDMPError


def test_the_page_draws_the_servers_mesh_and_refuses_another():
    info = {**surfaces.builtin("panel").info(), "name": "panel", "source": "builtin:panel"}
    part = load_part(info)
    assert len(part.vertices) == info["n_vertices"] and len(part.faces) == info["n_faces"]
    with pytest.raises(MeshDMPError, match="not the server's"):
        load_part({**info, "n_faces": info["n_faces"] + 1})
    with pytest.raises(MeshDMPError, match="--mesh-file part=PATH"):
        load_part({**info, "name": "part", "source": "/nowhere/part.stl"})


def test_path_colours_follow_the_legend():
    n = 6
    speed = np.array([0.0, 0.5, 1.0, 1.5, 0.2, 0.2])
    ang = np.zeros(n)
    hit = np.array([False, False, False, False, True, False])
    gouge = np.array([False, False, False, False, False, True])
    rgb = path_colours(speed, ang, hit, gouge, max_speed=1.0, max_angular_speed=6.0)
    assert rgb.dtype == np.uint8 and rgb.shape == (n, 3)
    assert tuple(rgb[0]) == (40, 170, 80)     # at rest: green
    assert tuple(rgb[2]) == (235, 200, 40)    # at the limit: yellow
    assert tuple(rgb[3]) == (245, 120, 20)    # beyond: orange
    assert tuple(rgb[4]) == (220, 30, 30)     # boundary hit: red
    assert tuple(rgb[5]) == (200, 40, 200)    # tool gouging: magenta
    # the angular limit counts the same way
    rgb = path_colours(np.zeros(2), np.array([3.0, 7.0]), np.zeros(2, bool), np.zeros(2, bool),
                       1.0, 6.0)
    assert tuple(rgb[1]) == (245, 120, 20) and rgb[0, 0] > 40


def test_cell_summary_states_the_margins_of_a_real_preflight():
    """The page's line for a plan's robot-cell margins, from a real pre-flight report."""
    import math

    from meshdmp.cell import parse_cell
    from meshdmp.client.gui import cell_summary
    from meshdmp.orientation import tool_orientation
    from meshdmp.preflight import preflight

    mesh = surfaces.builtin("plane", size=0.6, n=7)
    t = np.arange(0.0, 1.0, 0.001)
    a = 2 * np.pi * t
    P = np.column_stack([0.05 * np.cos(a), 0.05 * np.sin(a), 0 * a])
    Q = tool_orientation(P, np.broadcast_to([0, 0, 1.0], P.shape), 0.001).quaternions
    cell = parse_cell({"parts": {"plane": {"pose": [0.6, 0, 0.15, 0, 0, 0]}}})
    d = preflight(cell, "plane", mesh, t, P, Q, robot="robot1", spin=0.3).to_dict()
    line = cell_summary(d)
    assert line.startswith(f"robot robot1: tool spin {math.degrees(0.3):.0f} deg;")
    assert f"smallest joint margin {d['position_margin_min_deg']:.1f} deg " \
           f"({d['position_margin_joint']}" in line
    assert f"{d['clearance'] * 1e3:.0f} mm ({d['clearance_link']})" in line
