"""A fresh installation's first requests (issue 20, part 2), each case in its own empty
``NUMBA_CACHE_DIR`` (what a fresh clone has: no compiled kernel anywhere).

* baseline: ``warm_kernels = false`` (the server before issue 20): the first fit compiles;
* server warm-up: the workers compile every kernel before the liveliness token (the
  server's start takes it instead);
* install + server: ``python -m meshdmp.server.warm`` first (what ``make`` runs after
  installing), then the server finds numba's cache warm.

For each: the server's start (process start to liveliness token), the first and second
fit (the built-in figure-8 on the fender, through the service) and the first and second
5 s plan, in wall time and in the worker's CPU time (the machine is shared: CPU time is what
a request cost, wall time what the load let it have). Acceptance: with the warm-up, the first fit and the first plan each within 2x of
the second (printed as verdicts).
"""

from __future__ import annotations

import os
import subprocess
import sys
import time

from benchutil import fmt_time, print_table, verdict
from meshdmp.server.process import free_port, start_server_process, stop_server_process, \
    wait_for_server
from meshdmp.client.client import Client

sys.path.insert(0, os.path.dirname(__file__))
from bench_plan_wire import _cpu_seconds, _descendants  # noqa: E402

MESH = "fender"


def _case(tmp_path, name, *, warm_server, install):
    cache = tmp_path / f"numba-{name}"
    cache.mkdir()
    env_before = os.environ.get("NUMBA_CACHE_DIR")
    os.environ["NUMBA_CACHE_DIR"] = str(cache)
    out = {}
    try:
        if install:
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-m", "meshdmp.server.warm"], check=True,
                           timeout=1800)
            out["install"] = time.perf_counter() - t0
        conf = tmp_path / f"{name}.toml"
        conf.write_text(f"[server]\nwarm_kernels = {'true' if warm_server else 'false'}\n")
        ep = f"tcp/127.0.0.1:{free_port()}"
        t0 = time.perf_counter()
        with open(tmp_path / f"server-{name}.log", "w") as log:
            server = start_server_process(ep, tmp_path / f"{name}.sqlite", f"first-{name}",
                                          [MESH], extra=["--config", str(conf)], log=log)
        try:
            with Client([ep], timeout=1800.0) as c:
                wait_for_server(c, f"first-{name}", server, timeout=1800)
                out["start"] = time.perf_counter() - t0
                kids = _descendants(server.pid)  # the worker: its CPU is what a request cost
                for what, call in (("fit", lambda: c.fit(MESH)["skill"]["id"]),
                                   ("plan", lambda: c.plan(MESH, sid, duration=5.0))):
                    for k in (1, 2):
                        cpu0, t0 = _cpu_seconds(kids), time.perf_counter()
                        got = call()
                        out[f"{what}{k}"] = time.perf_counter() - t0
                        out[f"{what}{k} cpu"] = _cpu_seconds(kids) - cpu0
                        if what == "fit":
                            sid = got
        finally:
            stop_server_process(server)
        out["log"] = [line for line in (tmp_path / f"server-{name}.log").read_text()
                      .splitlines() if "kernels" in line]
    finally:
        if env_before is None:
            os.environ.pop("NUMBA_CACHE_DIR", None)
        else:
            os.environ["NUMBA_CACHE_DIR"] = env_before
    return out


def test_bench_first_request_on_a_fresh_install(tmp_path):
    cases = {"baseline: no warm-up (warm_kernels = false)": _case(tmp_path, "cold",
                                                             warm_server=False, install=False),
             "server warm-up, empty cache": _case(tmp_path, "server", warm_server=True,
                                                  install=False),
             "install warm-up, then server warm-up": _case(tmp_path, "install",
                                                           warm_server=True, install=True)}
    rows, notes = [], []
    for name, r in cases.items():
        rows.append([name, fmt_time(r["install"]) if "install" in r else "-",
                     fmt_time(r["start"]), fmt_time(r["fit1"]), fmt_time(r["fit2"]),
                     f"{r['fit1'] / r['fit2']:.2f}x",
                     f"{r['fit1 cpu'] / r['fit2 cpu']:.2f}x", fmt_time(r["plan1"]),
                     fmt_time(r["plan2"]), f"{r['plan1'] / r['plan2']:.2f}x",
                     f"{r['plan1 cpu'] / r['plan2 cpu']:.2f}x"])
        notes.extend(f"{name}: server log: {line}" for line in r["log"])
    for name in list(cases)[1:]:
        r = cases[name]
        ok = r["fit1"] <= 2 * r["fit2"] and r["plan1"] <= 2 * r["plan2"]
        cpu = r["fit1 cpu"] <= 2 * r["fit2 cpu"] and r["plan1 cpu"] <= 2 * r["plan2 cpu"]
        notes.append(f"{name}: first fit and first plan within 2x of the second: wall time "
                     f"{verdict(ok)}, worker CPU {verdict(cpu)} (load average "
                     f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs)")
    print_table("First requests on a fresh install (each in an empty NUMBA_CACHE_DIR; "
                f"{MESH}, one worker; tests/benchmarks/bench_first_request.py)",
                ["case", "install warm-up", "server start -> token", "fit 1", "fit 2",
                 "fit 1 / 2", "(worker CPU)", "plan 5 s 1", "plan 2", "plan 1 / 2",
                 "(worker CPU)"], rows, notes)
