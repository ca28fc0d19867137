"""What the robot-cell pre-flight (issue 19) costs beside the plan it checks.

A 15 s plan at 1 kHz (15,001 samples) of the built-in figure-8 on the ``fender`` at a
polishing speed (period 5 s), placed in front of the iiwa14 (its long side along the base's y
axis, the bridge's default placement): the rollout and the tool orientation (baseline), then
the pre-flight with a fixed spin (IK every 10 ms: 1,501 solves, position/speed margins, link
clearance, approach, interpolation check at every midpoint) and with the spin search
(12 coarse spins on a 50 ms subsample, refined, then the full check), each with the search of
the arm's branch for the start configuration (the default) and on the home branch only
(``branches=False``, the pre-flight before the branch search).
"""

from __future__ import annotations

import math

from benchutil import fmt_ratio, fmt_time, median_seconds, print_table

DT, DURATION, PERIOD = 0.001, 15.0, 5.0


def test_bench_preflight():
    from meshdmp import MeshDMP, surfaces
    from meshdmp.cell import parse_cell
    from meshdmp.orientation import tool_orientation
    from meshdmp.preflight import preflight

    m = surfaces.builtin("fender")
    t, X = surfaces.figure8_demo(m, period=PERIOD)
    skill = MeshDMP().fit(m, t, X)
    skill.rollout(m, duration=1.0, dt=DT)  # compile and warm
    lo, hi = m.vertices.min(0), m.vertices.max(0)
    c = 0.5 * (lo + hi)
    cell = parse_cell({"parts": {"fender": {"pose": [0.6 - c[1], c[0], 0.3 - hi[2], 0, 0,
                                                     -math.pi / 2]}}})
    state = {}

    def plan():
        tr = skill.rollout(m, duration=DURATION, dt=DT)
        N = m.smooth_normals(tr.faces, tr.bary)
        state["plan"] = (tr.t, tr.positions, tool_orientation(tr.positions, N, DT).quaternions)

    plan()
    args = ("fender", m, *state["plan"])
    preflight(cell, *args, spin=0.0)  # compile and warm

    def fixed():
        state["fixed"] = preflight(cell, *args, spin=0.0)

    def search():
        state["search"] = preflight(cell, *args)

    def fixed_home():
        preflight(cell, *args, spin=0.0, branches=False)

    def search_home():
        preflight(cell, *args, branches=False)

    base = median_seconds(plan)
    t_fixed = median_seconds(fixed)
    t_search = median_seconds(search)
    t_fixed_home = median_seconds(fixed_home)
    t_search_home = median_seconds(search_home)
    r = state["search"].to_dict()
    print_table(
        f"pre-flight of a {DURATION:g} s plan ({len(args[2])} samples, "
        f"{state['fixed'].to_dict()['solved_samples']} solved) on the iiwa14",
        ["step", "time", "vs plan"],
        [["plan: rollout + tool orientation (baseline)", fmt_time(base), "1.00x"],
         ["pre-flight, fixed spin, home branch only", fmt_time(t_fixed_home),
          fmt_ratio(t_fixed_home / base)],
         ["pre-flight, fixed spin, branch search", fmt_time(t_fixed), fmt_ratio(t_fixed / base)],
         ["pre-flight, spin search, home branch only", fmt_time(t_search_home),
          fmt_ratio(t_search_home / base)],
         ["pre-flight, spin + branch search", fmt_time(t_search), fmt_ratio(t_search / base)]])
    print(f"chosen spin {r['spin_deg']:.1f} deg, branch {r['branch']!r} "
          f"({r['starts_tried']} start configurations scored), smallest margin {r['position_margin_min_deg']:.1f}"
          f" deg ({r['position_margin_joint']}), speed peak {r['speed_fraction_peak']:.2f}, "
          f"clearance {r['clearance']:.3f} m, interpolation error "
          f"{r['interpolation_error_mm']:.3f} mm")
    assert r["interpolation_error_mm"] < 1.0
