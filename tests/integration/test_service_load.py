"""Acceptance: a 60 s stream at 1 kHz stays complete and on time while 8 concurrent
clients (separate processes) keep sending fit and plan queries to the same server."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from meshdmp.client.client import Client
from meshdmp.server.demo import free_port, start_server_process, stop_server_process, \
    wait_for_server

STREAM_S = 60.0
N_CLIENTS = 8

CLIENT = r"""
import json, sys, time
from meshdmp.client.client import Client
from meshdmp.errors import MeshDMPError
endpoint, skill, seconds, k = sys.argv[1], sys.argv[2], float(sys.argv[3]), int(sys.argv[4])
# the unit-scale paper surface runs its figure-8 at ~4.5 m/s: a robot with room to spare
ROOMY = {"max_speed": 10.0, "max_angular_speed": 50.0, "max_jump": 0.02, "max_angle_jump": 0.2}
stats = {"fit": [], "plan": [], "errors": []}
with Client([endpoint], timeout=120.0) as c:
    c.meshes()
    print("ready", flush=True)
    end = time.monotonic() + seconds
    i = k
    while time.monotonic() < end:
        t0 = time.perf_counter()
        try:
            if i % 3 == 0:
                c.fit("plane", period=1.0, dt=0.002)
                stats["fit"].append(time.perf_counter() - t0)
            else:
                c.plan("paper_surface", skill, duration=1.0, limits=ROOMY)
                stats["plan"].append(time.perf_counter() - t0)
        except MeshDMPError as exc:
            stats["errors"].append(str(exc))
        i += 1
print(json.dumps(stats), flush=True)
"""


@pytest.mark.slow
def test_60s_stream_with_8_busy_clients(tmp_path):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with open(tmp_path / "server.log", "w") as log:
        server = start_server_process(endpoint, tmp_path / "skills.sqlite", "load-test",
                                      ["paper_surface", "plane"], log=log)
    clients = []
    try:
        with Client([endpoint], timeout=120.0) as c:
            wait_for_server(c, "load-test", server)
            skill = c.fit("paper_surface")["skill"]["id"]
            clients = [subprocess.Popen([sys.executable, "-c", CLIENT, endpoint, skill,
                                         str(STREAM_S), str(k)], stdout=subprocess.PIPE,
                                        text=True) for k in range(N_CLIENTS)]
            for p in clients:
                assert p.stdout.readline().strip() == "ready"
            report = c.stream("paper_surface", skill, duration=STREAM_S, timeout=120.0,
                              silence_timeout=10.0, limits={"max_speed": 10.0,
                                                            "max_angular_speed": 50.0,
                                                            "max_jump": 0.02,
                                                            "max_angle_jump": 0.2})
            finished = c.status()[0]["finished"]
        results = [json.loads(p.communicate(timeout=180)[0].strip().splitlines()[-1])
                   for p in clients]
    finally:
        for p in clients:
            if p.poll() is None:
                p.kill()
        stop_server_process(server)

    summary = report.summary()
    lat = summary["send_lateness_ms"]
    n_fit = sum(len(r["fit"]) for r in results)
    n_plan = sum(len(r["plan"]) for r in results)
    q = np.array([x for r in results for x in r["fit"] + r["plan"]]) * 1000
    print(f"\n60 s stream at 1 kHz with {N_CLIENTS} clients: {summary['received']}/"
          f"{summary['expected']} set-points, gaps {summary['gaps']}, out of order "
          f"{summary['out_of_order']}; send lateness p50 {lat['p50']:.3f} ms, p99 "
          f"{lat['p99']:.3f} ms, max {lat['max']:.3f} ms; one-way latency p99 "
          f"{summary['latency_ms']['p99']:.2f} ms; realtime streamer: "
          f"{finished[-1]['realtime']}; meanwhile {n_fit} fits + {n_plan} plans, round trip "
          f"p50 {np.percentile(q, 50):.0f} ms, p99 {np.percentile(q, 99):.0f} ms")
    assert report.complete, summary  # every set-point once, in order, end "completed"
    assert summary["received"] == int(STREAM_S * 1000) + 1
    assert all(not r["errors"] for r in results), [r["errors"][:2] for r in results]
    assert n_fit >= N_CLIENTS // 3 and n_plan >= N_CLIENTS  # the clients really were busy
    assert lat["p99"] <= 2.0, summary  # acceptance: send lateness p99 <= 2 ms
