"""Noise, smoothing and derivatives of a gridded recording (the demonstration's samples,
:mod:`meshdmp.demonstration`).

:func:`estimate_noise` measures the position noise from the recorded samples;
:func:`differentiate` turns the grid into positions and velocities, by Savitzky-Golay
(window :func:`savgol_window`, by generalised cross-validation) when finite differences would
pass the noise into the accelerations, else by central differences as recorded.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "NOISE_FREE",
    "SG_ORDER",
    "differentiate",
    "estimate_noise",
    "savgol_window",
    "segment_runs",
]

# scipy.signal (~0.8 s), scipy.interpolate and scipy.optimize (~0.2 s) are imported inside the
# functions that use them: `import meshdmp` (0.8 s with numba) is paid by every client and the
# bridge, which never prepare a recording; only a fit does (meshdmp.demonstration).

#: noise-free: finite differences pass less than this fraction of the pattern's acceleration
NOISE_FREE = 1e-3
#: the polynomial order of the Savitzky-Golay smoother
SG_ORDER = 3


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


def differentiate(Xg, Yg, runs, h, period, closed, noise, size, hovering=False):
    """Positions and velocities on the grid: ``(P, V, trim, window s)``.

    Savitzky-Golay of the foot points ``Yg`` (window by :func:`savgol_window`, at most a quarter
    period; periodic for one closed cycle) when finite differences would pass the ``noise`` into
    the accelerations (more than ``NOISE_FREE`` of ``size * Omega^2``); else central differences
    of the recording ``Xg`` as recorded, or of its foot points when the tool is ``hovering``
    (the tip's speed is ``1 + h * curvature`` times the contact point's).  ``trim``: samples to
    leave out at each segment end."""
    from scipy.signal import savgol_filter  # lazy: see the note above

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


def segment_runs(seg: np.ndarray):
    """``(first, stop)`` index ranges of equal consecutive values."""
    cut = np.flatnonzero(np.diff(seg) != 0) + 1
    b = np.concatenate([[0], cut, [len(seg)]])
    return [(int(x), int(y)) for x, y in zip(b[:-1], b[1:])]
