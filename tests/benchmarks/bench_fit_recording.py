"""Fitting a kinesthetic recording against fitting one exact period (issue 15).

For each number of samples (10k, 100k) on the built-in ``panel``:

* **baseline: one period** — today's demonstration: one period (2 s) of the exact figure-8
  (8 x 4 cm), uniform samples (``dt = 2 s / n``), fitted as before (no analysis to speak of);
* **recording** — ``n`` samples of the same figure-8 recorded as a hand-guided tool records it:
  ``n`` ms at 1 ms +-20 % timestamps (5 or 50 cycles), 0.3 mm noise, the tip 2 mm above the part
  (``surfaces.figure8_recording``); the fit resamples, finds the period, smooths and fits every
  cycle;
* of which **analysis**: :func:`meshdmp.demonstration.prepare_demonstration` alone.

Each fit is timed warm (the centre's geodesic structure built by a first fit outside the
timing), median of ``MESHDMP_BENCH_REPEAT`` runs.  The table also prints what the recording's
fit found: period error and the rollout's RMS distance from the clean figure-8 over one cycle
(acceptance: <= 0.2 % and <= 0.5 mm).
"""

from __future__ import annotations

import numpy as np

from benchutil import fmt_ratio, fmt_time, median_seconds, print_table, verdict
from meshdmp import MeshDMP, surfaces
from meshdmp.demonstration import prepare_demonstration

SIZES = (10_000, 100_000)


def test_fit_time_against_samples():
    panel = surfaces.builtin("panel")
    rows, ok = [], True
    for n in SIZES:
        t1, X1 = surfaces.figure8_demo(panel, dt=2.0 / n, amplitude=0.04)
        t, X, clean = surfaces.figure8_recording(panel, duration=n * 1e-3, jitter=0.2, noise=3e-4, hover=0.002)
        skill = MeshDMP().fit(panel, t, X)  # warms the structures, and is what we check
        MeshDMP().fit(panel, t1, X1)
        base = median_seconds(lambda: MeshDMP().fit(panel, t1, X1))
        rec = median_seconds(lambda: MeshDMP().fit(panel, t, X))
        ana = median_seconds(lambda: prepare_demonstration(panel, t, X))
        roll = skill.rollout(panel, duration=skill.period_, dt=0.001)
        want = clean(clean.phase_at(skill.fit_report_.origin) + roll.phase)
        err = float(np.sqrt(np.mean(np.sum((roll.positions - want) ** 2, axis=1))))
        perr = abs(skill.period_ / 2.0 - 1)
        ok &= perr <= 2e-3 and err <= 5e-4
        r = skill.fit_report_
        rows.append([f"{n:,}", fmt_time(base), fmt_time(rec), fmt_ratio(rec / base), fmt_time(ana),
                     f"{r.cycles_recorded:.2f}", f"{100 * perr:.4f} %", f"{err * 1e3:.3f} mm"])
    print_table(
        "Fit time against samples: a recording vs one exact period (panel, warm structures)",
        ["samples", "one period (baseline)", "recording", "ratio", "of which analysis", "cycles",
         "period error", "rollout vs clean"],
        rows,
        notes=[f"acceptance (period <= 0.2 %, rollout <= 0.5 mm RMS over one cycle): {verdict(ok)}"],
    )
