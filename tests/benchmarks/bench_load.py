"""Load: many clients, many queries, one live 1 kHz stream; what breaks first.

One `meshdmp serve` (paper_surface, 1 planning worker: the default) on loopback. The load
grows in phases of ``MESHDMP_LOAD_PHASE_S`` seconds (default 10) with
``MESHDMP_LOAD_CLIENTS`` concurrent clients (default 0,1,4,16,32,64; separate processes of
up to 4 client sessions each). ``MESHDMP_LOAD_REALTIME=0`` runs the streamer without
SCHED_FIFO (what a container without CAP_SYS_NICE gets); ``MESHDMP_LOAD_STREAMER_MODE=peer``
lets the streamer publish straight to the subscribers instead of through the server's
main process. Every client loops over plan (1 s of trajectory, 1001
samples: a worker job), skills list and status (answered in the server's main process),
one request at a time. During each phase one stream runs at 1 kHz (10 set-points per
message) for the whole phase, received here. Phase 0 (the stream alone) is the baseline;
DESIGN-NOTES' zenoh figures are quoted beside it.

Reported per phase: throughput (queries/s, plans/s), round-trip percentiles per kind,
errors, the stream's completeness, send lateness (server clock: the streamer process's
pacing), one-way latency and chunk inter-arrival, and the server's CPU use (all its
processes, % of one core). The verdict names, per criterion (:data:`CRITERIA`), the first
load that broke it: stream send lateness p99 > 2 ms (the acceptance target), a lost
set-point, one-way latency p99 > 10 ms, a chunk later than the 50 ms lead (a bridge would
run dry), plan p99 > 2 s, light query p99 > 100 ms, any error. (bench_service_load.py
reports the 60 s / 8 clients case against its baseline; this is the wider sweep.)
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from benchutil import print_table
from meshdmp.client.client import Client, new_stream_id
from meshdmp.server.process import free_port, start_server_process, stop_server_process, \
    wait_for_server

PHASE_S = float(os.environ.get("MESHDMP_LOAD_PHASE_S", "10"))
LOADS = [int(x) for x in os.environ.get("MESHDMP_LOAD_CLIENTS", "0,1,4,16,32,64").split(",")]
#: 0: the streamer runs without SCHED_FIFO (as in a container without CAP_SYS_NICE)
REALTIME = os.environ.get("MESHDMP_LOAD_REALTIME", "1") != "0"
#: the streamer's session: "client" of the server's session (default) or "peer" (publishes
#: straight to the subscribers, not through the server's main process)
STREAMER_MODE = os.environ.get("MESHDMP_LOAD_STREAMER_MODE", "client")
SESSIONS_PER_PROCESS = 4
MESH = "paper_surface"
#: the unit-scale paper surface runs its figure-8 at ~4.5 m/s: plan for a robot with room to
#: spare (the default bridge limits would refuse it; this measures the service, not limits)
ROOMY = {"max_speed": 10.0, "max_angular_speed": 50.0, "max_jump": 0.02, "max_angle_jump": 0.2}
#: thresholds of "broken"
LATENESS_P99_MS, PLAN_P99_S, LIGHT_P99_MS, ONE_WAY_P99_MS, LEAD_MS = 2.0, 2.0, 100.0, 10.0, 50.0
CRITERIA = ("stream send lateness p99 > 2 ms", "stream lost or reordered a set-point",
            "stream one-way latency p99 > 10 ms",
            "a chunk arrived later than the 50 ms lead (a bridge would underrun)",
            "plan round trip p99 > 2 s", "light query p99 > 100 ms", "any client error")

CLIENT = r"""
import json, sys, threading, time
from meshdmp.client.client import Client
from meshdmp.errors import MeshDMPError
endpoint, skill, n, seconds, k0 = sys.argv[1], sys.argv[2], int(sys.argv[3]), float(sys.argv[4]), int(sys.argv[5])
ROOMY = {"max_speed": 10.0, "max_angular_speed": 50.0, "max_jump": 0.02, "max_angle_jump": 0.2}
clients = [Client([endpoint], timeout=60.0) for _ in range(n)]
for c in clients:
    c.meshes()
print("ready", flush=True)
sys.stdin.readline()
out = []
def run(c, k):
    end = time.monotonic() + seconds
    i = k
    while time.monotonic() < end:
        kind = ("plan", "skills", "plan", "status")[i % 4]
        t0 = time.perf_counter()
        outcome = "ok"
        try:
            if kind == "plan":
                c.plan("paper_surface", skill, duration=1.0, limits=ROOMY)
            elif kind == "skills":
                c.skills()
            else:
                c.status()
        except MeshDMPError as exc:
            outcome = type(exc).__name__ + (f":{exc.code}" if getattr(exc, "code", None) else "")
        out.append((kind, time.perf_counter() - t0, outcome))
        i += 1
threads = [threading.Thread(target=run, args=(c, k0 + j)) for j, c in enumerate(clients)]
for t in threads:
    t.start()
for t in threads:
    t.join()
for c in clients:
    c.close()
print(json.dumps(out), flush=True)
"""


def group_cpu_s(pgid: int) -> float:
    """User + system CPU seconds of every live process in a process group."""
    tick = os.sysconf("SC_CLK_TCK")
    total = 0.0
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[2]) == pgid:
            total += (int(fields[11]) + int(fields[12])) / tick
    return total


def pct(a, scale=1.0):
    a = np.asarray(a, float) * scale
    if not a.size:
        return (float("nan"),) * 3
    return float(np.percentile(a, 50)), float(np.percentile(a, 99)), float(a.max())


def run_phase(c: Client, endpoint: str, skill: str, n_clients: int, server_pgid: int):
    procs = []
    left, k = n_clients, 0
    while left > 0:
        m = min(SESSIONS_PER_PROCESS, left)
        procs.append(subprocess.Popen([sys.executable, "-c", CLIENT, endpoint, skill, str(m),
                                       str(PHASE_S), str(k)], stdin=subprocess.PIPE,
                                      stdout=subprocess.PIPE, text=True))
        left -= m
        k += m
    try:
        for p in procs:
            assert p.stdout.readline().strip() == "ready"
        arrivals: list[float] = []
        with c.open_stream(new_stream_id()) as rx:
            rep = c.start_stream(MESH, skill, stream_id=rx.stream_id, duration=PHASE_S,
                                 delay_s=0.3, limits=ROOMY)
            cpu0, t0 = group_cpu_s(server_pgid), time.monotonic()
            for p in procs:
                p.stdin.write("go\n")
                p.stdin.flush()
            report = rx.run(timeout=30.0, on_chunk=lambda ch: arrivals.append(time.perf_counter()))
            cpu = (group_cpu_s(server_pgid) - cpu0) / (time.monotonic() - t0)
        calls = [x for p in procs for x in json.loads(p.communicate(timeout=120)[0].splitlines()[-1])]
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait(10)
    finished, deadline = [], time.monotonic() + 5.0
    while not finished and time.monotonic() < deadline:  # the streamer reports the end
        finished = [f for f in c.status()[0]["finished"] if f["stream_id"] == rx.stream_id]
        time.sleep(0.1)
    return dict(n=n_clients, calls=calls, report=report, arrivals=arrivals, cpu=cpu,
                plan_s=rep["plan_seconds"], realtime=finished[0]["realtime"] if finished else None)


def test_bench_load(tmp_path):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    toml = f'[stream]\nstreamer_mode = "{STREAMER_MODE}"\n'
    if not REALTIME:
        toml += "realtime_priority = 0\n"
    (tmp_path / "server.toml").write_text(toml)
    extra = ["--config", str(tmp_path / "server.toml")]
    with open(tmp_path / "server.log", "w") as log:
        server = start_server_process(endpoint, tmp_path / "s.sqlite", "load", [MESH],
                                      extra=extra, log=log)
    phases = []
    try:
        with Client([endpoint], timeout=120.0) as c:
            wait_for_server(c, "load", server)
            skill = c.fit(MESH)["skill"]["id"]
            for n in LOADS:
                phases.append(run_phase(c, endpoint, skill, n, server.pid))
    finally:
        stop_server_process(server)

    rows_q, rows_s, broke = [], [], {}

    def breaks(what: str, n: int, bad: bool) -> None:
        if bad and what not in broke:
            broke[what] = n

    for ph in phases:
        n, calls, rep = ph["n"], ph["calls"], ph["report"]
        plans = [t for kind, t, o in calls if kind == "plan" and o == "ok"]
        light = [t for kind, t, o in calls if kind != "plan" and o == "ok"]
        errors: dict[str, int] = {}
        for _, _, o in calls:
            if o != "ok":
                errors[o] = errors.get(o, 0) + 1
        p50, p99, mx = pct(plans, 1e3)
        l50, l99, lmx = pct(light, 1e3)
        rows_q.append([n, len(calls), f"{len(calls) / PHASE_S:.1f}", f"{len(plans) / PHASE_S:.1f}",
                       f"{p50:.0f} / {p99:.0f} / {mx:.0f}", f"{l50:.1f} / {l99:.1f} / {lmx:.1f}",
                       sum(errors.values()) and errors or 0, f"{ph['cpu'] * 100:.0f} %"])
        s = rep.summary()
        lat, one = s["send_lateness_ms"], s["latency_ms"]
        gaps = np.diff(ph["arrivals"]) * 1e3
        rows_s.append([n, f"{s['received']}/{s['expected']}", s["gaps"],
                       f"{lat['p50']:.3f} / {lat['p99']:.3f} / {lat['max']:.2f}",
                       f"{one['p50']:.2f} / {one['p99']:.2f} / {one['max']:.2f}",
                       f"{np.percentile(gaps, 99):.2f} / {gaps.max():.2f}", ph["realtime"]])
        breaks("stream send lateness p99 > 2 ms", n, lat["p99"] > LATENESS_P99_MS)
        breaks("stream lost or reordered a set-point", n, not rep.complete)
        breaks("stream one-way latency p99 > 10 ms", n, one["p99"] > ONE_WAY_P99_MS)
        breaks("a chunk arrived later than the 50 ms lead (a bridge would underrun)", n,
               one["max"] > LEAD_MS)
        breaks("plan round trip p99 > 2 s", n, bool(plans) and p99 > PLAN_P99_S * 1e3)
        breaks("light query p99 > 100 ms", n, bool(light) and l99 > LIGHT_P99_MS)
        breaks("any client error", n, bool(errors))
    print_table(f"Load: queries ({PHASE_S:g} s per phase, one server, 1 planning worker, "
                f"{os.cpu_count()} cores, streamer {STREAMER_MODE}, SCHED_FIFO "
                f"{'allowed' if REALTIME else 'off'})",
                ["clients", "queries", "queries/s", "plans/s", "plan p50/p99/max ms",
                 "light p50/p99/max ms", "errors", "server CPU"], rows_q,
                ["plan = 1 s of trajectory (1001 samples) in the worker process; light = "
                 "skills list / status in the main process. Phase 0: the stream alone "
                 "(baseline). DESIGN-NOTES: a zenoh query round trip is p50 ~0.3 ms, p99 "
                 "~0.45 ms."])
    print_table(f"Load: the live stream during each phase ({PHASE_S:g} s at 1 kHz, 10 "
                "set-points per message)",
                ["clients", "set-points", "gaps", "send lateness p50/p99/max ms",
                 "one-way p50/p99/max ms", "inter-arrival p99/max ms", "SCHED_FIFO"], rows_s,
                ["DESIGN-NOTES baseline: 10 set-points per message at 100 Hz, one-way p50 "
                 "~0.4 ms, p99 ~0.6 ms."])
    order = sorted(broke.items(), key=lambda kv: kv[1])
    held = [w for w in CRITERIA if w not in broke]
    print("What breaks first (clients at which each criterion first failed): "
          + ("; ".join(f"{w} at {n}" for w, n in order) or "nothing")
          + (f". Held up to {LOADS[-1]} clients: {'; '.join(held)}." if held else "."),
          flush=True)
    assert all(ph["report"].header is not None for ph in phases)  # every phase streamed
