"""The period of a recording and how its cycles agree (the demonstration's analysis,
:mod:`meshdmp.demonstration`).

:func:`find_period` takes, in order: the period given; the autocorrelation's best repeat
(:func:`autocorrelation_period`) refined by least squares over whole cycles with a linear
drift of the frequency (:func:`refine_period`, on the mean-cycle model of
:func:`mean_cycle_fit`); one closed cycle; a recording of 1 to 1.25 cycles that passes its start
again (:func:`returns_to_start`); else a refusal that says what it found.  The phase runs with
:func:`phase_of`; across gaps :func:`align_parts` re-aligns each part's phase; a recording of
fewer than two cycles is measured by :func:`closing_mismatch`.
"""

from __future__ import annotations

import numpy as np

from .demonstration_smoothing import SG_ORDER, savgol_window, segment_runs
from .errors import SkillError

__all__ = [
    "CLOSE_TOL",
    "HARMONICS",
    "MAX_DRIFT",
    "MIN_EXPLAINED",
    "align_parts",
    "autocorrelation_period",
    "closing_mismatch",
    "find_period",
    "mean_cycle_fit",
    "one_period_grid",
    "phase_of",
    "phase_offsets",
    "refine_period",
    "returns_to_start",
    "velocity_decorrelation",
]

# scipy.signal (~0.8 s), scipy.interpolate and scipy.optimize (~0.2 s) are imported inside the
# functions that use them: `import meshdmp` (0.8 s with numba) is paid by every client and the
# bridge, which never prepare a recording; only a fit does (meshdmp.demonstration).

#: a period candidate must explain at least this fraction of the variance
MIN_EXPLAINED = 0.5
#: one closed cycle: the end meets the start within this fraction of the pattern's size
CLOSE_TOL = 0.1
#: the frequency may drift by at most this fraction over the recording (a slow drift)
MAX_DRIFT = 0.05
#: Fourier harmonics of the mean cycle used to refine the period and measure the spread
HARMONICS = 10
#: at most this many grid samples in the least-squares period refinement (evenly thinned)
_REFINE_SAMPLES = 4000


def _masked_lag_mismatch(P: np.ndarray, valid: np.ndarray):
    """Mean ``|P(t + lag) - P(t)|^2`` over valid pairs and the number of pairs, per lag (FFT)."""
    n = len(P)
    m = valid.astype(float)
    Z = np.where(valid[:, None], P, 0.0)
    L = 1 << int(np.ceil(np.log2(2 * n)))

    def corr(a, b):  # sum_k a_k b_{k+lag}
        return np.fft.irfft(np.conj(np.fft.rfft(a, L)) * np.fft.rfft(b, L), L)[:n]

    sq = (Z**2).sum(axis=1)
    pairs = corr(m, m)
    cross = sum(corr(Z[:, c], Z[:, c]) for c in range(P.shape[1]))
    msd = (corr(sq, m) + corr(m, sq) - 2 * cross) / np.maximum(pairs, 1.0)
    return msd, np.rint(pairs)


def autocorrelation_period(P: np.ndarray, valid: np.ndarray, h: float):
    """The best repeat of a uniformly sampled motion: ``(period s or None, explained, lags s,
    explained per lag)``.

    ``explained(lag) = 1 - mean|P(t + lag) - P(t)|^2 / (2 var P)``: 1 for an exact repeat,
    ``1 - noise^2 / var`` for a noisy one.  Candidates are local maxima after the first lag
    where it turns negative (a periodic motion's average over a period is 0), whose overlap is
    at least a quarter of the lag; the smallest lag within 0.05 of the best wins (not 2T).
    The peak is refined by a parabola through its neighbours."""
    Pv = P[valid]
    var = float(np.mean(np.sum((Pv - Pv.mean(axis=0)) ** 2, axis=1)))
    msd, pairs = _masked_lag_mismatch(P - Pv.mean(axis=0), valid)
    ex = 1.0 - msd / (2.0 * max(var, 1e-300))
    lags = np.arange(len(P))
    ok = pairs >= np.maximum(0.25 * lags, 8)
    ok[0] = False
    neg = np.flatnonzero(ex < 0)
    if not len(neg):
        return None, float("nan"), lags * h, ex
    first = int(neg[0])
    last = int(np.flatnonzero(ok)[-1]) if ok.any() else 0
    ks = np.arange(first + 1, max(first + 1, last))
    cand = ks[ok[ks] & (ex[ks] >= ex[ks - 1]) & (ex[ks] >= ex[ks + 1])].tolist()
    if not cand:
        return None, float(np.max(ex[first:last + 1])) if last > first else float("nan"), lags * h, ex
    best = max(ex[k] for k in cand)
    k = next(k for k in cand if ex[k] >= best - 0.05)
    a, b, c = ex[k - 1], ex[k], ex[k + 1]
    den = a - 2 * b + c
    off = 0.5 * (a - c) / den if den < 0 else 0.0
    return (k + float(np.clip(off, -0.5, 0.5))) * h, float(ex[k]), lags * h, ex


def phase_of(s: np.ndarray, period: float, drift: float, span: float) -> tuple[np.ndarray, np.ndarray]:
    """``phi(s)`` and ``dphi/ds`` for the frequency ``(1 + drift (s/span - 1/2)) / period``
    (``s`` s since the first sample; ``period`` is the mean period)."""
    span = max(span, 1e-12)
    w = 2 * np.pi / period
    return w * (s + drift * (s * s / (2 * span) - s / 2)), w * (1 + drift * (s / span - 0.5))


def _cycle_model(phi: np.ndarray, s_rel: np.ndarray, harmonics: int) -> np.ndarray:
    """Design matrix of the mean cycle: constant, linear centre drift, Fourier harmonics."""
    B = np.empty((len(phi), 2 + 2 * harmonics))
    B[:, 0], B[:, 1] = 1.0, s_rel - 0.5
    zk = np.cumprod(np.broadcast_to(np.exp(1j * phi)[:, None], (len(phi), harmonics)), axis=1)
    B[:, 2::2], B[:, 3::2] = zk.real, zk.imag  # cos k phi, sin k phi
    return B


def mean_cycle_fit(s, P, phi, span, harmonics=HARMONICS):
    """Least squares of ``P`` on the mean cycle + a linear centre drift: ``(coefficients,
    residuals (n, 3))``."""
    B = _cycle_model(phi, s / max(span, 1e-12), harmonics)
    try:  # normal equations: the columns are nearly orthogonal over whole cycles
        C = np.linalg.solve(B.T @ B, B.T @ P)
    except np.linalg.LinAlgError:
        C, *_ = np.linalg.lstsq(B, P, rcond=None)
    return C, P - B @ C


def refine_period(s, P, period0, span, drift=True, harmonics=HARMONICS):
    """Least squares over whole cycles: the mean period and frequency drift (at most
    ``MAX_DRIFT``) minimising the residual of the mean-cycle model (variable projection,
    Nelder-Mead from ``period0``).

    Returns ``(period, drift)``."""
    from scipy.optimize import minimize  # lazy: see the note above

    step = max(1, len(s) // _REFINE_SAMPLES)
    ss, PP = s[::step], P[::step]

    def rss(x):
        T = period0 * (1 + 1e-3 * x[0])
        d = 1e-2 * x[1] if drift else 0.0
        if T <= 0 or abs(d) > MAX_DRIFT:  # a slow drift only: a jump of phase is not one
            return np.inf
        phi, _ = phase_of(ss, T, d, span)
        return float(np.sum(mean_cycle_fit(ss, PP, phi, span, harmonics)[1] ** 2))

    x0 = np.zeros(2 if drift else 1)
    simplex = np.vstack([x0, np.eye(len(x0))])
    f = rss if drift else (lambda x: rss([x[0], 0.0]))
    r = minimize(f, x0, method="Nelder-Mead", options={
        "initial_simplex": simplex, "xatol": 1e-2, "fatol": 1e-7 * f(x0), "maxiter": 300})
    if not (r.fun <= f(x0) and abs(r.x[0]) <= 50.0):  # never worse than the candidate, within 5 %
        return float(period0), 0.0
    T = period0 * (1 + 1e-3 * r.x[0])
    return float(T), float(1e-2 * r.x[1]) if drift else 0.0


def returns_to_start(P: np.ndarray, valid: np.ndarray, h: float, tol: float) -> float | None:
    """The time (s from the first sample) at which a motion of 1 to 1.25 cycles passes its
    start again, in the same direction, within ``tol`` (m); None if it does not (the lag
    analysis needs an overlap of a quarter cycle, so this covers the rest)."""
    n = len(P)
    k = np.arange(int(0.75 * n), n - 1)
    k = k[valid[k] & valid[k + 1]]
    if not len(k) or not (valid[0] and valid[1]):
        return None
    d = np.linalg.norm(P[k] - P[0], axis=1)
    v0 = P[1] - P[0]
    same = (P[k + 1] - P[k]) @ v0 > 0
    if not (same & (d <= tol)).any():
        return None
    j = int(k[np.argmin(np.where(same, d, np.inf))])
    return j * h


def phase_offsets(s, P, phase, C, runs, span, samples: int = 2000) -> np.ndarray:
    """Per segment, the phase shift (cycles, in [-0.5, 0.5)) that best fits its samples to the
    mean cycle ``C`` (least squares on a grid of 1/400 cycle): 0 for each when the motion ran
    on through the gaps, different ones when it paused there.  Shape (len(runs),)."""
    shifts = np.arange(-200, 200) / 400.0
    out = np.zeros(len(runs))
    for j, (a, b) in enumerate(runs):
        k = np.arange(a, b, max(1, (b - a) // samples))
        if len(k) < 8:
            continue
        err = [np.sum((P[k] - _cycle_model(phase[k] + 2 * np.pi * u, s[k] / max(span, 1e-12), (len(C) - 2) // 2)
                       @ C) ** 2) for u in shifts]
        i = int(np.argmin(err))
        e0, e1, e2 = err[i - 1], err[i], err[(i + 1) % len(err)]
        den = e0 - 2 * e1 + e2
        out[j] = shifts[i] + (0.5 * (e0 - e2) / den / 400.0 if den > 0 else 0.0)
    return out


def align_parts(s, P, phase, runs, trim: int, span: float) -> list:
    """Across gaps the motion may have paused: shift each part's ``phase`` (in place) by the
    least-squares offset that fits it to the mean cycle of the longest part; returns the phase
    jump at each gap (cycles, ~0 where samples were merely lost)."""
    a, b = max(runs, key=lambda r: r[1] - r[0])
    ref = np.arange(a + trim, b - trim)
    C_ref = mean_cycle_fit(s[ref], P[ref], phase[ref], span)[0]
    off = phase_offsets(s, P, phase, C_ref, [(x + trim, y - trim) for x, y in runs], span)
    off -= off[runs.index((a, b))]
    for (x, y), o in zip(runs, off):
        phase[x:y] += 2 * np.pi * o
    return np.diff(off).tolist()


def velocity_decorrelation(V: np.ndarray, h: float) -> float | None:
    """The first lag (s) at which ``sum v(t) . v(t + lag)`` turns negative, or None (the
    direction never reverses: a stroke)."""
    n = len(V)
    L = 1 << int(np.ceil(np.log2(2 * n)))
    F = np.fft.rfft(V, L, axis=0)
    c = np.fft.irfft((np.conj(F) * F).sum(axis=1), L)[: n // 2]
    neg = np.flatnonzero(c < 0)
    return float(neg[0] * h) if len(neg) else None


def _refuse_not_periodic(P, valid, h, explained, size, duration):
    """The teaching refusal for a recording that neither repeats nor closes."""
    from scipy.signal import savgol_filter  # lazy: see the note above

    Pv = P[valid]
    win = savgol_window(Pv, [(0, len(Pv))], h, max_window=int(duration / (8 * h)) | 1)
    V = savgol_filter(Pv, win, SG_ORDER, deriv=1, delta=h, axis=0, mode="interp") if win < len(Pv) \
        else np.gradient(Pv, h, axis=0)
    tau = velocity_decorrelation(V, h)
    end = float(np.linalg.norm(Pv[-1] - Pv[0]))
    length = float(np.linalg.norm(np.diff(Pv, axis=0), axis=1).sum())
    best = ("no lag brings it back onto itself" if not np.isfinite(explained)
            else f"the best period candidate explains {100 * max(explained, 0.0):.0f} % of the variance "
                 f"(at least {100 * MIN_EXPLAINED:.0f} % needed)")
    if tau is None:
        raise SkillError(
            f"no repeating motion: a single stroke — over {duration:.3g} s the recording moves one way (its "
            f"direction never reverses; it ends {end:.3g} m from its start after {length:.3g} m of path); "
            "a rhythmic skill needs at least one whole cycle, preferably several")
    if tau < duration / 8:
        raise SkillError(
            f"no repeating motion: {best}; the motion is irregular (its velocity decorrelates within "
            f"{tau:.3g} s over {duration:.3g} s) and does not return to its start (it ends {end:.3g} m from it, "
            f"{100 * end / max(size, 1e-300):.0f} % of its size): record several cycles of one pattern")
    raise SkillError(
        f"the recording is shorter than one cycle: {duration:.3g} s of smooth motion that neither repeats "
        f"({best}) nor returns to its start (it ends {end:.3g} m from it, {100 * end / max(size, 1e-300):.0f} % "
        "of its size); record at least one whole cycle, preferably several")


def closing_mismatch(s, Yg, P, V, phase, omega, used, size, window: int) -> tuple[float, float, float]:
    """How a recording of about one cycle closes: ``(position, velocity, regular)``.

    ``position`` and ``velocity``: how far the motion one period (2 pi of phase) after a
    sample is from that sample, as fractions of the pattern's ``size`` and of the RMS speed.
    Over the overlap of a recording longer than a period, the RMS over the sample pairs one
    period apart (smoothed positions ``P`` and velocities ``V``); for one period (a closed
    cycle: no overlap), the jump in position and velocity across the seam: the end of the
    gridded recording ``Yg`` moved back by one period and its start (``window`` samples each:
    the smoothing window, which fits a cubic to the noise; at least 8) fitted by one cubic
    plus a step and a ramp on the end's side, which are the jump.
    ``regular``: the fraction of the velocity's variance that the mean cycle (HARMONICS
    harmonics of the phase) explains: ~1 for a pattern, ~0 for a random walk, whose velocity
    does not repeat although its positions may pass by the start."""
    n = len(P)
    rms = lambda x: float(np.sqrt(np.mean(np.sum(x ** 2, axis=1))))  # noqa: E731
    speed = max(rms(V[used]), 1e-300)
    Vu = V[used]
    res = mean_cycle_fit(s[used], Vu, phase[used], float(s[-1] - s[0]))[1]
    regular = 1.0 - rms(res) ** 2 / max(rms(Vu - Vu.mean(axis=0)) ** 2, 1e-300)
    k = np.flatnonzero(phase + 2 * np.pi <= phase[-1])
    w = int(min(max(8, window), n // 2))
    if len(k) >= w:  # an overlap of a smoothing window or more: compare the samples in it
        # (shorter, e.g. a cycle recorded with its closing sample, it holds only the smoothed
        # recording's two ends, whose velocities are the smoother's edge estimates: the seam
        # fit below measures such a recording)
        f = np.interp(phase[k] + 2 * np.pi, phase, np.arange(n, dtype=float))
        i = np.minimum(f.astype(np.int64), n - 2)
        a = (f - i)[:, None]
        dp = (1 - a) * P[i] + a * P[i + 1] - P[k]
        dv = (1 - a) * V[i] + a * V[i + 1] - V[k]
        return rms(dp) / size, rms(dv) / speed, regular
    # one period: the end, one period back, and the start are one smooth motion unless there is a
    # jump across the seam: a cubic through both, plus a jump in position and velocity at the end
    # A jump is one at every scale: measured over the smoothing window (8 samples at least) and
    # over a twentieth of the period, the smaller of the two counts. On a faceted mesh a few
    # samples can see the path's kink where it crosses an edge (the sphere's figure-8: 53 % of
    # its speed over 8 samples), and a cubic over a long window its own model error.
    end = s[-1] + (phase[0] + 2 * np.pi - phase[-1]) / omega[-1]  # one period after the start
    jumps = []
    for w in sorted({w, int(min(max(8, n // 20), n // 2))}):
        tau = np.concatenate([s[:w] - s[0], s[n - w:] - end])
        e = np.r_[np.zeros(w), np.ones(w)]
        B = np.column_stack([np.ones(2 * w), tau, tau ** 2, tau ** 3, e, e * tau])
        c = np.linalg.lstsq(B, np.concatenate([Yg[:w], Yg[n - w:]]), rcond=None)[0]
        jumps.append((float(np.linalg.norm(c[4])) / size, float(np.linalg.norm(c[5])) / speed))
    return min(j[0] for j in jumps), min(j[1] for j in jumps), regular


def _lag_grid(tg: np.ndarray, Yg: np.ndarray, h: float, gapped: bool):
    """``(P, valid)``: the segments on one grid over the whole span (gaps masked out)."""
    if not gapped:
        return Yg, np.ones(len(tg), dtype=bool)
    span_n = int(np.floor((tg[-1] - tg[0]) / h + 1e-9)) + 1
    idx = np.rint((tg - tg[0]) / h).astype(np.int64).clip(0, span_n - 1)
    full = np.zeros((span_n, 3))
    valid = np.zeros(span_n, dtype=bool)
    full[idx], valid[idx] = Yg, True
    return full, valid


def find_period(tg, Yg, h, duration, uniform, gapped, size, period=None):
    """The period of a gridded recording: ``(period s, frequency drift, source, closed)``.

    In order: the ``period`` given (``closed`` when it is one period of uniform samples); the
    autocorrelation's best repeat, refined by least squares over whole cycles (``"repeat"``);
    one closed cycle, whose last sample meets the first moving the same way (``"closed"``,
    ``T = n dt`` for uniform samples); a recording of 1 to 1.25 cycles that passes its start
    again (``"repeat"``).  Otherwise a :class:`SkillError` saying what was found."""
    s = tg - tg[0]
    if period is not None:
        period = float(period)
        if not (np.isfinite(period) and period > 0):
            raise SkillError(f"period must be a positive number of seconds, got {period}")
        if duration + h < period * (1 - 1e-6):
            raise SkillError(
                f"the recording is shorter than one cycle: it lasts {duration + h:.4g} s (with its last "
                f"step), the given period is {period:.4g} s")
        closed = uniform and abs(duration + h - period) <= 0.5 * h
        return (len(tg) * h if closed else period), 0.0, "given", closed  # closed: wraps with one step
    full, valid = _lag_grid(tg, Yg, h, gapped)
    T0, explained, _, _ = autocorrelation_period(full, valid, h)
    if T0 is not None and explained >= MIN_EXPLAINED:
        if gapped:  # the longest part, which the motion ran through without a pause
            runs = segment_runs(np.cumsum(np.r_[0, np.diff(tg) > 1.5 * h]))
            a, b = max(runs, key=lambda r: r[1] - r[0])
            if tg[b - 1] - tg[a] >= 2 * T0:
                T, drift = refine_period(s[a:b] - s[a], Yg[a:b], T0, tg[b - 1] - tg[a])
                return T, drift, "repeat", False
        T, drift = refine_period(s, Yg, T0, duration)
        return T, drift, "repeat", False
    # one closed cycle (directions over 1 % of the samples, so that noise does not decide them)
    j = max(1, len(Yg) // 100)
    v0, v_end = Yg[j] - Yg[0], Yg[-1] - Yg[-1 - j]
    same_way = float(v0 @ v_end) > 0.5 * np.linalg.norm(v0) * np.linalg.norm(v_end)
    if not gapped and np.linalg.norm(Yg[-1] - Yg[0]) <= CLOSE_TOL * size and same_way:
        return (len(tg) * h if uniform else duration + h), 0.0, "closed", True
    back = returns_to_start(full, valid, h, CLOSE_TOL * size)
    if back is not None:
        return refine_period(s, Yg, back, duration, drift=False)[0], 0.0, "repeat", False
    _refuse_not_periodic(full, valid, h, explained, size, duration)


def one_period_grid(t, arrays, period: float):
    """Arrays (n, c) of one closed cycle on a grid of exactly one period (cubic spline through
    the samples extended periodically): ``(step, grid times, [arrays])``."""
    from scipy.interpolate import make_interp_spline  # lazy: see the note above

    n = max(8, int(round(period / np.median(np.diff(t)))))
    h = period / n
    tg = t[0] + h * np.arange(n)
    ext = np.concatenate([t - period, t, t + period])
    return h, tg, [make_interp_spline(ext, np.concatenate([A, A, A]), k=3, axis=0)(tg) for A in arrays]
