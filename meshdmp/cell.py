"""Robot cells: one TOML file per robot saying which arm, which tool and where the parts are.

A cell file (every key but ``[parts.NAME] pose`` optional; lengths in metres, the part's
angles in radians, joint angles and speeds in degrees as their key names say)::

    [robot]
    model = "iiwa14"                  # built in (the URDF inside pybullet_data), or a URDF path
                                      # (relative to the cell file)
    base_link = "lbr_iiwa_link_0"     # the robot's base frame (default: the model's)
    tip_link = "lbr_iiwa_link_7"      # the link carrying the flange (default: the model's)
    flange = 0.045                    # flange along the tip link's z, m (iiwa14: 0.045; URDF: 0)
    home_deg = [0, 30, 0, -90, 0, 60, 0]   # home joint angles (the arm starts and approaches
                                      # from here); default: this one for the iiwa14, mid-range
                                      # for a URDF
    [tool]                            # the TCP from the flange; a disc is symmetric, so its
    length = 0.12                     # spin about z is free (the planner chooses it)
    radius = 0.02
    symmetric = true
    [limits]
    joint_margin_deg = 5.0            # refuse a plan that comes closer to a position limit
    speed_deg_s = [85, 85, 100, 75, 130, 135, 135]   # default: KUKA's for the iiwa14, else
                                      # the URDF's
    speed_fraction = 1.0              # of the speed limits a plan may use
    clearance = 0.01                  # m, kept between every link and the part
    [parts.door]                      # the part's frame (the mesh's coordinates, in metres) in
    pose = [0.7, 0.0, 0.1, 0.0, 0.0, 1.5708]   # the robot's base frame: x, y, z (m),
                                      # roll, pitch, yaw (rad; R = Rz(yaw) Ry(pitch) Rx(roll))

API::

    cell = load_cell("cell.toml")           # CellError naming the file and the key
    cell.part("door")                       # PartPose (CellError if the cell has none)
    part.rotation, part.position            # (3, 3), (3,): mesh frame -> base frame
    part.orientation                        # quaternion (x, y, z, w)
    part.to_base(points)                    # (k, 3) mesh frame -> base frame
    cell.arm()                              # meshdmp.kinematics.ArmModel (cached per process)
    cell.home                               # (n,) rad
    cell.to_dict()                          # JSON-able summary (what the server reports)

The parts are named like the meshes the server serves: a plan of mesh ``door`` for robot
``robot1`` uses ``[parts.door]`` of robot1's cell.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .errors import CellError

__all__ = ["DEFAULT_HOME_DEG", "Cell", "CellLimits", "CellTool", "PartPose", "RobotSpec",
           "load_cell", "parse_cell"]

#: home pose of the built-in iiwa14 (degrees): the arm bent forward, the tool down
DEFAULT_HOME_DEG = {"iiwa14": (0.0, 30.0, 0.0, -90.0, 0.0, 60.0, 0.0)}


@dataclass(frozen=True)
class PartPose:
    """Where a part is: its mesh frame in the robot's base frame.

    ``pose`` is ``[x, y, z, roll, pitch, yaw]`` (m, rad; fixed axes: R = Rz Ry Rx).
    """

    name: str
    pose: tuple[float, float, float, float, float, float]

    @property
    def position(self) -> np.ndarray:
        return np.array(self.pose[:3], dtype=np.float64)

    @property
    def rotation(self) -> np.ndarray:
        from .rotations import rpy_to_matrix

        return rpy_to_matrix(*self.pose[3:])

    @property
    def orientation(self) -> np.ndarray:
        """The rotation as a quaternion ``(x, y, z, w)``."""
        from .rotations import quat_from_matrix_many

        return quat_from_matrix_many(self.rotation)

    def to_base(self, points) -> np.ndarray:
        """Points (k, 3) or (3,) from the mesh frame to the base frame."""
        P = np.asarray(points, dtype=np.float64)
        return P @ self.rotation.T + self.position

    def to_part(self, points) -> np.ndarray:
        """Points (k, 3) or (3,) from the base frame to the mesh frame."""
        P = np.asarray(points, dtype=np.float64)
        return (P - self.position) @ self.rotation


@dataclass(frozen=True)
class RobotSpec:
    """``[robot]``: the arm model (``"iiwa14"`` or a URDF path), its chain and home pose."""

    model: str = "iiwa14"
    base_link: str | None = None
    tip_link: str | None = None
    flange: float | None = None
    home_deg: tuple[float, ...] | None = None


@dataclass(frozen=True)
class CellTool:
    """``[tool]``: flange to TCP along the flange's z (m), radius (m), symmetric about z."""

    length: float = 0.12
    radius: float = 0.02
    symmetric: bool = True


@dataclass(frozen=True)
class CellLimits:
    """``[limits]``: what a plan must keep (the pre-flight's refusal thresholds)."""

    joint_margin_deg: float = 5.0
    speed_deg_s: tuple[float, ...] | None = None
    speed_fraction: float = 1.0
    clearance: float = 0.01

    @property
    def joint_margin(self) -> float:
        """rad"""
        return math.radians(self.joint_margin_deg)


@dataclass(frozen=True)
class Cell:
    """A robot cell (module docstring): robot, tool, limits and part placements."""

    robot: RobotSpec = field(default_factory=RobotSpec)
    tool: CellTool = field(default_factory=CellTool)
    limits: CellLimits = field(default_factory=CellLimits)
    parts: dict[str, PartPose] = field(default_factory=dict)
    path: str | None = None

    @property
    def where(self) -> str:
        return self.path or "the robot cell"

    def part(self, name: str) -> PartPose:
        """The placement of part ``name`` (CellError naming the cell's parts if absent)."""
        try:
            return self.parts[name]
        except KeyError:
            raise CellError(
                f"{self.where}: no part {name!r} in this cell (it places "
                f"{', '.join(sorted(self.parts)) or 'no parts'}); add [parts.{name}] "
                "pose = [x, y, z, roll, pitch, yaw]") from None

    def arm(self) -> Any:
        """The arm's :class:`meshdmp.kinematics.ArmModel` (one per process and cell)."""
        from .kinematics import load_arm_cached

        r = self.robot
        speed = None if self.limits.speed_deg_s is None else \
            tuple(math.radians(v) for v in self.limits.speed_deg_s)
        arm = load_arm_cached(r.model, self.tool.length, r.base_link, r.tip_link, r.flange, speed)
        if self.robot.home_deg is not None and len(self.robot.home_deg) != arm.n_joints:
            raise CellError(f"{self.where}: [robot] home_deg has {len(self.robot.home_deg)} "
                            f"values, the arm has {arm.n_joints} joints")
        return arm

    @property
    def home(self) -> np.ndarray:
        """Home joint angles (rad): ``home_deg``, the built-in's default, or mid-range."""
        if self.robot.home_deg is not None:
            return np.radians(np.array(self.robot.home_deg, dtype=np.float64))
        if self.robot.model in DEFAULT_HOME_DEG:
            return np.radians(np.array(DEFAULT_HOME_DEG[self.robot.model], dtype=np.float64))
        arm = self.arm()
        return 0.5 * (arm.lower + arm.upper)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able summary."""
        return {"path": self.path, "robot": dict(self.robot.__dict__),
                "tool": dict(self.tool.__dict__),
                "limits": dict(self.limits.__dict__),
                "parts": {k: list(v.pose) for k, v in self.parts.items()}}


def load_cell(path: str | os.PathLike[str]) -> Cell:
    """Read a cell file (module docstring).

    Raises
    ------
    CellError
        Unreadable file, bad TOML, an unknown table or key, a value of the wrong type or out
        of range: the message names the file and the key (``[tool] length``).
    """
    from .io import read_toml

    return parse_cell(read_toml(path, "cell file", CellError), path=str(Path(path)))


_KEYS = {
    "robot": {"model", "base_link", "tip_link", "flange", "home_deg"},
    "tool": {"length", "radius", "symmetric"},
    "limits": {"joint_margin_deg", "speed_deg_s", "speed_fraction", "clearance"},
}


def _number(where: str, table: str, key: str, value: Any, *, lo: float | None = None,
            hi: float | None = None, positive: bool = False, unit: str = "") -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise CellError(f"{where}: [{table}] {key} must be a number{unit}, got {value!r}")
    v = float(value)
    if positive and v <= 0:
        raise CellError(f"{where}: [{table}] {key} must be positive{unit}, got {value!r}")
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        raise CellError(f"{where}: [{table}] {key} must be within {lo:g} .. {hi:g}{unit}, "
                        f"got {value!r}")
    return v


def _numbers(where: str, table: str, key: str, value: Any, n: int | None = None,
             unit: str = "", positive: bool = False) -> tuple[float, ...]:
    if not isinstance(value, list) or (n is not None and len(value) != n) or not value:
        count = f"{n} numbers" if n is not None else "a list of numbers"
        raise CellError(f"{where}: [{table}] {key} must be {count}{unit}, got {value!r}")
    return tuple(_number(where, table, f"{key}[{i}]", v, unit=unit, positive=positive)
                 for i, v in enumerate(value))


def _string(where: str, table: str, key: str, value: Any) -> str:
    if not isinstance(value, str) or not value:
        raise CellError(f"{where}: [{table}] {key} must be a non-empty string, got {value!r}")
    return value


def parse_cell(data: dict[str, Any], *, path: str | None = None) -> Cell:
    """A :class:`Cell` from the decoded TOML ``data`` (see :func:`load_cell`)."""
    where = f"cell file {path}" if path else "robot cell"
    unknown = set(data) - {*_KEYS, "parts"}
    if unknown:
        raise CellError(f"{where}: unknown table(s) {', '.join(sorted(unknown))}; a cell file "
                        "has [robot], [tool], [limits] and [parts.NAME]")
    tables: dict[str, dict[str, Any]] = {}
    for name, keys in _KEYS.items():
        t = data.get(name, {})
        if not isinstance(t, dict):
            raise CellError(f"{where}: {name} must be a table ([{name}])")
        bad = set(t) - keys
        if bad:
            raise CellError(f"{where}: unknown key(s) {', '.join(sorted(bad))} in [{name}]; "
                            f"allowed: {', '.join(sorted(keys))}")
        tables[name] = t
    r, tl, lm = tables["robot"], tables["tool"], tables["limits"]
    model = _string(where, "robot", "model", r.get("model", "iiwa14"))
    from .kinematics import BUILTIN_MODELS

    if model not in BUILTIN_MODELS:
        urdf = Path(model)
        if not urdf.is_absolute() and path is not None:
            urdf = Path(path).parent / urdf
        if urdf.suffix.lower() != ".urdf" or not urdf.is_file():
            raise CellError(f"{where}: [robot] model {model!r} is neither a built-in model "
                            f"({', '.join(BUILTIN_MODELS)}) nor an existing .urdf file")
        model = str(urdf)
    robot = RobotSpec(
        model=model,
        base_link=_string(where, "robot", "base_link", r["base_link"]) if "base_link" in r else None,
        tip_link=_string(where, "robot", "tip_link", r["tip_link"]) if "tip_link" in r else None,
        flange=_number(where, "robot", "flange", r["flange"], lo=-1.0, hi=1.0, unit=" (m)")
        if "flange" in r else None,
        home_deg=_numbers(where, "robot", "home_deg", r["home_deg"], unit=" (degrees)")
        if "home_deg" in r else None)
    symmetric = tl.get("symmetric", True)
    if not isinstance(symmetric, bool):
        raise CellError(f"{where}: [tool] symmetric must be true or false, got {symmetric!r}")
    tool = CellTool(
        length=_number(where, "tool", "length", tl.get("length", 0.12), lo=0.0, hi=2.0,
                       unit=" (m, flange to TCP)"),
        radius=_number(where, "tool", "radius", tl.get("radius", 0.02), lo=0.0, hi=1.0,
                       unit=" (m)"),
        symmetric=symmetric)
    limits = CellLimits(
        joint_margin_deg=_number(where, "limits", "joint_margin_deg",
                                 lm.get("joint_margin_deg", 5.0), lo=0.0, hi=90.0,
                                 unit=" (degrees)"),
        speed_deg_s=_numbers(where, "limits", "speed_deg_s", lm["speed_deg_s"],
                             unit=" (deg/s)", positive=True) if "speed_deg_s" in lm else None,
        speed_fraction=_number(where, "limits", "speed_fraction", lm.get("speed_fraction", 1.0),
                               lo=0.01, hi=1.0),
        clearance=_number(where, "limits", "clearance", lm.get("clearance", 0.01), lo=0.0,
                          hi=1.0, unit=" (m)"))
    parts_table = data.get("parts", {})
    if not isinstance(parts_table, dict):
        raise CellError(f"{where}: parts must be tables [parts.NAME] with a pose")
    parts = {}
    for name, t in parts_table.items():
        if not isinstance(t, dict):
            raise CellError(f"{where}: parts.{name} must be a table [parts.{name}] with a pose")
        bad = set(t) - {"pose"}
        if bad:
            raise CellError(f"{where}: unknown key(s) {', '.join(sorted(bad))} in "
                            f"[parts.{name}]; allowed: pose")
        if "pose" not in t:
            raise CellError(f"{where}: [parts.{name}] needs pose = [x, y, z, roll, pitch, yaw] "
                            "(m, rad)")
        pose = _numbers(where, f"parts.{name}", "pose", t["pose"], n=6,
                        unit=" [x, y, z, roll, pitch, yaw] (m, rad)")
        if max(abs(v) for v in pose[:3]) > 10.0:
            raise CellError(f"{where}: [parts.{name}] pose puts the part "
                            f"{max(abs(v) for v in pose[:3]):g} m from the robot: the pose is "
                            "in metres (x, y, z) and radians")
        parts[name] = PartPose(name=name, pose=pose)  # type: ignore[arg-type]
    cell = Cell(robot=robot, tool=tool, limits=limits, parts=parts, path=path)
    return cell
