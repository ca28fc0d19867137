"""Send lateness of a 60 s stream at 1 kHz while 8 busy clients (separate processes) send
fit and plan queries to the same server; baseline: the same stream with no client, in the
same run. Acceptance target: send lateness p99 <= 2 ms under that load (printed as a
verdict, not asserted: the machine is shared). Correctness (every set-point, no client
error) is asserted, as in tests/integration/test_service_load.py (20 s)."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np

from benchutil import print_table, verdict

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "integration"))
from _load import stream_under_load  # noqa: E402

STREAM_S = float(os.environ.get("MESHDMP_LOAD_STREAM_S", "60"))
BASELINE_S = 10.0
N_CLIENTS = 8
TARGET_P99_MS = 2.0


def test_bench_stream_under_8_busy_clients(tmp_path):
    runs = {0: stream_under_load(tmp_path, BASELINE_S, 0),
            N_CLIENTS: stream_under_load(tmp_path, STREAM_S, N_CLIENTS)}
    rows = []
    for n, run in runs.items():
        s, q = run["summary"], run["round_trip_ms"]
        lat = s["send_lateness_ms"]
        rows.append([f"{n} clients" + (" (baseline)" if n == 0 else ""),
                     f"{BASELINE_S if n == 0 else STREAM_S:g} s",
                     f"{s['received']}/{s['expected']}", f"{lat['p50']:.3f}",
                     f"{lat['p99']:.3f}", f"{lat['max']:.3f}",
                     f"{s['latency_ms']['p99']:.2f}", run["realtime"],
                     f"{run['n_fit']} + {run['n_plan']}",
                     f"{np.percentile(q, 50):.0f} / {np.percentile(q, 99):.0f}" if len(q) else "-"])
        assert run["report"].complete, s
        assert not run["errors"], run["errors"][:2]
    p99 = runs[N_CLIENTS]["summary"]["send_lateness_ms"]["p99"]
    print_table("1 kHz stream under load (tests/benchmarks/bench_service_load.py)",
                ["load", "stream", "set-points", "send lateness p50 (ms)", "p99 (ms)",
                 "max (ms)", "one-way p99 (ms)", "SCHED_FIFO", "fits + plans",
                 "round trip p50 / p99 (ms)"], rows,
                notes=[f"send lateness p99 <= {TARGET_P99_MS:g} ms with {N_CLIENTS} clients: "
                       f"{verdict(p99 <= TARGET_P99_MS)} ({p99:.3f} ms; baseline "
                       f"{runs[0]['summary']['send_lateness_ms']['p99']:.3f} ms)"])
