"""From a recording to a demonstration: the samples :meth:`MeshDMP.fit` learns from (paper §III-D).

A kinesthetic recording is several cycles of a hand-guided tool, with uneven timestamps, noise,
a tool tip that hovers above the part and a rhythm that drifts.  :func:`prepare_demonstration`
analyses it and returns the samples the fit inverts (eqs. 15-16), with a :class:`FitReport`
saying what it found::

    recording t (n,), X (n, 3)
      check_recording      shapes, finite, t strictly increasing
      find_gaps            steps longer than GAP_STEPS median steps split it into parts (reported)
      project_recording    foot points on the mesh; the hover (signed offset along the face
                           normal): median and spread; samples beyond Mesh.offset_tolerance refused
      estimate_noise       per-coordinate noise from the recorded samples (4-neighbour residuals)
      resample             a uniform grid at the median step, per part (a cubic spline through
                           the samples; never across a gap); a uniform recording is its own grid
      find_period          the request's period, or the autocorrelation's best repeat (refined
                           by least squares over whole cycles, with a linear drift of the
                           frequency), or one closed cycle; else a refusal that says what it found
      differentiate        Savitzky-Golay (cubic, window by generalised cross-validation, i.e.
                           fitted to the noise) of the foot points: positions and velocities;
                           a noise-free recording is differentiated as recorded (finite
                           differences, the paper's Cartesian samples), which keeps exact
                           demonstrations exactly as they were fitted before
      align_parts          across a gap, each part's phase re-aligned by least squares (a pause)
      mean_cycle_fit       explained variance, cycle-to-cycle spread, centre drift; refusals
      closing_mismatch     fewer than two cycles: it must close (position and velocity one period
                           after the start) and be regular (its velocity one repeating cycle)
    -> Demonstration: grid samples, their phase and Omega, which ones the fit uses

**Resampled, not fitted on the given times**: the fit runs on the uniform grid (the median
step), so its finite differences and least squares are those of a uniform demonstration.
One period of uniform samples (today's demonstrations) is its own grid: nothing changes for it.

**Phase**: ``phi(t) = 2 pi int_0^t 1/T(s) ds`` with ``1/T(s)`` linear in time (a period that
drifts slowly); the phase runs through every cycle, so all complete cycles enter one least
squares fit of the forcing term, each sample with its own ``Omega = dphi/dt``.  Phase 0 is the
first sample the fit uses (samples within half a smoothing window of a segment's end are left
out: their derivatives are one-sided).

**Hover**: samples within ``Mesh.offset_tolerance`` (default 5 % of the mesh's diagonal, 29 mm
on the ``panel``) above or below the part are projected onto it; the signed offset's median and
spread are reported.  The derivatives of a smoothed recording are those of its foot points, so
a hovering tool's speed is the contact point's (not ``1 + h * curvature`` times it); so are a
noise-free recording's when it hovers (its offset's median is over ``HOVERING`` times its spread).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from .errors import SkillError

# scipy.signal (~0.8 s), scipy.interpolate and scipy.optimize (~0.2 s) are imported inside the
# functions that use them: `import meshdmp` (0.8 s with numba) is paid by every client and the
# bridge, which never prepare a recording; only a fit does.

#: a step longer than this many median steps is a gap (reported; never interpolated across)
GAP_STEPS = 5.0
#: a recording is uniform when no step differs from the median by more than this fraction
UNIFORM = 1e-3
#: a period candidate must explain at least this fraction of the variance
MIN_EXPLAINED = 0.5
#: cycles may differ from their mean by at most this fraction of the pattern's size (RMS)
MAX_SPREAD = 0.3
#: one closed cycle: the end meets the start within this fraction of the pattern's size
CLOSE_TOL = 0.1
#: fewer than two cycles must close: one period after a point, the velocity within this
#: fraction of the RMS speed of that point's (and the position within CLOSE_TOL of the size).
#: Measured (figure-8 recordings on the panel, 0.3 mm noise): 0.02-0.1 over the overlap of 1.05
#: to 2 cycles, up to 0.36 across the seam of one closed cycle (estimated from the samples
#: beside it); random walks that pass by their start: 1.27-1.51
CLOSE_VELOCITY_TOL = 0.5
#: ... and be regular: the mean cycle explains at least this fraction of the velocity's variance
#: (measured: 0.979-0.9999 for figure-8 recordings, 0.002-0.007 for random walks)
MIN_REGULAR = 0.9
#: noise-free: finite differences pass less than this fraction of the pattern's acceleration
NOISE_FREE = 1e-3
#: the frequency may drift by at most this fraction over the recording (a slow drift)
MAX_DRIFT = 0.05
#: the tool hovers when its offset's median exceeds this many times its spread (a steady offset,
#: unlike a mesh's chord error, which scatters both ways)
HOVERING = 3.0
#: Fourier harmonics of the mean cycle used to refine the period and measure the spread
HARMONICS = 10
#: at most this many grid samples in the least-squares period refinement (evenly thinned)
_REFINE_SAMPLES = 4000
#: the polynomial order of the Savitzky-Golay smoother
SG_ORDER = 3


@dataclass(frozen=True)
class Gap:
    """A stretch without samples: ``start`` (s, the last sample before it), ``duration`` (s),
    and ``phase_jump`` (cycles): how far the motion's phase after it is from running on (0 when
    samples were lost while the motion went on; a pause shows as a jump, and is followed)."""

    start: float
    duration: float
    phase_jump: float = 0.0


@dataclass
class FitReport:
    """What :func:`prepare_demonstration` found in a recording (SI units; JSON-able via
    :meth:`to_dict`)."""

    samples: int  #: recorded samples
    duration: float  #: s, first to last sample
    step: float  #: s, median sample step
    uniform: bool  #: the timestamps were uniform (else resampled onto a uniform grid)
    gaps: list  #: :class:`Gap` list (steps longer than GAP_STEPS median steps)
    period: float  #: s, the period found (the mean over the recording) or given
    period_source: str  #: "given", "repeat" (autocorrelation + least squares) or "closed"
    explained: float  #: fraction of the recording's variance the mean cycle explains
    cycles: int  #: complete cycles recorded
    cycles_recorded: float  #: the recording's length in periods (with its last step)
    period_drift: float  #: relative change of the period from the first to the last sample
    centre_drift: float  #: m, how far the cycles' centre moves over the recording
    cycle_spread: float | None  #: m RMS, the cycles around their mean cycle (None for one cycle)
    noise: float  #: m, estimated position noise per coordinate
    smoother: str  #: "none" (noise-free: finite differences) or "savitzky-golay"
    window: float  #: s, smoothing window (0 without smoothing)
    hover_median: float  #: m, median signed offset of the samples from the mesh (+ = above)
    hover_spread: float  #: m, robust spread (1.4826 MAD) of that offset
    offset_tolerance: float  #: m, the mesh's tolerance (farther samples are refused)
    samples_used: int  #: grid samples the fit uses
    origin: float  #: s, recording time of phase 0
    size: float = field(default=0.0)  #: m, RMS distance of the pattern from its centre
    #: fewer than two cycles recorded: how it closes, ``{"position": fraction of the size,
    #: "velocity": fraction of the RMS speed, "regular": fraction of the velocity's variance the
    #: mean cycle explains}`` (see :func:`closing_mismatch`); None with two cycles or more
    closure: dict | None = None

    def to_dict(self) -> dict:
        d = asdict(self)
        d["gaps"] = [{"start": g.start, "duration": g.duration, "phase_jump": g.phase_jump} for g in self.gaps]
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "FitReport":
        d = dict(d)
        d["gaps"] = [Gap(float(g["start"]), float(g["duration"]), float(g.get("phase_jump", 0.0)))
                     for g in d.get("gaps", [])]
        names = set(cls.__dataclass_fields__)
        return cls(**{k: v for k, v in d.items() if k in names})

    def summary(self) -> str:
        """One paragraph for people (the CLI prints it)."""
        src = {"given": "given", "repeat": "found", "closed": "one closed cycle"}[self.period_source]
        lines = [
            f"{self.samples} samples over {self.duration:.3f} s (median step {self.step * 1e3:.3g} ms, "
            f"{'uniform' if self.uniform else 'uneven: resampled to the median step'}); "
            f"{len(self.gaps)} gap(s)" + (f", longest {max(g.duration for g in self.gaps):.3g} s, phase "
                                        f"jumps up to {max(abs(g.phase_jump) for g in self.gaps):.3f} cycles"
                                        if self.gaps else ""),
            f"period {self.period:.4f} s ({src}), {self.cycles_recorded:.2f} cycles recorded, "
            f"{self.cycles} complete, explains "
            f"{100 * self.explained:.2f} % of the variance; period drift {100 * self.period_drift:+.2f} %, "
            f"centre drift {self.centre_drift * 1e3:.3g} mm",
            f"noise {self.noise * 1e3:.3g} mm per coordinate, smoother {self.smoother}"
            + (f" ({self.window * 1e3:.0f} ms window)" if self.window else "")
            + ("" if self.cycle_spread is None else f", cycle-to-cycle spread {self.cycle_spread * 1e3:.3g} mm RMS")
            + ("" if self.closure is None else
               f"; one period on it closes within {100 * self.closure['position']:.2g} % of its size, "
               f"velocity within {100 * self.closure['velocity']:.2g} % of its speed, and the cycle "
               f"explains {100 * self.closure['regular']:.2f} % of its velocity"),
            f"hover {self.hover_median * 1e3:+.3g} mm (spread {self.hover_spread * 1e3:.3g} mm, tolerance "
            f"{self.offset_tolerance * 1e3:.3g} mm); {self.samples_used} samples used from t = {self.origin:.3f} s",
        ]
        return "\n".join(lines)


@dataclass
class Demonstration:
    """Uniform samples ready for the fit (arrays of one row per grid sample).

    Attributes
    ----------
    t : array, shape (n,)
        Grid times (s, recording clock).
    positions : array, shape (n, 3)
        Positions to project onto the mesh (the recording, or its smoothed foot points).
    velocities : array, shape (n, 3)
        Their time derivative (m/s), before projection onto the tangent planes.
    phase : array, shape (n,)
        Canonical phase (rad), 0 at the first used sample.
    omega : array, shape (n,)
        ``dphi/dt`` (rad/s) at each sample.
    prev, next : array of int, shape (n,)
        Neighbours for central differences (wrapping for one closed cycle; a segment's end is
        its own neighbour, and is not used).
    used : array of bool, shape (n,)
        The samples the fit learns from.
    step : float
        Grid step (s).
    report : FitReport
    """

    t: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    phase: np.ndarray
    omega: np.ndarray
    prev: np.ndarray
    next: np.ndarray
    used: np.ndarray
    step: float
    report: FitReport


# ------------------------------------------------------------------ checks and layout
def check_recording(t, positions) -> tuple[np.ndarray, np.ndarray]:
    """``(t (n,), X (n, 3))`` as float arrays, or a :class:`SkillError` naming what is wrong.

    ``t`` must increase strictly; a last sample repeating the first (a closed loop written
    out) is dropped."""
    t = np.asarray(t, dtype=float).reshape(-1)
    X = np.asarray(positions, dtype=float)
    if X.ndim != 2 or X.shape[1] != 3:
        raise SkillError(f"positions must have shape (n, 3), got {X.shape}")
    if len(t) != len(X):
        raise SkillError(f"t has {len(t)} samples but positions has {len(X)}")
    if len(t) < 8:
        raise SkillError(f"a demonstration needs at least 8 samples of one period, got {len(t)}")
    bad = np.flatnonzero(~(np.isfinite(t) & np.isfinite(X).all(axis=1)))
    if len(bad):
        raise SkillError(f"{len(bad)} demonstration samples are not finite (first rows {bad[:5].tolist()})")
    d = np.diff(t)
    if (d <= 0).any():
        i = int(np.flatnonzero(d <= 0)[0])
        raise SkillError(f"t must increase strictly; it does not between samples {i} and {i + 1}")
    span = np.linalg.norm(np.diff(X, axis=0), axis=1).max()
    if np.linalg.norm(X[-1] - X[0]) < 1e-6 * max(span, 1e-12):
        t, X = t[:-1], X[:-1]
    return t, X


def find_gaps(t: np.ndarray) -> tuple[list, list]:
    """Gaps (steps longer than ``GAP_STEPS`` median steps) and the segments between them.

    Returns ``(gaps, segments)``: a :class:`Gap` list and ``(first, stop)`` index ranges."""
    d = np.diff(t)
    h = float(np.median(d))
    cut = np.flatnonzero(d > GAP_STEPS * h)
    gaps = [Gap(float(t[i]), float(d[i])) for i in cut]
    bounds = np.concatenate([[0], cut + 1, [len(t)]])
    return gaps, [(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:])]


def estimate_noise(t: np.ndarray, X: np.ndarray, segments) -> float:
    """Position noise (m, per coordinate) from the recorded samples.

    Each interior sample is predicted by the cubic through its two neighbours on either side
    (on their own times); for white noise ``sigma`` the residual has variance
    ``sigma^2 (1 + sum l_j^2)`` (``l_j`` the Lagrange weights), while a smooth motion leaks only
    ``~ step^4 x''''``.  Robust: the median of the normalised squared residuals."""
    r2 = []
    for a, b in segments:
        if b - a < 5:
            continue
        ts, xs = t[a:b], X[a:b]
        k = np.arange(2, b - a - 2)
        nb = np.stack([k - 2, k - 1, k + 1, k + 2])  # (4, m)
        tn = ts[nb]  # (4, m)
        w = np.ones_like(tn)
        for i in range(4):
            for j in range(4):
                if i != j:
                    w[i] *= (ts[k] - tn[j]) / (tn[i] - tn[j])
        pred = np.einsum("im,imc->mc", w, xs[nb])
        res = xs[k] - pred
        r2.append((res**2 / (1.0 + (w**2).sum(axis=0))[:, None]).ravel())
    if not r2:
        return 0.0
    return float(np.sqrt(np.median(np.concatenate(r2)) / 0.454936))  # median of chi^2_1


def resample(t: np.ndarray, arrays, segments, h: float, uniform: bool):
    """Each array (n, c) on a uniform grid of step ``h`` per segment (cubic spline through the
    samples of that segment); a uniform recording is returned as it is.

    Returns ``(tg (m,), [arrays on the grid], seg_of_grid (m,))``."""
    if uniform:
        seg = np.zeros(len(t), dtype=np.int64)
        for i, (a, b) in enumerate(segments):
            seg[a:b] = i
        return t, list(arrays), seg
    from scipy.interpolate import make_interp_spline  # lazy: see the note on scipy imports above

    tg: list[np.ndarray] = []
    outs: list[list[np.ndarray]] = [[] for _ in arrays]
    segs: list[np.ndarray] = []
    for i, (a, b) in enumerate(segments):
        ts = t[a:b]
        m = int(np.floor((ts[-1] - ts[0]) / h + 1e-9)) + 1
        grid = ts[0] + h * np.arange(m)
        tg.append(grid)
        segs.append(np.full(m, i, dtype=np.int64))
        for o, A in zip(outs, arrays):
            k = min(3, b - a - 1)
            o.append(make_interp_spline(ts, A[a:b], k=k, axis=0)(grid) if k >= 1 else A[a:b])
    return np.concatenate(tg), [np.concatenate(o) for o in outs], np.concatenate(segs)


# ------------------------------------------------------------------ period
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
    from scipy.optimize import minimize  # lazy: see the note on scipy imports above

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
    from scipy.signal import savgol_filter  # lazy: see the note on scipy imports above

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


def _refuse_unless_closed(closure, recorded, duration, period):
    """Fewer than two cycles cannot be compared with each other: the teaching refusal unless the
    recording closes and is regular (``closure`` from :func:`closing_mismatch`)."""
    position, velocity, regular = closure
    faults = []
    if position > CLOSE_TOL or velocity > CLOSE_VELOCITY_TOL:
        faults.append(
            f"it does not close: one period after a point it is {100 * position:.0f} % of its size away from "
            f"it (at most {100 * CLOSE_TOL:.0f} %) and its velocity differs by {100 * velocity:.0f} % of its RMS "
            f"speed (at most {100 * CLOSE_VELOCITY_TOL:.0f} %)")
    if regular < MIN_REGULAR:
        faults.append(
            f"it is irregular: one repeating cycle explains {100 * max(regular, 0.0):.1f} % of its velocity "
            f"(at least {100 * MIN_REGULAR:.0f} % needed)")
    if faults:
        raise SkillError(
            f"no closed cycle: {recorded:.2f} cycles recorded ({duration:.4g} s for a period of {period:.4g} s), "
            f"fewer than two to compare with each other, so the recording must close to be a skill, and "
            + "; ".join(faults) + ": record one whole cycle that ends where and as it started, or better "
            "several cycles of one pattern")


# ------------------------------------------------------------------ smoothing
def savgol_window(P: np.ndarray, valid_runs, h: float, max_window: int) -> int:
    """Savitzky-Golay window (odd, samples) minimising generalised cross-validation
    ``RSS / (1 - c0)^2`` (``c0`` the filter's centre weight, the hat matrix's diagonal), on up to
    20,000 samples of the longest segment."""
    from scipy.signal import savgol_coeffs, savgol_filter  # lazy: see the note above

    a, b = max(valid_runs, key=lambda r: r[1] - r[0])
    b = min(b, a + 20_000)
    seg = P[a:b]
    top = max(SG_ORDER + 2, min(max_window, (len(seg) - 1) // 2 * 2 - 1))
    cands = np.unique((np.geomspace(SG_ORDER + 2, top, 28) // 2 * 2 + 1).astype(int))
    cands = cands[(cands > SG_ORDER + 1) & (cands <= top)]
    best, best_n = np.inf, int(cands[0]) if len(cands) else SG_ORDER + 2
    for n in cands:
        S = savgol_filter(seg, int(n), SG_ORDER, axis=0, mode="interp")
        c0 = savgol_coeffs(int(n), SG_ORDER)[n // 2]
        r = (S - seg)[n // 2: len(seg) - n // 2]
        if not len(r):
            continue
        g = float(np.mean(np.sum(r**2, axis=1))) / (1 - c0) ** 2
        if g < best:
            best, best_n = g, int(n)
    return best_n


def _runs(seg: np.ndarray):
    """``(first, stop)`` index ranges of equal consecutive values."""
    cut = np.flatnonzero(np.diff(seg) != 0) + 1
    b = np.concatenate([[0], cut, [len(seg)]])
    return [(int(x), int(y)) for x, y in zip(b[:-1], b[1:])]


# ------------------------------------------------------------------ the whole analysis
def project_recording(mesh, X: np.ndarray):
    """Foot points of the samples on ``mesh`` and the hover: ``(faces (n,), Y (n, 3), median
    signed offset m, its spread m)`` (+ above the part, along the face normal; spread 1.4826 MAD).

    A sample farther than ``mesh.offset_tolerance`` is refused with its index."""
    faces, _, Y, off = mesh.project_many(X)
    if off.max() > mesh.offset_tolerance:
        i = int(np.argmax(off))
        raise SkillError(
            f"demonstration sample {i} lies {off[i]:.4g} from the surface of {mesh.name!r} "
            f"(tolerance {mesh.offset_tolerance:.4g}): is it recorded on this part, in its units?"
        )
    signed = np.einsum("ij,ij->i", X - Y, mesh.face_normals[faces])
    hover = float(np.median(signed))
    return faces, Y, hover, float(1.4826 * np.median(np.abs(signed - hover)))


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
            runs = _runs(np.cumsum(np.r_[0, np.diff(tg) > 1.5 * h]))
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
    from scipy.interpolate import make_interp_spline  # lazy: see the note on scipy imports above

    n = max(8, int(round(period / np.median(np.diff(t)))))
    h = period / n
    tg = t[0] + h * np.arange(n)
    ext = np.concatenate([t - period, t, t + period])
    return h, tg, [make_interp_spline(ext, np.concatenate([A, A, A]), k=3, axis=0)(tg) for A in arrays]


def differentiate(Xg, Yg, runs, h, period, closed, noise, size, hovering=False):
    """Positions and velocities on the grid: ``(P, V, trim, window s)``.

    Savitzky-Golay of the foot points ``Yg`` (window by :func:`savgol_window`, at most a quarter
    period; periodic for one closed cycle) when finite differences would pass the ``noise`` into
    the accelerations (more than ``NOISE_FREE`` of ``size * Omega^2``); else central differences
    of the recording ``Xg`` as recorded, or of its foot points when the tool is ``hovering``
    (the tip's speed is ``1 + h * curvature`` times the contact point's).  ``trim``: samples to
    leave out at each segment end."""
    from scipy.signal import savgol_filter  # lazy: see the note on scipy imports above

    smooth = noise * np.sqrt(6.0) / h**2 > NOISE_FREE * size * (2 * np.pi / period) ** 2
    P, V = (np.empty_like(Yg) if smooth else Yg if hovering else Xg), np.empty_like(Yg)
    if not smooth:
        for a, b in runs:
            if closed:
                V[a:b] = (np.roll(P[a:b], -1, axis=0) - np.roll(P[a:b], 1, axis=0)) / (2 * h)
            else:
                V[a:b] = np.gradient(P[a:b], h, axis=0)
        return P, V, 0 if closed else 2, 0.0
    win = savgol_window(Yg, runs, h, max_window=int(period / (4 * h)) | 1)
    mode = "wrap" if closed else "interp"
    for a, b in runs:
        w = min(win, (b - a) // 2 * 2 - 1)
        if w <= SG_ORDER:  # a short segment (it is left out below)
            P[a:b], V[a:b] = Yg[a:b], 0.0
            continue
        P[a:b] = savgol_filter(Yg[a:b], w, SG_ORDER, axis=0, mode=mode)
        V[a:b] = savgol_filter(Yg[a:b], w, SG_ORDER, deriv=1, delta=h, axis=0, mode=mode)
    return P, V, 0 if closed else win // 2 + 1, win * h


def neighbours(runs, n: int, closed: bool, trim: int):
    """``(prev, next, used)`` of grid samples: neighbours within a segment (wrapping for one
    closed cycle), and the samples at least ``trim`` from a segment's end."""
    idx = np.arange(n)
    prev, nxt = idx - 1, idx + 1
    used = np.zeros(n, dtype=bool)
    for a, b in runs:
        prev[a], nxt[b - 1] = (b - 1, a) if closed else (a, b - 1)
        used[a + trim: b - trim] = True
    if used.sum() < 8:
        raise SkillError(f"only {int(used.sum())} samples remain once the smoothing window's ends are left "
                         "out: record a longer demonstration")
    return prev, nxt, used


def prepare_demonstration(mesh, t, positions, period: float | None = None) -> Demonstration:
    """Analyse a recording on ``mesh`` and return the uniform samples the fit learns from.

    Parameters
    ----------
    mesh : Mesh
    t : array, shape (n,)
        Sample times (s), strictly increasing, not necessarily uniform.
    positions : array, shape (n, 3)
        Tool positions (m, the mesh's frame), on or within ``mesh.offset_tolerance`` of the part.
    period : float, optional
        The cycle period (s) if known; by default it is estimated from the recording.

    Returns
    -------
    Demonstration

    Raises
    ------
    SkillError
        Malformed input; a sample off the part; a recording shorter than one cycle, not
        periodic (a random walk, a single stroke), whose cycles disagree, or of fewer than two
        cycles that does not close or is irregular: the message says what was found.
    """
    t, X = check_recording(t, positions)
    gaps, segments = find_gaps(t)
    d = np.diff(t)
    h = float(np.median(d))
    duration = float(t[-1] - t[0])
    uniform = not gaps and bool(np.abs(d - h).max() <= UNIFORM * h + 1e-12)
    _, Yraw, hover, hover_spread = project_recording(mesh, X)
    noise = estimate_noise(t, X, segments)
    tg, (Xg, Yg), seg = resample(t, [X, Yraw], segments, h, uniform)
    size = float(np.sqrt(np.mean(np.sum((Yg - Yg.mean(axis=0)) ** 2, axis=1))))
    if size <= 1e-12 * mesh.diagonal:
        raise SkillError("the demonstration does not move away from its centre: nothing to learn")
    period, drift, source, closed = find_period(tg, Yg, h, duration, uniform, bool(gaps), size, period)
    if closed and not uniform:
        h, tg, (Xg, Yg) = one_period_grid(t, [X, Yraw], period)
        seg = np.zeros(len(tg), dtype=np.int64)
    runs = _runs(seg)
    hovering = abs(hover) > HOVERING * hover_spread  # a steady offset, not chord error both ways
    P, V, trim, window = differentiate(Xg, Yg, runs, h, period, closed, noise, size, hovering)
    prev, nxt, used = neighbours(runs, len(tg), closed, trim)
    s = tg - tg[0]
    phi, omega = phase_of(s, period, drift, duration)
    k0 = int(np.flatnonzero(used)[0])
    phase = phi - phi[k0]
    jumps = align_parts(s, P, phase, runs, trim, duration) if len(runs) > 1 else []
    phase -= phase[k0]  # phase 0 stays at the first used sample
    # what the mean cycle says: explained variance, cycles, spread, centre drift
    C, res = mean_cycle_fit(s[used], P[used], phase[used], duration)
    var = float(np.mean(np.sum((P[used] - P[used].mean(axis=0)) ** 2, axis=1)))
    res_raw = mean_cycle_fit(s, Yg, phase, duration)[1]
    explained = 1.0 - float(np.mean(np.sum(res_raw**2, axis=1))) / max(size**2, 1e-300)
    recorded = float((phase[-1] - phase[0] + omega[-1] * h) / (2 * np.pi))
    cycles = int(np.floor(recorded + 1e-6))
    if cycles < 1:
        raise SkillError(f"the recording is shorter than one cycle: {duration + h:.4g} s for a period of "
                         f"{period:.4g} s")
    closure = None
    if recorded < 2:
        closure = closing_mismatch(s, Yg, P, V, phase, omega, used, size, int(round(window / h)))
        _refuse_unless_closed(closure, recorded, duration + h, period)
    spread = None if closed or cycles < 2 else float(np.sqrt(np.mean(np.sum(res**2, axis=1))))
    if spread is not None and spread > MAX_SPREAD * np.sqrt(var):
        raise SkillError(
            f"the cycles disagree: they differ from their mean cycle by {spread:.3g} m RMS, "
            f"{100 * spread / np.sqrt(var):.0f} % of the pattern's size (at most {100 * MAX_SPREAD:.0f} %), "
            f"over {cycles} cycles of {period:.4g} s: record one pattern, repeated steadily")
    gaps = [Gap(g.start, g.duration, float(j)) for g, j in zip(gaps, jumps)] if jumps else gaps
    report = FitReport(
        samples=len(t), duration=duration, step=float(np.median(d)), uniform=uniform, gaps=gaps,
        period=float(period), period_source=source, explained=float(explained), cycles=cycles,
        cycles_recorded=recorded, period_drift=float((1 - drift / 2) / (1 + drift / 2) - 1),
        centre_drift=0.0 if closed else float(np.linalg.norm(C[1])), cycle_spread=spread, noise=noise,
        smoother="savitzky-golay" if window else "none", window=float(window), hover_median=hover,
        hover_spread=hover_spread, offset_tolerance=float(mesh.offset_tolerance),
        samples_used=int(used.sum()), origin=float(tg[k0]), size=float(np.sqrt(var)),
        closure=None if closure is None else dict(zip(("position", "velocity", "regular"), closure)),
    )
    return Demonstration(t=tg, positions=P, velocities=V, phase=phase, omega=omega, prev=prev,
                         next=nxt, used=used, step=h, report=report)


def read_demo_csv(path) -> tuple[np.ndarray, np.ndarray]:
    """A demonstration from a CSV file: ``t,x,y,z`` rows under a header line.

    Parameters
    ----------
    path : str or os.PathLike
        The file; its header must start with ``t,x,y,z`` (further columns are ignored).

    Returns
    -------
    t : ndarray, shape (n,)
        Timestamps, s, as written (need not be uniform; :func:`prepare_demonstration` checks).
    X : ndarray, shape (n, 3)
        Tool positions.

    Raises
    ------
    SkillError
        Unreadable or empty file, a bad header, a short or non-numeric row, a non-finite value
        (naming the line), or fewer than 8 samples.
    """
    path = Path(path)
    try:
        lines = path.read_text().splitlines()
    except OSError as exc:
        raise SkillError(f"cannot read demonstration {path}: {exc.strerror or exc}") from None
    if not lines:
        raise SkillError(f"{path}: the file is empty; expected a header 't,x,y,z' and one row per sample")
    header = [h.strip().lower() for h in lines[0].split(",")]
    if header[:4] != ["t", "x", "y", "z"]:
        raise SkillError(f"{path}:1: the header must start with t,x,y,z, got {lines[0]!r}")
    rows = []
    for i, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        cells = line.split(",")
        if len(cells) < 4:
            raise SkillError(f"{path}:{i}: expected 4 values t,x,y,z, got {len(cells)}: {line!r}")
        try:
            vals = [float(c) for c in cells[:4]]
        except ValueError:
            raise SkillError(f"{path}:{i}: not a number in {line!r}") from None
        if not np.isfinite(vals).all():
            raise SkillError(f"{path}:{i}: non-finite value in {line!r}")
        rows.append(vals)
    if len(rows) < 8:
        raise SkillError(f"{path}: {len(rows)} samples; a demonstration needs at least 8 samples of one period")
    a = np.array(rows)
    return a[:, 0], a[:, 1:4]


__all__ = ["Demonstration", "FitReport", "Gap", "autocorrelation_period", "check_recording",
           "differentiate", "estimate_noise", "find_gaps", "find_period", "mean_cycle_fit", "neighbours",
           "one_period_grid", "phase_of", "phase_offsets", "align_parts", "prepare_demonstration", "project_recording", "refine_period",
           "read_demo_csv", "resample", "returns_to_start", "savgol_window", "velocity_decorrelation"]
