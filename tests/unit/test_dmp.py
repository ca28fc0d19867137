"""MeshDMP's inputs, storage and CLI: clear errors, versioned files, a fit/rollout round trip."""

from __future__ import annotations

import json

import numpy as np
import pytest

from meshdmp import MeshDMP, SkillError, surfaces
from meshdmp.apps.cli import main


@pytest.fixture(scope="module")
def panel():
    return surfaces.builtin("panel")


@pytest.fixture(scope="module")
def skill(panel):
    t, X = surfaces.figure8_demo(panel, dt=0.002)
    return MeshDMP().fit(panel, t, X)


def test_panel_figure8_reproduces(skill):
    assert skill.rmse_ <= 1e-3  # metres, on a 0.4 m part
    assert skill.period_ == pytest.approx(2.0)


@pytest.mark.parametrize(
    "t, X, match",
    [
        (np.arange(10.0), np.zeros((10, 2)), "shape"),
        (np.arange(10.0), np.zeros((9, 3)), "samples"),
        (np.arange(4.0), np.zeros((4, 3)), "at least 8"),
        (np.r_[np.arange(9.0), np.nan], np.zeros((10, 3)), "not finite"),
        (np.r_[0.0, np.arange(9.0)], np.zeros((10, 3)), "increase strictly"),
        (np.r_[np.arange(9.0), 9.5], np.tile([0.0, 0.0, 0.05], (10, 1)), "does not move"),
    ],
)
def test_bad_demonstrations_get_clear_errors(panel, t, X, match):
    with pytest.raises(SkillError, match=match):
        MeshDMP().fit(panel, t, X)


def test_demonstration_off_the_part_is_refused(panel):
    t = np.arange(0, 2, 0.01)
    X = np.column_stack([0.1 * np.cos(np.pi * t), 0.05 * np.sin(np.pi * t), np.full(len(t), 3.0)])
    with pytest.raises(SkillError, match="from the surface"):
        MeshDMP().fit(panel, t, X)


@pytest.mark.parametrize("kw, match", [({"n_basis": 1}, "n_basis"), ({"alpha": -1.0}, "alpha"), ({"frame": "x"}, "frame")])
def test_bad_parameters(kw, match):
    with pytest.raises(SkillError, match=match):
        MeshDMP(**kw)


def test_unfitted_skill_says_so(panel):
    with pytest.raises(SkillError, match="not been fitted"):
        MeshDMP().rollout(panel)


@pytest.mark.parametrize("kw, match", [({"dt": 0.0}, "dt"), ({"duration": -1.0}, "duration"), ({"period": np.nan}, "period")])
def test_bad_rollout_arguments(skill, panel, kw, match):
    with pytest.raises(SkillError, match=match):
        skill.rollout(panel, **kw)


def test_start_on_the_centre_is_refused(skill, panel):
    with pytest.raises(SkillError, match="on the centre"):
        skill.rollout(panel, start=skill.centre_, duration=0.1)


def test_save_load_is_identical_and_versioned(skill, panel, tmp_path):
    path = tmp_path / "s.json"
    skill.save(path)
    d = json.loads(path.read_text())
    assert d["format"] == "meshdmp.skill" and d["version"] == 2
    for key in ("alpha", "beta", "basis_centres", "basis_width", "period", "frame", "reference_radius", "weights"):
        assert key in d
    again = MeshDMP.load(path)
    a = skill.rollout(panel, duration=1.0, dt=0.002)
    b = again.rollout(panel, duration=1.0, dt=0.002)
    np.testing.assert_array_equal(a.positions, b.positions)
    d["version"] = 99
    path.write_text(json.dumps(d))
    with pytest.raises(SkillError, match="version 99 is not supported"):
        MeshDMP.load(path)
    path.write_text("{not json")
    with pytest.raises(SkillError, match="cannot read skill file"):
        MeshDMP.load(path)
    d["version"] = 1
    del d["weights"]
    path.write_text(json.dumps(d))
    with pytest.raises(SkillError, match="malformed skill"):
        MeshDMP.load(path)


def test_amplitude_scales_with_the_start_distance(skill, panel):
    c = skill.centre_
    far = skill.rollout(panel, duration=2.0, dt=0.002)
    g = panel.project(c)
    start = panel.exp(g, 0.5 * panel.log(g, panel.project(skill.start_)))
    near = skill.rollout(panel, start=start, duration=2.0, dt=0.002)
    assert near.info["scale"] == pytest.approx(0.5, rel=0.02)
    size = lambda tr: np.ptp(tr.positions[:, 0])  # noqa: E731
    assert size(near) / size(far) == pytest.approx(0.5, rel=0.1)


# -------------------------------------------------------------------- CLI
def _write_demo(path, panel):
    t, X = surfaces.figure8_demo(panel, dt=0.002)
    path.write_text("t,x,y,z\n" + "\n".join(f"{a:.6f},{x:.9f},{y:.9f},{z:.9f}" for a, (x, y, z) in zip(t, X)))


def test_cli_fit_and_rollout(tmp_path, panel, capsys):
    demo = tmp_path / "demo.csv"
    _write_demo(demo, panel)
    skill = tmp_path / "skill.json"
    assert main(["fit", "--mesh", "panel", "--demo", str(demo), "--out", str(skill)]) == 0
    assert "reproduction RMSE" in capsys.readouterr().out
    traj = tmp_path / "traj.csv"
    png = tmp_path / "traj.png"
    code = main(["rollout", "--skill", str(skill), "--mesh", "panel", "--duration", "1", "--dt", "0.002",
                 "--out", str(traj), "--plot", str(png)])
    assert code == 0
    header = traj.read_text().splitlines()[0]
    assert header.startswith("t,x,y,z")
    rows = np.loadtxt(traj, delimiter=",", skiprows=1)
    assert rows.shape[0] == 501 and np.isfinite(rows).all()
    assert png.stat().st_size > 10_000


@pytest.mark.parametrize(
    "text, match",
    [
        ("", "empty"),
        ("a,b,c,d\n1,2,3,4\n", ":1: the header"),
        ("t,x,y,z\n" + "0,0,0,0\n" * 3 + "0.1,0,zero,0\n", ":5: not a number"),
        ("t,x,y,z\n0,0,0\n", ":2: expected 4 values"),
        ("t,x,y,z\n0,0,0,nan\n", ":2: non-finite"),
    ],
)
def test_cli_bad_demo_files_name_the_line(tmp_path, capsys, text, match):
    demo = tmp_path / "demo.csv"
    demo.write_text(text)
    assert main(["fit", "--mesh", "panel", "--demo", str(demo), "--out", str(tmp_path / "s.json")]) == 1
    assert match in capsys.readouterr().err


def test_cli_bad_point_and_missing_file(tmp_path, capsys):
    assert main(["fit", "--mesh", "panel", "--demo", str(tmp_path / "nope.csv"), "--out", "x.json"]) == 1
    assert "cannot read demonstration" in capsys.readouterr().err
    assert main(["rollout", "--skill", str(tmp_path / "nope.json"), "--mesh", "panel", "--out", "t.csv"]) == 1
    assert "cannot read skill file" in capsys.readouterr().err
