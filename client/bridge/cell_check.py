"""The bridge's own pre-flight in its robot cell: defence in depth before the arm moves.

The planning server checks a plan against the robot's cell before it streams it
(:func:`meshdmp.preflight.preflight`); the robot side is the last authority, so a bridge given a
cell file (``meshdmp bridge ROBOT_ID --cell cell.toml``) runs the same check, with its own cell
file, on the set-points it has buffered before its approach: inverse kinematics as one continuous
joint path, joint position limits with the cell's margin, joint speeds at the stream's timing,
every link clear of the part, and the approach from the cell's home pose.  A failure refuses the
stream (outcome ``refused``) naming the sample, its time, the joint or link and the margin; the
arm never moves.

The spin about the tool axis is not chosen here: the bridge checks the orientations it was sent
(``spin=0``), which are the ones it would execute.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from meshdmp.cell import Cell
from meshdmp.errors import CellError

__all__ = ["CellCheck", "cell_part_name"]


def cell_part_name(cell: Cell, mesh_name: str | None) -> str:
    """The cell's part for the bridge's mesh: the one named like the mesh, else the only one.

    Raises
    ------
    CellError
        The cell places no part of that name and more than one (or no) part.
    """
    if mesh_name is not None and mesh_name in cell.parts:
        return mesh_name
    if len(cell.parts) == 1:
        return next(iter(cell.parts))
    raise CellError(f"{cell.where}: no [parts.{mesh_name}] for the mesh {mesh_name!r}; the cell "
                    f"places {', '.join(sorted(cell.parts)) or 'no part'}: name the mesh like "
                    "its part (--mesh NAME=FILE) or add [parts.NAME] with its pose")


class CellCheck:
    """``check(t, positions, orientations)`` (mesh frame) raises when the arm cannot execute them.

    Parameters
    ----------
    cell : Cell
    part : str
        The part's name in the cell.
    mesh : Mesh
        The part (metres, its own frame).
    robot : str
        The robot's id (named in the messages).

    Attributes
    ----------
    report : CellReport or None
        The last passed check's report (spin, joint margins, speeds, clearance).
    """

    def __init__(self, cell: Cell, part: str, mesh: Any, robot: str):
        cell.part(part)  # CellError now, not at stream start
        self.cell, self.part, self.mesh, self.robot = cell, part, mesh, robot
        self.report: Any = None

    def __call__(self, t: np.ndarray, positions: np.ndarray, orientations: np.ndarray) -> None:
        from meshdmp.preflight import preflight

        t = np.asarray(t, dtype=np.float64)
        if len(t) < 2:  # one set-point: timing from nothing; check it as a 1 ms plan
            t = np.array([t[0], t[0] + 1e-3]) if len(t) else np.array([0.0, 1e-3])
            positions = np.repeat(np.asarray(positions, float).reshape(-1, 3)[:1], 2, axis=0)
            orientations = np.repeat(np.asarray(orientations, float).reshape(-1, 4)[:1], 2,
                                     axis=0)
        # the home branch only (branches=False): the arm behind this bridge starts from its home
        # pose by its own inverse kinematics and a Cartesian approach, so a start on another
        # branch that the server's search may find is not where this arm will be
        self.report = preflight(self.cell, self.part, self.mesh, t, positions, orientations,
                                robot=self.robot, spin=0.0, branches=False)

    def summary(self) -> str:
        """One line: the joint margins, peak speed fraction and link clearance of the last check."""
        r = self.report
        if r is None:
            return "not checked"
        m = np.degrees(r.position_margin)
        return (f"joint margins {', '.join(f'{x:.0f}' for x in m)} deg (smallest "
                f"{m.min():.1f} deg, A{int(np.argmin(m)) + 1}); peak speed "
                f"{100 * float(np.max(r.speed_fraction)):.0f} % of the limits; link clearance "
                f"{r.clearance * 1e3:.0f} mm ({r.clearance_link})")
