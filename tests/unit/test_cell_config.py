"""`meshdmp serve --units/--cell` and their TOML keys (issue 19): parsed, validated at start
with errors naming the file and the key."""

from __future__ import annotations

import pytest

from meshdmp.apps.cli import command_parser
from meshdmp.apps.serve import build_config
from meshdmp.errors import CellError, ConfigError
from meshdmp.server.config import load_config

CELL = "[parts.panel]\npose = [0.6, 0.0, 0.1, 0.0, 0.0, 0.0]\n"


def _serve(*argv):
    return build_config(command_parser("serve").parse_args(["serve", *argv]))


def test_flags(tmp_path):
    (tmp_path / "cell.toml").write_text(CELL)
    (tmp_path / "hood.stl").write_text("solid x\nendsolid x\n")
    conf = _serve("--mesh", f"hood={tmp_path / 'hood.stl'}", "--mesh", "panel", "--units", "mm",
                  "--cell", f"robot1={tmp_path / 'cell.toml'}")
    units = {m.name: m.units for m in conf.meshes}
    assert units == {"hood": "mm", "panel": "m"}   # built-ins are generated in metres
    assert conf.cells == {"robot1": str(tmp_path / "cell.toml")}


def test_toml(tmp_path):
    (tmp_path / "cell.toml").write_text(CELL)
    (tmp_path / "hood.stl").write_text("solid x\nendsolid x\n")
    (tmp_path / "server.toml").write_text(
        '[cells]\nrobot1 = "cell.toml"\n[[mesh]]\nfile = "hood.stl"\nunits = "in"\n')
    conf = load_config(tmp_path / "server.toml")
    assert conf.meshes[0].units == "in"
    assert conf.cells == {"robot1": str(tmp_path / "cell.toml")}


def test_bad_cell_file_stops_the_start_naming_file_and_key(tmp_path):
    (tmp_path / "cell.toml").write_text("[tool]\nlength = -1\n")
    with pytest.raises(CellError, match=r"cell\.toml: \[tool\] length"):
        _serve("--cell", f"robot1={tmp_path / 'cell.toml'}")
    with pytest.raises(ConfigError, match="ROBOT_ID=CELL_FILE"):
        _serve("--cell", "cell.toml")
    (tmp_path / "server.toml").write_text('[[mesh]]\nbuiltin = "panel"\nunits = "feet"\n')
    with pytest.raises(ConfigError, match=r"units"):
        load_config(tmp_path / "server.toml")
    with pytest.raises(ConfigError, match="--units applies to the mesh files"):
        _serve("--units", "mm")
