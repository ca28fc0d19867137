"""Shapes for the robot-cell tests (tests/unit/test_preflight.py, tests/integration/
test_cell_service.py): a sheet folded into an L, whose wall stands between the robot and the
pattern on its floor."""

from __future__ import annotations

import numpy as np


def folded_sheet_arrays(floor=0.6, wall=1.4, width=0.8, spacing=0.05):
    """``(V, F)`` of an L: a floor along +x (z = 0, x in [0, floor]) folded up into a wall at
    x = 0 (z in [0, wall]), ``width`` along y; in the units of the arguments."""
    s = np.concatenate([np.linspace(-wall, 0, int(round(wall / spacing)) + 1)[:-1],
                        np.linspace(0, floor, int(round(floor / spacing)) + 1)])
    x, z = np.where(s < 0, 0.0, s), np.where(s < 0, -s, 0.0)
    y = np.linspace(-width / 2, width / 2, int(round(width / spacing)) + 1)
    nu, nv = len(s), len(y)
    V = np.array([[x[i], y[j], z[i]] for i in range(nu) for j in range(nv)])
    F = [[i * nv + j, (i + 1) * nv + j, i * nv + j + 1]
         for i in range(nu - 1) for j in range(nv - 1)]
    F += [[(i + 1) * nv + j, (i + 1) * nv + j + 1, i * nv + j + 1]
          for i in range(nu - 1) for j in range(nv - 1)]
    return V, np.array(F)
