"""One 1 kHz stream while busy clients (separate processes) send fit and plan queries to
the same `meshdmp serve`: shared by tests/integration/test_service_load.py (correctness,
short) and tests/benchmarks/bench_service_load.py (the 60 s / 8 clients figures)."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from meshdmp.client.client import Client
from meshdmp.server.process import free_port, start_server_process, stop_server_process, \
    wait_for_server

#: the unit-scale paper surface runs its figure-8 at ~4.5 m/s: plan for a robot with room to
#: spare (the default bridge limits would refuse it; this measures the service, not limits)
ROOMY = {"max_speed": 10.0, "max_angular_speed": 50.0, "max_jump": 0.02, "max_angle_jump": 0.2}

CLIENT = r"""
import json, sys, time
from meshdmp.client.client import Client
from meshdmp.errors import MeshDMPError
endpoint, skill, seconds, k = sys.argv[1], sys.argv[2], float(sys.argv[3]), int(sys.argv[4])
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


def stream_under_load(tmp: Path, stream_s: float, n_clients: int) -> dict[str, Any]:
    """Stream ``stream_s`` s at 1 kHz while ``n_clients`` clients query; what happened.

    Returns
    -------
    dict
        ``report`` (the receiver's StreamReport), ``summary`` (its summary), ``realtime``
        (the streamer ran with SCHED_FIFO), ``errors`` (client errors), ``n_fit``,
        ``n_plan`` and ``round_trip_ms`` (array, every client query).
    """
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with open(tmp / f"server-{n_clients}.log", "w") as log:
        server = start_server_process(endpoint, tmp / f"skills-{n_clients}.sqlite",
                                      f"load-{n_clients}", ["paper_surface", "plane"], log=log)
    clients: list[subprocess.Popen] = []
    try:
        with Client([endpoint], timeout=120.0) as c:
            wait_for_server(c, f"load-{n_clients}", server)
            skill = c.fit("paper_surface")["skill"]["id"]
            clients = [subprocess.Popen([sys.executable, "-c", CLIENT, endpoint, skill,
                                         str(stream_s), str(k)], stdout=subprocess.PIPE,
                                        text=True) for k in range(n_clients)]
            for p in clients:
                assert p.stdout.readline().strip() == "ready"
            report = c.stream("paper_surface", skill, duration=stream_s, timeout=120.0,
                              silence_timeout=10.0, limits=ROOMY)
            # the server files the stream under "finished" just after its end message
            deadline = time.monotonic() + 10.0
            while not (finished := c.status()[0]["finished"]) and time.monotonic() < deadline:
                time.sleep(0.05)
            assert finished, "the server never filed the finished stream in its status"
        results = [json.loads(p.communicate(timeout=180)[0].strip().splitlines()[-1])
                   for p in clients]
    finally:
        for p in clients:
            if p.poll() is None:
                p.kill()
            if p.stdout is not None:
                p.stdout.close()
        stop_server_process(server)
    return {"report": report, "summary": report.summary(),
            "realtime": finished[-1]["realtime"],
            "errors": [e for r in results for e in r["errors"]],
            "n_fit": sum(len(r["fit"]) for r in results),
            "n_plan": sum(len(r["plan"]) for r in results),
            "round_trip_ms": np.array([x for r in results for x in r["fit"] + r["plan"]])
            * 1000}
