"""meshdmp.cell: the robot cell file (TOML) and its errors naming the file and the key."""

from __future__ import annotations

import math

import numpy as np
import pytest

from meshdmp.cell import Cell, load_cell, parse_cell
from meshdmp.errors import CellError, ConfigError

ISSUE_EXAMPLE = """
[robot]
model = "iiwa14"
base_link = "lbr_iiwa_link_0"
[tool]
length = 0.12
radius = 0.02
symmetric = true
[parts.door]
pose = [0.7, 0.0, 0.1, 0.0, 0.0, 1.5708]
"""


def test_issue_example_parses_with_defaults(tmp_path):
    f = tmp_path / "cell.toml"
    f.write_text(ISSUE_EXAMPLE)
    cell = load_cell(f)
    assert cell.robot.model == "iiwa14" and cell.tool.length == 0.12 and cell.tool.symmetric
    door = cell.part("door")
    # yaw 90 deg: the mesh's x axis is the base's y axis
    np.testing.assert_allclose(door.rotation @ [1.0, 0, 0], [0, 1.0, 0], atol=1e-4)
    np.testing.assert_allclose(door.to_base([1.0, 0, 0]), [0.7, 1.0, 0.1], atol=1e-4)
    np.testing.assert_allclose(door.to_part(door.to_base([[0.1, 0.2, 0.3]])), [[0.1, 0.2, 0.3]])
    assert cell.limits.joint_margin_deg == 5.0 and cell.limits.clearance == 0.01
    np.testing.assert_allclose(np.degrees(cell.home), [0, 30, 0, -90, 0, 60, 0])
    q = door.orientation
    assert math.isclose(abs(q[2]), math.sin(1.5708 / 2), rel_tol=1e-9)
    assert cell.to_dict()["parts"]["door"] == [0.7, 0.0, 0.1, 0.0, 0.0, 1.5708]


def test_rpy_is_fixed_axes_z_y_x():
    cell = parse_cell({"parts": {"p": {"pose": [0, 0, 0, 0.3, -0.2, 0.5]}}})
    R = cell.part("p").rotation

    def rot(axis, a):
        c, s = math.cos(a), math.sin(a)
        i, j = [(1, 2), (2, 0), (0, 1)][axis]
        M = np.eye(3)
        M[i, i] = M[j, j] = c
        M[i, j], M[j, i] = -s, s
        return M

    np.testing.assert_allclose(R, rot(2, 0.5) @ rot(1, -0.2) @ rot(0, 0.3), atol=1e-12)


@pytest.mark.parametrize("text, words", [
    ("[tool]\nlength = -0.1\n", ["[tool] length", "cell.toml"]),
    ("[tool]\nlenght = 0.1\n", ["unknown key", "lenght", "[tool]"]),
    ("[robot]\nmodel = \"ur5\"\n", ["[robot] model", "ur5", "iiwa14"]),
    ("[parts.door]\n", ["[parts.door] needs pose"]),
    ("[parts.door]\npose = [1, 2, 3]\n", ["[parts.door] pose", "6 numbers"]),
    ("[parts.door]\npose = [700, 0, 100, 0, 0, 0]\n", ["metres"]),
    ("[limits]\nspeed_fraction = 2\n", ["[limits] speed_fraction"]),
    ("[tool]\nsymmetric = 1\n", ["[tool] symmetric"]),
    ("[robots]\n", ["unknown table", "robots"]),
    ("[tool\n", ["not valid TOML"]),
])
def test_bad_cell_files_name_the_file_and_the_key(tmp_path, text, words):
    f = tmp_path / "cell.toml"
    f.write_text(text)
    with pytest.raises(CellError) as e:
        load_cell(f)
    assert isinstance(e.value, ConfigError)
    for w in words:
        assert w in str(e.value)
    assert str(f) in str(e.value)


def test_unknown_part_names_the_cells_parts():
    cell = parse_cell({"parts": {"hood": {"pose": [0.6, 0, 0, 0, 0, 0]}}}, path="c.toml")
    with pytest.raises(CellError, match=r"no part 'door'.*hood.*\[parts.door\]"):
        cell.part("door")


def test_missing_file():
    with pytest.raises(CellError, match="cannot read cell file"):
        load_cell("/nonexistent/cell.toml")


def test_home_length_checked_against_the_arm():
    cell = parse_cell({"robot": {"home_deg": [0, 10, 0]}})
    with pytest.raises(CellError, match="home_deg has 3 values, the arm has 7 joints"):
        cell.arm()


def test_defaults():
    assert isinstance(Cell(), Cell) and Cell().tool.radius == 0.02
