"""Learning from real recordings (issue 15): uneven timestamps, several cycles, noise, a hovering
tool, a drifting rhythm; refusals that say what was found; exact demonstrations fit as before.

The recordings are built in code on the built-in ``panel`` (``surfaces.figure8_recording``): a
figure-8 of 8 x 4 cm with a period of 2 s, the paper's ``Pi o eta`` at workpiece scale."""

from __future__ import annotations

import json

import numpy as np
import pytest

from meshdmp import MeshDMP, SkillError, surfaces
from meshdmp import demonstration as D
from meshdmp.apps.cli import main


@pytest.fixture(scope="module")
def panel():
    return surfaces.builtin("panel")


def clean_rms(panel, skill, clean) -> float:
    """RMS (m) over one cycle between the rollout from the skill's start and the clean figure-8
    at the same phases (phase 0 of the skill is the recording's ``origin``)."""
    roll = skill.rollout(panel, duration=skill.period_, dt=0.001)
    want = clean(clean.phase_at(skill.fit_report_.origin) + roll.phase)
    return float(np.sqrt(np.mean(np.sum((roll.positions - want) ** 2, axis=1))))


@pytest.fixture(scope="module")
def recording(panel):
    """The issue's recording: 10 s, +-20 % jitter around 1 ms, 0.3 mm noise, 2 mm hover."""
    t, X, clean = surfaces.figure8_recording(panel, jitter=0.2, noise=3e-4, hover=0.002, seed=15)
    return t, X, clean, MeshDMP().fit(panel, t, X)


def test_kinesthetic_recording_is_learned_as_five_cycles(panel, recording):
    t, X, clean, skill = recording
    r = skill.fit_report_
    assert np.ptp(np.diff(t)) > 0.3e-3  # really uneven
    assert not r.uniform and r.period_source == "repeat" and r.gaps == []
    assert skill.period_ == pytest.approx(2.0, rel=2e-3)
    assert r.cycles in (4, 5) and r.cycles_recorded == pytest.approx(5.0, abs=0.01)
    assert r.hover_median == pytest.approx(0.002, abs=2e-4)
    assert r.hover_spread == pytest.approx(3e-4, rel=0.25)  # the noise along the normal
    assert r.noise == pytest.approx(3e-4, rel=0.15)
    assert r.smoother == "savitzky-golay" and 0.01 < r.window < 0.5
    assert r.explained > 0.999 and r.cycle_spread < 3e-4
    assert abs(r.period_drift) < 2e-3 and r.centre_drift < 1e-3
    assert clean_rms(panel, skill, clean) <= 5e-4


def test_a_drifting_period_is_followed(panel):
    t, X, clean = surfaces.figure8_recording(panel, jitter=0.2, noise=3e-4, hover=0.002,
                                             period_drift=0.02, seed=16)
    skill = MeshDMP().fit(panel, t, X)
    r = skill.fit_report_
    assert r.period_drift == pytest.approx(0.02, abs=3e-3)
    assert skill.period_ == pytest.approx(2.02, rel=3e-3)  # the mean period
    assert clean_rms(panel, skill, clean) <= 1e-3


def test_gaps_are_reported_not_interpolated(panel):
    t, X, clean = surfaces.figure8_recording(panel, jitter=0.2, noise=3e-4, seed=17)
    keep = ~((t > 3.0) & (t < 3.05)) & ~((t > 7.0) & (t < 7.012))
    skill = MeshDMP().fit(panel, t[keep], X[keep])
    gaps = skill.fit_report_.gaps
    assert [round(g.start, 2) for g in gaps] == [3.0, 7.0]
    assert gaps[0].duration == pytest.approx(0.05, abs=2e-3) and gaps[1].duration == pytest.approx(0.012, abs=2e-3)
    assert max(abs(g.phase_jump) for g in gaps) < 2e-3  # samples lost, the motion went on
    assert clean_rms(panel, skill, clean) <= 5e-4


def test_a_pause_is_followed_across_its_gap(panel):
    """The tool rests 2.3 s (no samples), then goes on where it was: 0.15 cycles behind running on."""
    t, X, clean = surfaces.figure8_recording(panel, duration=12.0, jitter=0.2, noise=3e-4, seed=23)
    paused = np.where(t > 4.0, t + 2.3, t)
    skill = MeshDMP().fit(panel, paused, X)
    (gap,) = skill.fit_report_.gaps
    assert gap.duration == pytest.approx(2.3, abs=0.01) and abs(gap.phase_jump) == pytest.approx(0.15, abs=0.01)
    assert skill.period_ == pytest.approx(2.0, rel=2e-3)
    assert clean_rms(panel, skill, clean) <= 5e-4


def test_noise_free_cycles_are_differentiated_as_recorded(panel):
    t, X, clean = surfaces.figure8_recording(panel)  # uniform 1 ms, exact, on the surface
    skill = MeshDMP().fit(panel, t, X)
    r = skill.fit_report_
    assert r.uniform and r.smoother == "none" and r.window == 0.0
    assert skill.period_ == pytest.approx(2.0, rel=1e-5)
    assert r.noise < 1e-9 and abs(r.hover_median) < 1e-4
    assert clean_rms(panel, skill, clean) <= 5e-4


def test_a_noise_free_hovering_tool_is_differentiated_at_the_contact_point(panel):
    t, X, clean = surfaces.figure8_recording(panel, hover=0.002)
    skill = MeshDMP().fit(panel, t, X)
    assert skill.fit_report_.smoother == "none" and skill.fit_report_.hover_median == pytest.approx(0.002, abs=1e-4)
    assert clean_rms(panel, skill, clean) <= 1.2e-4  # the tip's speed would give 0.21 mm


def test_a_given_period_is_used_as_given(panel):
    t, X, clean = surfaces.figure8_recording(panel, duration=4.0, jitter=0.2, noise=3e-4, seed=18)
    skill = MeshDMP().fit(panel, t, X, period=2.0)
    assert skill.fit_report_.period_source == "given" and skill.period_ == 2.0
    with pytest.raises(SkillError, match="shorter than one cycle.*given period is 5"):
        MeshDMP().fit(panel, t, X, period=5.0)


def test_one_noisy_cycle_cut_by_hand_is_smoothed_around_the_loop(panel):
    """The issue measured 1.3 mm RMSE for one noisy cycle with raw differences."""
    t, X, clean = surfaces.figure8_recording(panel, duration=2.0, jitter=0.2, noise=3e-4, hover=0.002, seed=2)
    skill = MeshDMP().fit(panel, t, X)
    r = skill.fit_report_
    assert r.period_source == "closed" and r.cycles == 1 and r.smoother == "savitzky-golay"
    assert r.samples_used == round(r.period / r.step)  # periodic smoothing: no end is left out
    assert skill.period_ == pytest.approx(2.0, rel=2e-3)
    assert clean_rms(panel, skill, clean) <= 5e-4


def test_a_little_more_than_one_cycle_is_one_cycle(panel):
    t, X, clean = surfaces.figure8_recording(panel, duration=2.4, jitter=0.2, noise=3e-4, seed=19)
    skill = MeshDMP().fit(panel, t, X)
    assert skill.period_ == pytest.approx(2.0, rel=2e-3) and skill.fit_report_.cycles == 1
    assert skill.fit_report_.cycle_spread is None


# -------------------------------------------------------------------- refusals that teach
def _on_panel(panel, uv):
    return surfaces.lift(panel, [0.0, 0.0, 0.05], uv)


def test_random_walk_is_refused_as_not_repeating(panel):
    rng = np.random.default_rng(2235)
    t = np.arange(10_000) * 1e-3
    X = _on_panel(panel, np.cumsum(rng.normal(0.0, 3e-4, (len(t), 2)), axis=0))
    with pytest.raises(SkillError, match=r"no repeating motion: the best period candidate explains \d+ % of the "
                                         r"variance.*irregular"):
        MeshDMP().fit(panel, t, X)


def test_single_straight_stroke_is_refused(panel):
    rng = np.random.default_rng(2236)
    t = np.arange(2000) * 1e-3
    X = _on_panel(panel, np.column_stack([np.linspace(-0.05, 0.05, len(t)), np.zeros(len(t))]))
    with pytest.raises(SkillError, match="no repeating motion: a single stroke.*never reverses"):
        MeshDMP().fit(panel, t, X + rng.normal(0.0, 3e-4, X.shape))


@pytest.mark.parametrize("noise", [0.0, 3e-4])
def test_less_than_one_cycle_is_refused_as_such(panel, noise):
    t, X, _ = surfaces.figure8_recording(panel, duration=1.6, jitter=0.2, noise=noise, hover=0.002, seed=20)
    with pytest.raises(SkillError, match="shorter than one cycle"):
        MeshDMP().fit(panel, t, X)


def test_cycles_that_disagree_are_refused(panel):
    t, _, _ = surfaces.figure8_recording(panel, jitter=0.2, seed=21)
    size = np.interp(t, np.arange(6) * 2.0 + 1.0, np.random.default_rng(3).uniform(0.3, 1.7, 6))
    X = _on_panel(panel, surfaces.figure8(t, 2.0, 0.04) * size[:, None])
    with pytest.raises(SkillError, match=r"the cycles disagree: .* % of the pattern's size \(at most 30 %\)"):
        MeshDMP().fit(panel, t, X)


def test_a_tool_beyond_the_tolerance_is_refused(panel):
    t, X, _ = surfaces.figure8_recording(panel, hover=1.2 * panel.offset_tolerance)
    with pytest.raises(SkillError, match="from the surface"):
        MeshDMP().fit(panel, t, X)


# -------------------------------------------------------------------- today's demonstrations
def one_period_by_hand(t, X, report) -> D.Demonstration:
    """One period of exact uniform samples as the fit took it before issue 15, written out here:
    the recording itself, periodic central differences, phase ``Omega (t - t0)``, ``T = n dt``,
    every sample used (``report`` is carried along; the fit does not read it)."""
    n = len(t)
    h = float(np.median(np.diff(t)))
    w = 2 * np.pi / (n * h)
    prev, nxt = (np.arange(n) - 1) % n, (np.arange(n) + 1) % n
    return D.Demonstration(t=t, positions=X, velocities=(X[nxt] - X[prev]) / (2 * h), phase=w * (t - t[0]),
                           omega=np.full(n, w), prev=prev, next=nxt, used=np.ones(n, bool), step=h,
                           report=report)


@pytest.mark.parametrize("name, dt", [("panel", 0.002), ("panel", 0.001), ("paper_surface", 0.001)])
def test_one_period_demonstrations_are_taken_exactly_as_before(name, dt):
    """One period of exact uniform samples reaches the fit bit for bit as before issue 15 (the
    demonstration built by hand above), so the weights and the RMSE are those of that
    demonstration: the skill's ``rmse_`` is checked against a one-period rollout of weights learned
    from the hand-built demonstration, measured against the recording itself, sample for sample."""
    from meshdmp.dmp import learn_forcing
    from meshdmp.moving import into_face

    mesh = surfaces.builtin(name)
    t, X = surfaces.figure8_demo(mesh, dt=dt)
    demo = D.prepare_demonstration(mesh, t, X)
    by_hand = one_period_by_hand(t, X, demo.report)
    for field in ("positions", "velocities", "phase", "omega", "prev", "next", "used"):
        np.testing.assert_array_equal(getattr(demo, field), getattr(by_hand, field), err_msg=field)
    assert demo.step == by_hand.step
    r = demo.report
    assert r.period == len(t) * by_hand.step and r.period_source == "closed" and r.cycles == 1
    assert r.smoother == "none"
    skill = MeshDMP().fit(mesh, t, X)
    g = into_face(mesh, mesh.surface_point(X.mean(axis=0)))
    learned = learn_forcing(mesh, by_hand, g, skill.alpha, skill.beta, skill.frame, skill.centres_phase,
                            skill.width)
    np.testing.assert_array_equal(skill.weights_, learned.weights)
    # the reproduction RMSE, measured here: the skill as fitted, with the hand-built demonstration's
    # weights, rolled out over one period on the recording's grid and compared with the recording
    # projected onto the mesh (the fit learns the projections)
    on_mesh = mesh.project_many(X)[2]
    twin = MeshDMP.from_dict(skill.to_dict())
    twin.weights_ = learned.weights
    roll = twin.rollout(mesh, centre=g, duration=skill.period_ - 0.5 * dt, dt=dt)
    assert len(roll.positions) == len(X)
    rmse = float(np.sqrt(np.mean(np.sum((roll.positions - on_mesh) ** 2, axis=1))))
    assert skill.rmse_ == pytest.approx(rmse, rel=1e-9)
    size = float(np.sqrt(np.mean(np.sum((X - X.mean(axis=0)) ** 2, axis=1))))
    # and the figure-8 is reproduced to a small part of its size (measured 0.43-0.47 %)
    assert rmse <= 0.01 * size, f"RMSE {rmse:.3g} = {rmse / size:.3g} of the pattern's RMS size"


# -------------------------------------------------------------------- the pieces
def test_noise_estimate_on_uneven_times():
    rng = np.random.default_rng(7)
    t = np.cumsum(1e-3 * (1 + rng.uniform(-0.2, 0.2, 20_000)))
    X = np.column_stack([0.04 * np.cos(np.pi * t), 0.02 * np.sin(2 * np.pi * t), 0.01 * t])
    assert D.estimate_noise(t, X, [(0, len(t))]) < 1e-10
    assert D.estimate_noise(t, X + rng.normal(0, 5e-4, X.shape), [(0, len(t))]) == pytest.approx(5e-4, rel=0.05)


def test_autocorrelation_finds_the_period_and_least_squares_refines_it():
    h, T = 0.01, 1.7345
    s = np.arange(0, 20.0, h)
    P = np.column_stack([np.cos(2 * np.pi * s / T), 0.3 * np.sin(4 * np.pi * s / T), 0 * s])
    T0, explained, _, _ = D.autocorrelation_period(P, np.ones(len(s), bool), h)
    assert T0 == pytest.approx(T, abs=h) and explained > 0.99
    assert D.refine_period(s, P, T0, s[-1])[0] == pytest.approx(T, rel=1e-6)


def test_gaps_split_the_recording():
    t = np.r_[np.arange(10) * 0.1, 2.0 + np.arange(10) * 0.1]
    gaps, segments = D.find_gaps(t)
    assert gaps == [D.Gap(start=pytest.approx(0.9), duration=pytest.approx(1.1))]
    assert segments == [(0, 10), (10, 20)]


# -------------------------------------------------------------------- skill files and the CLI
def test_skill_file_records_how_it_was_fitted(recording, panel, tmp_path):
    skill = recording[3]
    path = tmp_path / "s.json"
    skill.save(path)
    d = json.loads(path.read_text())
    assert d["version"] == 2 and d["fit"]["cycles"] == skill.fit_report_.cycles
    again = MeshDMP.load(path)
    assert again.fit_report_ == skill.fit_report_
    # a version-1 file (before the fit record) still loads and runs the same
    del d["fit"]
    d["version"] = 1
    path.write_text(json.dumps(d))
    old = MeshDMP.load(path)
    assert old.fit_report_ is None
    np.testing.assert_array_equal(old.rollout(panel, duration=0.2).positions,
                                  skill.rollout(panel, duration=0.2).positions)


def test_cli_fit_prints_what_it_found(panel, tmp_path, capsys):
    t, X, _ = surfaces.figure8_recording(panel, duration=6.0, jitter=0.2, noise=3e-4, hover=0.002, seed=22)
    demo = tmp_path / "recording.csv"
    demo.write_text("t,x,y,z\n" + "\n".join(f"{a:.7f},{x:.7f},{y:.7f},{z:.7f}" for a, (x, y, z) in zip(t, X)))
    out = tmp_path / "skill.json"
    assert main(["fit", "--mesh", "panel", "--demo", str(demo), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "period 2.00" in text and "3.00 cycles recorded" in text and "hover +2" in text
    assert "uneven: resampled" in text and "savitzky-golay" in text
    assert json.loads(out.read_text())["fit"]["period_source"] == "repeat"
    short = tmp_path / "short.csv"
    short.write_text("\n".join(demo.read_text().splitlines()[:1500]))
    assert main(["fit", "--mesh", "panel", "--demo", str(short), "--out", str(out)]) == 1
    assert "shorter than one cycle" in capsys.readouterr().err
