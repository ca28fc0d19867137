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

The steps are free functions: the layout, the projection and the pipeline here; the period
and the cycles (find_period, align_parts, mean_cycle_fit, closing_mismatch, ...) in
:mod:`meshdmp.demonstration_period`; the noise and the derivatives (estimate_noise,
differentiate, savgol_window) in :mod:`meshdmp.demonstration_smoothing`.  This module
re-exports them, so ``meshdmp.demonstration.find_period`` keeps working.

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

from .demonstration_period import (
    CLOSE_TOL,
    HARMONICS,
    MAX_DRIFT,
    MIN_EXPLAINED,
    align_parts,
    autocorrelation_period,
    closing_mismatch,
    find_period,
    mean_cycle_fit,
    one_period_grid,
    phase_of,
    phase_offsets,
    refine_period,
    returns_to_start,
    velocity_decorrelation,
)
from .demonstration_smoothing import (
    NOISE_FREE,
    SG_ORDER,
    differentiate,
    estimate_noise,
    savgol_window,
    segment_runs,
)
from .errors import SkillError

# scipy.signal (~0.8 s), scipy.interpolate and scipy.optimize (~0.2 s) are imported inside the
# functions that use them: `import meshdmp` (0.8 s with numba) is paid by every client and the
# bridge, which never prepare a recording; only a fit does.

#: a step longer than this many median steps is a gap (reported; never interpolated across)
GAP_STEPS = 5.0
#: a recording is uniform when no step differs from the median by more than this fraction
UNIFORM = 1e-3
#: cycles may differ from their mean by at most this fraction of the pattern's size (RMS)
MAX_SPREAD = 0.3
#: fewer than two cycles must close: one period after a point, the velocity within this
#: fraction of the RMS speed of that point's (and the position within CLOSE_TOL of the size).
#: Measured (figure-8 recordings on the panel, 0.3 mm noise): 0.02-0.1 over the overlap of 1.05
#: to 2 cycles, up to 0.36 across the seam of one closed cycle (estimated from the samples
#: beside it); random walks that pass by their start: 1.27-1.51
CLOSE_VELOCITY_TOL = 0.5
#: ... and be regular: the mean cycle explains at least this fraction of the velocity's variance
#: (measured: 0.979-0.9999 for figure-8 recordings, 0.002-0.007 for random walks)
MIN_REGULAR = 0.9
#: the tool hovers when its offset's median exceeds this many times its spread (a steady offset,
#: unlike a mesh's chord error, which scatters both ways)
HOVERING = 3.0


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
    runs = segment_runs(seg)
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


__all__ = [
    "CLOSE_TOL",
    "CLOSE_VELOCITY_TOL",
    "GAP_STEPS",
    "HARMONICS",
    "HOVERING",
    "MAX_DRIFT",
    "MAX_SPREAD",
    "MIN_EXPLAINED",
    "MIN_REGULAR",
    "NOISE_FREE",
    "SG_ORDER",
    "UNIFORM",
    "Demonstration",
    "FitReport",
    "Gap",
    "align_parts",
    "autocorrelation_period",
    "check_recording",
    "closing_mismatch",
    "differentiate",
    "estimate_noise",
    "find_gaps",
    "find_period",
    "mean_cycle_fit",
    "neighbours",
    "one_period_grid",
    "phase_of",
    "phase_offsets",
    "prepare_demonstration",
    "project_recording",
    "read_demo_csv",
    "refine_period",
    "resample",
    "returns_to_start",
    "savgol_window",
    "velocity_decorrelation",
]
