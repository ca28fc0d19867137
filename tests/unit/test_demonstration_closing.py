"""Fewer than two recorded cycles (issue 18): the recording must close and be regular to be a
skill.  With fewer than two cycles the explained variance compares a cycle with itself, so a
10 s random walk that passed near its start was accepted as a ~1-cycle skill "explaining 95 %".

The walks are those of ``test_demonstration.py`` (steps of 0.3 mm per ms on the ``panel``), at
seeds that the period search alone accepted (as 1.01 to 1.97 cycles explaining 81-98 %)."""

from __future__ import annotations

import numpy as np
import pytest

from meshdmp import MeshDMP, SkillError, surfaces
from meshdmp import demonstration as D


@pytest.fixture(scope="module")
def panel():
    return surfaces.builtin("panel")


def walk(panel, seed: int):
    rng = np.random.default_rng(seed)
    t = np.arange(10_000) * 1e-3
    return t, surfaces.lift(panel, [0.0, 0.0, 0.05], np.cumsum(rng.normal(0.0, 3e-4, (len(t), 2)), axis=0))


@pytest.mark.parametrize("seed", [51, 148, 24, 210])  # taken as 1.03, 1.06, 1.33, 1.97 cycles
def test_random_walks_passing_near_their_start_are_refused(panel, seed):
    t, X = walk(panel, seed)
    with pytest.raises(SkillError) as exc:
        D.prepare_demonstration(panel, t, X)
    msg = str(exc.value)
    assert msg.startswith("no closed cycle: 1.") and "fewer than two" in msg
    assert "it does not close" in msg and "it is irregular" in msg
    assert "record one whole cycle" in msg


def _cycle_with_closing_sample(t, X):
    h = t[1] - t[0]
    return np.r_[t, t[-1] + h], np.vstack([X, X[:1]])


@pytest.mark.parametrize("name", ["panel", "paper_surface", "fender"])
@pytest.mark.parametrize("closing", [False, True], ids=["without-closing-sample", "with-closing-sample"])
def test_one_clean_cycle_is_still_a_skill(name, closing):
    mesh = surfaces.builtin(name)
    t, X = surfaces.fender_ellipse_demo(mesh) if name == "fender" else surfaces.figure8_demo(mesh)
    period = len(t) * (t[1] - t[0])
    if closing:
        t, X = _cycle_with_closing_sample(t, X)
    r = D.prepare_demonstration(mesh, t, X).report
    assert r.period_source == "closed" and r.cycles == 1
    assert r.period == pytest.approx(period, rel=1e-9)
    c = r.closure
    assert c["position"] <= 1e-2 and c["velocity"] <= 0.1 and c["regular"] >= 0.99, c  # 0.05: fender


@pytest.mark.parametrize("closing", [False, True], ids=["without-closing-sample", "with-closing-sample"])
def test_one_noisy_hand_cut_cycle_is_still_a_skill(panel, closing):
    t, X, clean = surfaces.figure8_recording(panel, duration=2.0, jitter=0.2, noise=3e-4, seed=2)
    if closing:  # the sample at t = 2 s, where the cycle closes (with its own noise)
        t = np.r_[t, 2.0]
        X = np.vstack([X, clean(np.array([2 * np.pi]))[0] + np.random.default_rng(1).normal(0, 3e-4, 3)])
    skill = MeshDMP().fit(panel, t, X)
    r = skill.fit_report_
    assert r.period_source == "closed" and skill.period_ == pytest.approx(2.0, rel=2e-3)
    assert r.closure["position"] < D.CLOSE_TOL and r.closure["velocity"] < D.CLOSE_VELOCITY_TOL
    assert r.closure["regular"] > D.MIN_REGULAR
    assert "closes within" in r.summary()


def test_a_little_more_than_one_cycle_closes_over_its_overlap(panel):
    t, X, _ = surfaces.figure8_recording(panel, duration=2.4, jitter=0.2, noise=3e-4, seed=19)
    r = D.prepare_demonstration(panel, t, X).report
    assert r.period_source == "repeat" and r.cycles == 1
    assert r.closure["position"] < 0.2 * D.CLOSE_TOL and r.closure["velocity"] < 0.2 * D.CLOSE_VELOCITY_TOL


def test_a_pattern_that_changes_before_it_repeats_does_not_close(panel):
    # 1.5 cycles of a figure-8 whose second half-cycle is 1.6 times as large: regular, but one
    # period after a point it is elsewhere
    t = np.arange(3000) * 1e-3
    size = np.where(t < 2.0, 1.0, 1.6)
    size = np.convolve(np.r_[np.ones(100), size, np.full(100, 1.6)], np.ones(201) / 201, "valid")
    X = surfaces.lift(panel, [0.0, 0.0, 0.05], surfaces.figure8(t, 2.0, 0.04) * size[:, None])
    with pytest.raises(SkillError, match=r"no closed cycle: 1\.[45]\d cycles.*it does not close"):
        D.prepare_demonstration(panel, t, X)


def test_two_cycles_or_more_need_no_closure(panel):
    t, X, _ = surfaces.figure8_recording(panel, duration=6.0, jitter=0.2, noise=3e-4, seed=22)
    assert D.prepare_demonstration(panel, t, X).report.closure is None
