"""A 1 kHz stream stays complete while 8 concurrent clients (separate processes) keep
sending fit and plan queries to the same server.

Correctness only, with a bound that detects starvation, not a speed: the send-lateness
figures (p99 <= 2 ms over 60 s with 8 clients, and the stream alone as the baseline) are
tests/benchmarks/bench_service_load.py.
"""

from __future__ import annotations

import numpy as np
import pytest

from _load import stream_under_load

STREAM_S = 20.0
N_CLIENTS = 8
#: a starved streamer, not a slow one: >= 10x the ~3.5 ms p99 measured without SCHED_FIFO
#: (bench_load.py) and beyond the 50 ms lead a bridge buffers
STARVED_P99_MS = 50.0


@pytest.mark.slow
def test_stream_with_8_busy_clients_is_complete(tmp_path):
    run = stream_under_load(tmp_path, STREAM_S, N_CLIENTS)
    summary = run["summary"]
    lat = summary["send_lateness_ms"]
    q = run["round_trip_ms"]
    print(f"\n{STREAM_S:g} s stream at 1 kHz with {N_CLIENTS} clients: {summary['received']}/"
          f"{summary['expected']} set-points, send lateness p99 {lat['p99']:.3f} ms, realtime "
          f"streamer {run['realtime']}; meanwhile {run['n_fit']} fits + {run['n_plan']} plans, "
          f"round trip p50 {np.percentile(q, 50):.0f} ms")
    assert run["report"].complete, summary  # every set-point once, in order, "completed"
    assert summary["received"] == int(STREAM_S * 1000) + 1
    assert not run["errors"], run["errors"][:2]
    assert run["n_fit"] >= N_CLIENTS // 3 and run["n_plan"] >= N_CLIENTS  # really busy
    assert lat["p99"] <= STARVED_P99_MS, summary
