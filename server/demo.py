"""The service demo (``meshdmp demo``): server, fit, plan and a 1 kHz stream on loopback.

1. start ``meshdmp serve`` as a separate process (peer mode, ``tcp/127.0.0.1:<free port>``,
   multicast scouting off) serving the built-in ``paper_surface``;
2. fit the built-in figure-8 demonstration through a query;
3. plan one period through a query;
4. subscribe to a new stream, ask the server to plan and stream ``--duration`` s of
   set-points at 1 kHz (10 per message at 100 Hz), receive all of it;
5. print what happened (counts, gaps, send lateness, latency) and write the received
   set-points to ``<out>/service_stream.csv``; stop the server.
"""

from __future__ import annotations

import argparse
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

MESH = "paper_surface"


def free_port() -> int:
    """A TCP port on 127.0.0.1 that is free right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def start_server_process(endpoint: str | None, db: Path, server_id: str, meshes: list[str],
                         extra: list[str] | None = None, log: Any = None) -> subprocess.Popen:
    """``meshdmp serve`` in a child process (stop it with :func:`stop_server_process`).

    ``endpoint`` is where it listens (None: pass ``--listen`` in ``extra``, e.g.
    ``["--listen", "none", "--mode", "client", "--connect", router]``).
    """
    cmd = [sys.executable, "-m", "meshdmp.cli", "serve", "--db", str(db), "--id", server_id]
    if endpoint is not None:
        cmd += ["--listen", endpoint]
    for m in meshes:
        cmd += ["--mesh", m]
    cmd += extra or []
    return subprocess.Popen(cmd, stdout=log or subprocess.DEVNULL,
                            stderr=log or subprocess.DEVNULL,
                            start_new_session=True)


def wait_for_server(client: Any, server_id: str, proc: subprocess.Popen | None = None,
                    timeout: float = 120.0) -> float:
    """Wait until ``server_id``'s liveliness token is visible; seconds waited."""
    from meshdmp.errors import NoServerError

    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if proc is not None and proc.poll() is not None:
            raise NoServerError(f"the server process exited with code {proc.returncode} "
                                "before it was ready")
        if server_id in client.servers(timeout=0.5):
            return time.monotonic() - t0
        time.sleep(0.1)
    raise NoServerError(f"server {server_id} did not come up within {timeout:g} s")


def stop_server_process(proc: subprocess.Popen, timeout: float = 20.0) -> int:
    """SIGTERM, then SIGKILL after ``timeout``; the exit code."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)
    return int(proc.returncode)


def _write_csv(path: Path, chunks: list[Any]) -> None:
    import numpy as np

    if not chunks:
        return
    rec = np.concatenate([c.records for c in chunks])
    cols = [rec["seq"][:, None].astype(float), rec["t_ns"][:, None] / 1e9, rec["position"],
            rec["orientation"], rec["normal"], rec["velocity"],
            (rec["flags"] & 1)[:, None].astype(float)]
    np.savetxt(path, np.hstack(cols), delimiter=",", comments="", fmt="%.9g",
               header="seq,t,x,y,z,qx,qy,qz,qw,nx,ny,nz,vx,vy,vz,hit_boundary")


def main(args: argparse.Namespace | None = None) -> int:
    """Run the demo; 0 if every set-point arrived once and in order."""
    from meshdmp.client.cli import print_stream_report
    from meshdmp.client.client import Client

    duration = float(getattr(args, "duration", None) or 15.0)
    out = Path(getattr(args, "out", None) or "out")
    out.mkdir(parents=True, exist_ok=True)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    db = out / "demo_skills.sqlite"
    server_id = f"demo-{os.getpid()}"
    print(f"[1/5] starting `meshdmp serve` ({MESH}) on {endpoint}, skills in {db} ...",
          flush=True)
    with open(out / "demo_server.log", "w") as log:
        proc = start_server_process(endpoint, db, server_id, [MESH], log=log)
    t_all = time.monotonic()
    try:
        with Client([endpoint], timeout=120.0) as c:
            waited = wait_for_server(c, server_id, proc)
            mesh = c.meshes(MESH)[0]
            print(f"      server {server_id} up after {waited:.1f} s: {mesh['name']} with "
                  f"{mesh['n_vertices']} vertices, {mesh['n_faces']} faces")

            print("[2/5] fitting the built-in figure-8 demonstration through a query ...",
                  flush=True)
            fit = c.fit(MESH, name="demo figure-8")
            sid = fit["skill"]["id"]
            print(f"      skill {sid}: period {fit['period']:.3f} s, reproduction RMSE "
                  f"{fit['rmse']:.3g} m (fit {fit['seconds']:.2f} s on the server)")

            print("[3/5] planning one period through a query ...", flush=True)
            t0 = time.monotonic()
            traj = c.plan(MESH, sid, duration=fit["period"])
            print(f"      {len(traj)} samples at dt {traj.dt:g} s in "
                  f"{time.monotonic() - t0:.2f} s (positions, velocities, normals, "
                  "orientations)")

            print(f"[4/5] streaming {duration:g} s of set-points at 1 kHz (10 per message, "
                  "100 Hz) to a subscriber ...", flush=True)
            chunks: list[Any] = []
            t0 = time.monotonic()
            with c.open_stream() as rx:
                rep = c.start_stream(MESH, sid, stream_id=rx.stream_id, duration=duration)
                print(f"      planned on the server in {rep['plan_seconds']:.2f} s; stream "
                      f"{rx.stream_id} on {rep['setpoints_key']}", flush=True)
                report = rx.run(timeout=30.0, on_chunk=chunks.append)
            print(f"      received in {time.monotonic() - t0:.1f} s")

            print("[5/5] what happened:")
            summary = report.summary()
            print_stream_report(summary)
            done = [s for st in c.status() for s in st["finished"]
                    if s["stream_id"] == rx.stream_id]
            if done:
                rt = "SCHED_FIFO" if done[0]["realtime"] else \
                    "normal priority (SCHED_FIFO refused: no CAP_SYS_NICE)"
                print(f"  server side: {done[0]['chunks_sent']} chunks sent, streamer thread "
                      f"at {rt}")
            csv = out / "service_stream.csv"
            _write_csv(csv, chunks)
            print(f"  wrote {csv} ({summary['received']} set-points)")
            p99 = summary["send_lateness_ms"].get("p99")
            if p99 is not None and p99 > 2.0:
                print(f"  note: send lateness p99 {p99:.2f} ms is above the 2 ms target "
                      "(a busy machine?)")
    finally:
        code = stop_server_process(proc)
    print(f"server stopped (exit code {code}); demo took {time.monotonic() - t_all:.1f} s")
    return 0 if report.complete else 1


if __name__ == "__main__":  # pragma: no cover
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=15.0)
    parser.add_argument("--out", default="out")
    sys.exit(main(parser.parse_args()))
