"""The planning service over zenoh on loopback: query round trips and stream timing.

Server (`meshdmp serve`) and a raw zenoh echo queryable run as separate processes; the
client is this process. Baselines measured in the same run: the echo queryable (what
zenoh + Python cost without any MeshDMP work) and a bare sleep-then-spin loop (what
pacing costs on this machine); DESIGN-NOTES' figures are quoted beside them.
"""

from __future__ import annotations

import subprocess
import sys
import time

import numpy as np
import zenoh

from benchutil import fmt_time, print_table
from meshdmp.client.client import Client
from meshdmp.protocol import keys
from meshdmp.protocol import messages
from meshdmp.server.process import free_port, start_server_process, stop_server_process, \
    wait_for_server

N_QUERIES = 300
STREAM_S = 10.0
#: the unit-scale paper surface runs its figure-8 at ~4.5 m/s: plan for a robot with room to
#: spare (the default bridge limits would refuse it; this measures the service, not limits)
ROOMY = {"max_speed": 10.0, "max_angular_speed": 50.0, "max_jump": 0.02, "max_angle_jump": 0.2}

ECHO = r"""
import json, sys, time, zenoh
c = zenoh.Config()
c.insert_json5("mode", '"peer"'); c.insert_json5("listen/endpoints", json.dumps([sys.argv[1]]))
c.insert_json5("scouting/multicast/enabled", "false")
with zenoh.open(c) as s:
    def cb(q):
        with q:
            q.reply("bench/echo", q.payload.to_bytes() if q.payload is not None else b"")
    qb = s.declare_queryable("bench/echo", cb)
    print("ready", flush=True)
    sys.stdin.read()
"""


def _pct(a):
    a = np.asarray(a, float)
    return np.percentile(a, 50), np.percentile(a, 99), a.max()


def _time_queries(fn, n=N_QUERIES):
    fn()  # warm
    out = np.empty(n)
    for i in range(n):
        t0 = time.perf_counter()
        fn()
        out[i] = time.perf_counter() - t0
    return out


def _bare_pacing(n=500, period=0.01, spin=0.001):
    lat = np.empty(n)
    t0 = time.perf_counter() + period
    for k in range(n):
        d = t0 + k * period
        if d - time.perf_counter() > spin:
            time.sleep(d - time.perf_counter() - spin)
        while time.perf_counter() < d:
            pass
        lat[k] = time.perf_counter() - d
    return lat


def test_bench_service(tmp_path):
    ep = f"tcp/127.0.0.1:{free_port()}"
    echo_ep = f"tcp/127.0.0.1:{free_port()}"
    echo = subprocess.Popen([sys.executable, "-c", ECHO, echo_ep], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True)
    assert echo.stdout.readline().strip() == "ready"
    with open(tmp_path / "server.log", "w") as log:
        server = start_server_process(ep, tmp_path / "s.sqlite", "bench", ["paper_surface"],
                                      log=log)
    try:
        with Client([ep, echo_ep], timeout=120.0) as c:
            wait_for_server(c, "bench", server)
            fit_t0 = time.perf_counter()
            fit = c.fit("paper_surface")
            fit_s = time.perf_counter() - fit_t0
            sid = fit["skill"]["id"]
            req = messages.MeshesRequest().encode()

            def echo_q():
                list(c.session.get("bench/echo", payload=req, timeout=10.0))

            rows = []
            for name, fn in (
                ("raw zenoh echo (baseline)", echo_q),
                ("status (one server)", lambda: c.status()),
                ("meshes (list)", lambda: c.meshes("paper_surface")),
                ("skills list (SQLite)", lambda: c.skills()),
                ("skill get (SQLite)", lambda: c.skill(sid)),
                ("plan 0.1 s (worker)", lambda: c.plan("paper_surface", sid, duration=0.1,
                                                             limits=ROOMY)),
            ):
                p50, p99, mx = _pct(_time_queries(fn) * 1e3)
                rows.append([name, N_QUERIES, f"{p50:.3f} ms", f"{p99:.3f} ms", f"{mx:.2f} ms"])
            big = [time.perf_counter()]
            traj = c.plan("paper_surface", sid, duration=15.0, limits=ROOMY)
            big.append(time.perf_counter())
            rows.append(["plan 15 s (8 parts)", 1, fmt_time(big[1] - big[0]), "", ""])
            rows.append(["fit figure-8 (worker)", 1, fmt_time(fit_s), "", ""])
            print_table("Query round trip (client -> server -> client, loopback)",
                        ["request", "n", "p50", "p99", "max"], rows,
                        [f"DESIGN-NOTES baseline: zenoh query round trip p50 ~0.3 ms, "
                         f"p99 ~0.45 ms; plan 15 s returned {len(traj)} samples."])

            arrivals = []
            rx = c.open_stream()
            t0 = time.perf_counter()
            rep = c.start_stream("paper_surface", sid, stream_id=rx.stream_id,
                                 duration=STREAM_S, limits=ROOMY)
            start_s = time.perf_counter() - t0
            report = rx.run(timeout=30.0,
                            on_chunk=lambda ch: arrivals.append(time.perf_counter()))
            rx.close()
            # the streamer files the stream under "finished" just after sending its end
            deadline = time.monotonic() + 5.0
            while not (finished := c.status()[0]["finished"]) and time.monotonic() < deadline:
                time.sleep(0.05)
            assert finished, "the server's status lists no finished stream 5 s after its end"
            status = finished[-1]
    finally:
        stop_server_process(server)
        echo.stdin.close()
        echo.wait(10)
        echo.stdout.close()

    s = report.summary()
    gaps = np.diff(arrivals) * 1e3
    bare = _bare_pacing() * 1e3
    lat = np.asarray(report.lateness_ms)
    one_way = np.asarray(report.latency_ms)
    rows = [
        ["send lateness (streamer process, realtime="
         f"{status['realtime']})", *[f"{v:.3f} ms" for v in _pct(lat)]],
        ["bare sleep-then-spin, this process (baseline)", *[f"{v:.3f} ms" for v in _pct(bare)]],
        ["one-way latency (send -> callback)", *[f"{v:.3f} ms" for v in _pct(one_way)]],
        ["chunk inter-arrival (10 ms nominal)", f"{np.percentile(gaps, 50):.3f} ms",
         f"{np.percentile(gaps, 99):.3f} ms", f"{gaps.max():.2f} ms"],
    ]
    print_table(f"Stream timing: {STREAM_S:g} s at 1 kHz, 10 set-points per message at 100 Hz",
                ["measure", "p50", "p99", "max"], rows,
                [f"{s['received']}/{s['expected']} set-points, gaps {s['gaps']}, out of order "
                 f"{s['out_of_order']}, end {s['end']}; stream start (plan {STREAM_S:g} s + "
                 f"reply) {fmt_time(start_s)}, of which planning {rep['plan_seconds']:.2f} s; "
                 "inter-arrival p1 "
                 f"{np.percentile(gaps, 1):.3f} ms.",
                 "DESIGN-NOTES baseline: 10 set-points per message at 100 Hz one-way p50 "
                 "~0.4 ms, p99 ~0.6 ms; sleep-then-spin ~1 us late (idle machine)."])
    assert report.complete, s
    assert keys.setpoints_key(rx.stream_id) == rep["setpoints_key"]
