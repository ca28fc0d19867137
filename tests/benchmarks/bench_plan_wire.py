"""Plans at wire speed (issue 20): JSON against binary plan parts, in one run.

1. Where a 1 s plan's time goes, in-process on the fender (one catalog, as a worker holds
   it): the plan itself, the JSON reply (``tolist`` + encode) and its decoding, the binary
   parts and theirs.
2. Through the service (``meshdmp serve --mesh fender``, one worker, loopback): plans/s of
   1 s plans with 4 requests in flight (the worker never waits for the network), JSON
   (the baseline) beside binary; round trip of one 1 s and one 15 s plan against the
   server's own compute time (``seconds`` of the reply).

Acceptance (issue 20, printed as verdicts; the machine is shared, so nothing is asserted
but correctness): >= 200 plans/s per worker with binary parts; a 15 s plan's round trip
<= 2x its server compute.
"""

from __future__ import annotations

import os
import statistics
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from benchutil import fmt_time, print_table, verdict
from meshdmp.server.process import free_port, start_server_process, stop_server_process, \
    wait_for_server
from meshdmp.client.client import Client
from meshdmp.protocol import binary_parts
from meshdmp.protocol import messages
from meshdmp.server import handlers, workers
from meshdmp.server.config import ServerConfig, mesh_spec

N_THROUGHPUT = 300
IN_FLIGHT = 4
N_ROUND_TRIP = 20
TARGET_PLANS_S = 200.0


def _descendants(pid):
    """Pids of a process's descendants (Linux /proc)."""
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        for task in os.listdir(f"/proc/{p}/task"):
            try:
                with open(f"/proc/{p}/task/{task}/children") as f:
                    kids = [int(k) for k in f.read().split()]
            except OSError:
                kids = []
            out += kids
            todo += kids
    return out


def _cpu_seconds(pids):
    """CPU seconds of these processes so far: the scheduler's nanosecond count of each of
    their threads (``/proc/PID/task/TID/schedstat``), else user + system clock ticks (10 ms:
    too coarse for one request of a few ms)."""
    tick = os.sysconf("SC_CLK_TCK")
    total = 0.0
    for p in pids:
        try:
            tasks = os.listdir(f"/proc/{p}/task")
            ns = 0
            for task in tasks:
                with open(f"/proc/{p}/task/{task}/schedstat") as f:
                    ns += int(f.read().split()[0])
            total += ns / 1e9
            continue
        except (OSError, ValueError, IndexError):
            pass
        try:
            with open(f"/proc/{p}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
            total += (int(fields[11]) + int(fields[12])) / tick
        except OSError:
            pass
    return total


def _median(fn, n=30):
    """Median CPU seconds of this thread per call (the machine is shared: CPU time is what
    a stage costs, wall time what the load lets it have)."""
    fn()
    out = []
    for _ in range(n):
        t0 = time.thread_time()
        fn()
        out.append(time.thread_time() - t0)
    return statistics.median(out)


def _profile(tmp_path):
    """Per-stage seconds of a 1 s plan on the fender, in-process."""
    cfg = ServerConfig(server_id="bench", meshes=[mesh_spec("fender")],
                       skills_db=str(tmp_path / "p.sqlite"), worker_nice=0)
    cat = workers.build_catalog(cfg)
    sid = handlers.handle_fit(cat, "fender", messages.FitRequest())["skill"]["id"]
    rows = {}
    for enc in ("json", "binary"):
        req = messages.PlanRequest(skill=sid, duration=1.0, encoding=enc)
        payload = req.encode()
        workers._CATALOG = cat
        try:
            rows[f"worker task ({enc}: decode, plan, encode)"] = _median(
                lambda: workers.run_plan("fender", payload))
            out = workers.run_plan("fender", payload)
        finally:
            workers._CATALOG = None
        if enc == "json":
            rows["client decode (json: parse, np.asarray)"] = _median(
                lambda: [np.asarray(messages.decode_reply(p)["positions"]) for p in out])
            rows["  of it: JSON bytes"] = sum(map(len, out))
        else:
            rows["client decode (binary: frombuffer, copy)"] = _median(
                lambda: binary_parts.assemble_plan([binary_parts.decode_plan_part(b) for b in out[1:]]))
            rows["  of it: binary bytes"] = sum(map(len, out))
    req = messages.PlanRequest(skill=sid, duration=1.0)
    rows["plan itself (handlers.plan: skill lookup, rollout, orientation, peaks)"] = _median(
        lambda: handlers.plan(cat, "fender", req))
    p = handlers.plan(cat, "fender", req)
    rows["  of it: reply 'seconds' (rollout, orientation, peaks; wall)"] = p.seconds
    rows["  of it: skill lookup (SQLite exists)"] = _median(lambda: cat.skill(sid))
    rows["JSON reply: tolist + encode"] = _median(
        lambda: messages.encode({"t": p.t.tolist(), "positions": p.positions.tolist(),
                            "velocities": p.velocities.tolist(), "normals": p.normals.tolist(),
                            "orientations": p.orientations.tolist(),
                            "hit_boundary": p.hit_boundary.tolist()}))
    rows["binary parts: encode"] = _median(
        lambda: binary_parts.encode_plan_parts(p.t, p.positions, p.orientations, p.normals,
                                     p.velocities, p.hit_boundary))
    return rows


def _service(tmp_path):
    ep = f"tcp/127.0.0.1:{free_port()}"
    with open(tmp_path / "server.log", "w") as log:
        server = start_server_process(ep, tmp_path / "s.sqlite", "bench-wire", ["fender"],
                                      extra=["--workers", "1"], log=log)
    out = {}
    try:
        with Client([ep], timeout=120.0) as c:
            wait_for_server(c, "bench-wire", server)
            sid = c.fit("fender")["skill"]["id"]
            for enc in ("json", "binary"):
                def one(_i=0, enc=enc, duration=1.0):
                    return c.plan("fender", sid, duration=duration, encoding=enc)

                for _ in range(10):
                    one()
                kids = _descendants(server.pid)  # the worker (and the idle streamer)
                cpu0, t0 = _cpu_seconds(kids), time.perf_counter()
                with ThreadPoolExecutor(IN_FLIGHT) as ex:
                    n = sum(len(tr) == 1001 for tr in ex.map(one, range(N_THROUGHPUT)))
                out[enc, "plans/s"] = n / (time.perf_counter() - t0)
                out[enc, "cpu"] = (_cpu_seconds(kids) - cpu0) / n
                assert n == N_THROUGHPUT
                for duration in (1.0, 15.0):
                    trips = []
                    for _ in range(N_ROUND_TRIP if duration == 1.0 else 7):
                        t0 = time.perf_counter()
                        one(duration=duration)
                        trips.append(time.perf_counter() - t0)
                    out[enc, duration] = statistics.median(trips)
            a = c.plan("fender", sid, duration=15.0, encoding="json")
            b = c.plan("fender", sid, duration=15.0, encoding="binary")
            out["same"] = all(np.array_equal(getattr(a, k), getattr(b, k)) for k in (
                "t", "positions", "velocities", "normals", "orientations", "hit_boundary"))
            out["compute"] = {d: _server_seconds(c, sid, d) for d in (1.0, 15.0)}
    finally:
        stop_server_process(server)
    return out


def _server_seconds(c, sid, duration):
    """Median ``seconds`` (the server's compute) of a plan's reply, read raw."""
    import zenoh

    from meshdmp.protocol import keys

    vals = []
    req = messages.PlanRequest(skill=sid, duration=duration, encoding="binary").encode()
    for _ in range(5):
        for r in c.session.get(keys.plan_key("fender"), payload=req, timeout=60.0,
                               consolidation=zenoh.ConsolidationMode.NONE):
            data = r.ok.payload.to_bytes()
            if not binary_parts.is_binary_part(data):
                vals.append(messages.decode_reply(data)["seconds"])
    return statistics.median(vals)


def test_bench_plan_wire(tmp_path):
    prof = _profile(tmp_path)
    print_table("Where a 1 s plan (1001 samples) on the fender spends its time, in-process "
                f"(CPU time per call, median; load average {os.getloadavg()[0]:.1f} on "
                f"{os.cpu_count()} CPUs)", ["stage", "CPU time / size"],
                [[k, f"{v / 1e3:.0f} kB" if "bytes" in k else fmt_time(v)]
                 for k, v in prof.items()])
    s = _service(tmp_path)
    comp = s["compute"]
    rows = [[enc + (" (baseline)" if enc == "json" else ""), f"{s[enc, 'plans/s']:.0f}",
             fmt_time(s[enc, "cpu"]), f"{1 / s[enc, 'cpu']:.0f}", fmt_time(s[enc, 1.0]), fmt_time(s[enc, 15.0]),
             f"{s[enc, 15.0] / comp[15.0]:.2f}x"] for enc in ("json", "binary")]
    rate = s["binary", "plans/s"]
    ratio = s["binary", 15.0] / comp[15.0]
    print_table("Plans through the service: fender, one worker, loopback "
                "(tests/benchmarks/bench_plan_wire.py)",
                ["encoding", f"1 s plans/s ({IN_FLIGHT} in flight)",
                 "worker CPU per plan", "plans per worker CPU-second", "1 s round trip p50",
                 "15 s round trip p50", "15 s round trip / server compute"], rows,
                [f"server compute (reply 'seconds', median): 1 s plan {fmt_time(comp[1.0])}, "
                 f"15 s plan {fmt_time(comp[15.0])}; load average during the run "
                 f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs",
                 f">= {TARGET_PLANS_S:g} plans/s per worker with binary parts: "
                 f"{verdict(rate >= TARGET_PLANS_S)} ({rate:.0f}; JSON "
                 f"{s['json', 'plans/s']:.0f})",
                 f"15 s plan round trip <= 2x server compute: {verdict(ratio <= 2.0)} "
                 f"({ratio:.2f}x)",
                 f"binary plan = JSON plan, bit for bit (15 s): {s['same']}"])
    assert s["same"]
