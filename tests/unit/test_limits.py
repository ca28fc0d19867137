"""Motion peaks and limits (meshdmp.limits): analytic motions, and agreement with the bridge."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from meshdmp.errors import LimitExceededError
from meshdmp.limits import MotionLimits, motion_peaks


def _circle(v=0.3, r=0.05, dt=0.001, T=2.0, spin=0.0, spin_amp=0.0, spin_hz=1.0):
    """Circle of radius r at speed v; tool rotating about z by spin_amp sin(2 pi spin_hz t)
    plus a constant rate ``spin`` (rad/s)."""
    t = np.arange(0.0, T, dt)
    w = v / r
    P = np.column_stack([r * np.cos(w * t), r * np.sin(w * t), np.zeros_like(t)])
    V = np.column_stack([-v * np.sin(w * t), v * np.cos(w * t), np.zeros_like(t)])
    ang = spin * t + spin_amp * np.sin(2 * np.pi * spin_hz * t)
    Q = Rotation.from_rotvec(np.outer(ang, [0.0, 0.0, 1.0])).as_quat()
    return t, P, Q, V


def test_peaks_of_a_circle_and_an_oscillating_tool_are_analytic():
    v, r, A, f = 0.3, 0.05, 0.4, 1.5
    t, P, Q, V = _circle(v, r, spin_amp=A, spin_hz=f)
    pk = motion_peaks(t, P, Q, V)
    Om = 2 * np.pi * f
    assert pk.speed.value == pytest.approx(v, rel=1e-5)  # chord / dt vs arc / dt
    assert pk.acceleration.value == pytest.approx(v * v / r, rel=1e-4)
    assert pk.angular_speed.value == pytest.approx(A * Om, rel=1e-4)
    assert pk.angular_acceleration.value == pytest.approx(A * Om**2, rel=1e-3)
    assert pk.step.value == pytest.approx(v * 0.001, rel=1e-5)
    assert pk.angle_step.value == pytest.approx(A * Om * 0.001, rel=1e-4)
    # the angular speed peaks where sin' = cos is extreme: t = k / (2 f)
    assert min(abs(pk.angular_speed.t - k / (2 * f)) for k in range(4)) < 2e-3
    assert pk.angular_speed.t == t[pk.angular_speed.index]


def test_velocity_field_counts_in_the_speed_and_quaternion_sign_does_not():
    t, P, Q, V = _circle()
    V2 = V.copy()
    V2[700] *= 3.0
    pk = motion_peaks(t, P, Q, V2)
    assert (pk.speed.index, pk.speed.value) == (700, pytest.approx(0.9))
    Qflip = Q.copy()
    Qflip[1::2] *= -1
    assert motion_peaks(t, P, Qflip).angular_speed.value == pytest.approx(
        motion_peaks(t, P, Q).angular_speed.value, abs=1e-9)


def test_constant_spin_has_no_angular_acceleration():
    t, P, Q, _ = _circle(spin=2.0)
    pk = motion_peaks(t, P, Q)
    assert pk.angular_speed.value == pytest.approx(2.0, rel=1e-9)
    assert pk.angular_acceleration.value < 1e-6


def test_bad_input_is_refused_clearly():
    t, P, Q, _ = _circle(T=0.01)
    with pytest.raises(ValueError, match="shape|n;"):
        motion_peaks(t, P[:-1], Q)
    t2 = t.copy()
    t2[5] = t2[4]
    with pytest.raises(ValueError, match="increase strictly .sample 5"):
        motion_peaks(t2, P, Q)
    P2 = P.copy()
    P2[3, 0] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        motion_peaks(t, P2, Q)
    one = motion_peaks(t[:1], P[:1], Q[:1])
    assert one.speed.index == -1 and one.speed.value == 0.0


def test_limits_name_the_limit_and_the_sample_and_time_scale_fits():
    t, P, Q, V = _circle(v=0.48, spin_amp=1.0, spin_hz=1.5)  # ~9.4 rad/s tool turn
    lim = MotionLimits()
    pk = motion_peaks(t, P, Q, V)
    bad = lim.violations(pk)
    assert [b.limit for b in bad] == ["max_angular_speed"]
    with pytest.raises(LimitExceededError) as ei:
        lim.check(pk)
    text = str(ei.value)
    assert "max_angular_speed = 6 rad/s" in text
    assert f"at sample {pk.angular_speed.index}" in text
    assert ei.value.violations[0].peak == pk.angular_speed
    s = lim.time_scale(pk)
    assert s == pytest.approx(pk.angular_speed.value / 6.0)
    # the same motion slowed by s (phase t/s, sampled at the same dt) fits
    s *= 1 + 1e-4  # the slower motion is sampled more finely near its peak
    t2, P2, Q2, V2 = _circle(v=0.48 / s, r=0.05, T=2.0 * s, spin_amp=1.0, spin_hz=1.5 / s)
    assert lim.violations(motion_peaks(t2, P2, Q2, V2)) == []
    # accelerations scale as 1/s^2
    lim_a = MotionLimits(max_acceleration=1.0)
    pk_a = motion_peaks(t, P, Q, V)
    assert lim_a.time_scale(pk_a) == pytest.approx(
        max(pk_a.angular_speed.value / 6.0, math.sqrt(pk_a.acceleration.value / 1.0)))


def test_limits_validate_and_read_a_bridge_config():
    from meshdmp.client.bridge import BridgeConfig

    cfg = BridgeConfig()
    lim = MotionLimits.from_dict(cfg.to_dict(), ignore_unknown=True)
    assert lim == MotionLimits()  # one set of defaults
    assert MotionLimits.from_dict(BridgeConfig(max_angular_speed=40.0).to_dict(),
                                  ignore_unknown=True).max_angular_speed == 40.0
    with pytest.raises(ValueError, match="unknown field.*max_sped"):
        MotionLimits.from_dict({"max_sped": 1.0})
    with pytest.raises(ValueError, match="max_speed must be a positive number"):
        MotionLimits(max_speed=-1.0)
    with pytest.raises(ValueError, match="max_acceleration must be a positive number or None"):
        MotionLimits(max_acceleration=float("nan"))
    assert MotionLimits(max_acceleration=None).to_dict()["max_acceleration"] is None


@pytest.mark.parametrize("factor", [0.98, 1.03])
def test_limits_agree_with_the_bridge_validator(factor):
    """A motion that motion_peaks passes, the bridge accepts set-point by set-point; just
    over the angular limit, both refuse (the same finite differences)."""
    from meshdmp.client.bridge import BridgeConfig, SetpointValidator

    # tool turn peaking at factor * 6 rad/s
    A, f = 1.0, factor * 6.0 / (2 * np.pi)
    t, P, Q, V = _circle(v=0.2, spin_amp=A, spin_hz=f, T=1.0)
    lim = MotionLimits()
    ok = not lim.violations(motion_peaks(t, P, Q, V))
    val = SetpointValidator(BridgeConfig())
    rejected = [val.check(k, float(t[k]), P[k], Q[k], V[k]) for k in range(len(t))]
    assert ok == (factor < 1)
    assert (all(r is None for r in rejected)) == ok
    if not ok:
        assert "angular_speed" in rejected
