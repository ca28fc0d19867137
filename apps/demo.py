"""The main job (``meshdmp demo``): server -> fit -> plan -> stream -> bridge -> simulated robot.

The paper's fender experiment (§IV-B) as a service run:

1. start ``meshdmp serve`` as a separate process (peer mode, ``tcp/127.0.0.1:<free port>``,
   multicast scouting off) serving the built-in ``fender`` (a doubly curved 0.5 m x 0.3 m
   part with a crest) and recording to ``<out>/server/``;
2. fit the fender ellipse (diameter ratio 4 across the crest, alpha = 10, N = 20, 2.5 s
   period: 0.126 m/s peak, a polishing speed) through a query;
3. plan one period through a query; with the iiwa14 the plan names robot ``robot1``, whose
   cell file ships with the package (:data:`CELL_FILE`: the arm, the disc tool, the fender's
   pose) and which the server was started with (``--cell robot1=...``): the server checks the
   arm's joint path along the plan and chooses the disc's free spin for the largest joint
   margins; the demo prints the spin and the margins (an unexecutable plan is refused before
   anything moves);
4. run the robot-side bridge for ``robot1`` in this process (a thread) with the simulated robot
   placed by the same cell file, which re-checks the buffered set-points against it before the
   arm moves (``--robot``:
   the KUKA LBR iiwa 14 in pybullet pressing ~10 N on the part, by default; ``point-mass``:
   the free 6-DoF impedance mass) and the bridge's DEFAULT limits, subscribed before the
   stream starts and recording to ``<out>/bridge.mcap`` (commanded and followed poses; with
   the iiwa14 also its joint states and links); ask the server to plan and stream
   ``--duration`` s of set-points at 1 kHz (10 per message at 100 Hz); a plain subscriber
   beside the bridge measures the stream itself (arrivals, gaps, send lateness);
5. draw ``<out>/tracking.png`` (commanded vs followed pose over time, the paper's Fig. 3(b))
   and ``<out>/tracking-3d.png`` (the path on the mesh in 3-D, with the arm) from the
   bridge's recording;
6. stop the server and print a summary (with the iiwa14: tangential tracking error, contact
   force, joint-limit margins, simulation speed) and every file written.

About 40 s with the default 15 s stream.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import threading
import time
from pathlib import Path
from typing import Any

from meshdmp.server.process import free_port, start_server_process, stop_server_process, \
    wait_for_server

MESH = "fender"
#: the robot the demo plans for and streams to (the stream's id: the server checks it against
#: this robot's cell), and its cell file, shipped with the package
ROBOT_ID = "robot1"
CELL_FILE = Path(__file__).with_name("demo_cell.toml")
#: the fit's gains (paper §IV-B: alpha = 10, beta = alpha / 4, N = 20)
DEMO_ALPHA, DEMO_N_BASIS = 10.0, 20
#: how late the bridge's 1 kHz loop may fall behind the wall clock with the simulated iiwa14
#: (s; BridgeConfig's default is 0.2). Its physics and controller run inside the tick (~0.3 ms
#: per 1 ms step here, so 3x real time on an idle core, below 1x when the shared machine is
#: busy); a real arm runs its own loop. Late ticks are caught up back to back, the buffered
#: stream plays out completely, and the report says how late it ran.
DEMO_SIM_MAX_LATENESS = 30.0
#: the jitter buffer with the simulated iiwa14 (s): while the 1 kHz thread computes the arm's
#: physics (and catches up after a busy spell) it holds the interpreter, so the zenoh callbacks
#: and the ingest thread of this process deliver late (hundreds of ms at a load average of 10+
#: on 2 cores); a deeper buffer keeps the stream from running dry meanwhile
DEMO_SIM_PREBUFFER = 1.0
#: the bridge's jitter buffer in the demo (s; BridgeConfig's default is 0.02): play-out runs
#: this far behind the first arrival, so a delivery hiccup shorter than that does not run the
#: buffer dry (a busy 2-core machine shows hiccups of tens of ms, once over 50 ms)
DEMO_PREBUFFER = 0.1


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


class _BridgeThread:
    """``run_bridge`` in a thread of this process (the robot PC's side of the demo)."""

    def __init__(self, session: Any, stream_id: str, robot: Any, recorder: Any, config: Any,
                 mesh: Any, checks: Any = ()) -> None:
        self.ready = threading.Event()
        self.report: Any = None
        self.error: BaseException | None = None
        self._args = (session, stream_id, robot, recorder, config, mesh, checks)
        self.thread = threading.Thread(target=self._run, name="demo-bridge", daemon=True)

    def _run(self) -> None:
        from meshdmp.client.bridge import run_bridge

        session, stream_id, robot, recorder, config, mesh, checks = self._args
        try:
            self.report = run_bridge(session, stream_id, robot, recorder, config=config,
                                     mesh=mesh, ready=self.ready, checks=checks)
        except BaseException as exc:  # reported by the demo
            self.error = exc
            self.ready.set()

    def start(self, timeout: float = 30.0) -> None:
        self.thread.start()
        if not self.ready.wait(timeout) or self.error is not None:
            raise RuntimeError(f"the bridge did not start: {self.error!r}")

    def join(self, timeout: float) -> Any:
        self.thread.join(timeout)
        if self.error is not None:
            raise self.error
        if self.report is None:
            raise RuntimeError(f"the bridge did not finish within {timeout:g} s")
        return self.report


def _print_iiwa(tr: dict[str, Any]) -> None:
    import math

    print(f"  iiwa14 (pybullet, K = diag(2500, 2500, 1200, 180, 180, 180), ~{tr['force_target']:.0f} N "
          f"press): tangential error RMS {tr['tangential_rms'] * 1e3:.2f} mm, max "
          f"{tr['tangential_max'] * 1e3:.2f} mm; orientation RMS "
          f"{math.degrees(tr['orientation_rms']):.3f} deg, max "
          f"{math.degrees(tr['orientation_max']):.3f} deg")
    print(f"    contact force (20 ms mean, over the {tr['contact_seconds']:.2f} s of contact) "
          f"{tr['force_mean']:.2f} +- {tr['force_std']:.2f} N, {100 * tr['force_within']:.1f} % "
          f"within {tr['force_target']:.0f} N +- 30 %, no contact {100 * tr['no_contact']:.2f} %; "
          f"apart: approach {tr['approach_seconds']:.2f} s (max {tr['approach_force_max']:.1f} N), "
          f"retreat {tr['retreat_seconds']:.2f} s (max {tr['retreat_force_max']:.1f} N)")
    print(f"    joint limits (KUKA's LBR iiwa 14 R820): {tr['violations']} violations; peak speed "
          f"{100 * (1 - tr['speed_margin']):.0f} % and torque {100 * (1 - tr['torque_margin']):.0f} % "
          f"of the limits, closest {math.degrees(tr['position_margin']):.1f} deg to a position limit")
    if tr["wall_seconds"] > 0:
        print(f"    simulation: {tr['sim_seconds']:.2f} s simulated in {tr['wall_seconds']:.2f} s "
              f"of compute ({tr['sim_seconds'] / tr['wall_seconds']:.1f}x real time)")


def _print_cell(cell: dict[str, Any]) -> None:
    """The server's pre-flight of the plan in robot1's cell: the chosen spin, the margins."""
    if not cell:
        raise RuntimeError("the plan reply carries no cell report: the server does not know "
                           f"robot {ROBOT_ID!r} (started without --cell {ROBOT_ID}=...)")
    m = cell["position_margin_deg"]
    print(f"      cell {ROBOT_ID} ({CELL_FILE.name}): disc spin about the tool axis "
          f"{cell['spin_deg']:.1f} deg ({'chosen for the largest joint margins' if cell['spin_chosen'] else 'fixed'}); "
          f"joint margins to the position limits "
          + ", ".join(f"{j} {v:.0f}" for j, v in zip(cell["joints"], m))
          + f" deg (smallest {cell['position_margin_min_deg']:.1f} deg, "
          f"{cell['position_margin_joint']}); peak joint speed "
          f"{100 * cell['speed_fraction_peak']:.0f} % of the limit ({cell['speed_joint']}); "
          f"links at least {cell['clearance'] * 1e3:.0f} mm from the part")


def _print_bridge(report: Any) -> None:
    r = report
    print(f"  bridge: {r.received} set-points received, {r.accepted} accepted, "
          f"{r.rejected_total} rejected{' ' + str(r.rejected) if r.rejected else ''}, played out "
          f"over {r.played} ticks; gaps {r.gaps} ({r.missing} missing), duplicates {r.duplicates}")
    stop = ""
    if r.stop_duration is not None:
        stop = f"; stop ramp {r.stop_duration * 1e3:.0f} ms over {r.stop_distance * 1e3:.2f} mm"
    if r.detect_delay is not None and r.outcome != "completed":
        stop += f"; acted {r.detect_delay * 1e3:+.1f} ms from the buffer running dry"
    for _, kind, msg in r.events:
        if kind == "preflight":
            print(f"  bridge pre-flight in its cell: {msg}")
    print(f"  watchdog: {r.outcome} ({r.message or 'no fault'}){stop}")
    print(f"  1 kHz loop: {r.ticks} ticks, lateness p99 {r.p99_lateness * 1e3:.3f} ms, max "
          f"{r.max_lateness * 1e3:.3f} ms; largest step {r.max_step * 1e3:.3f} mm, "
          f"{r.max_angle_step * 1e3:.2f} mrad")
    print(f"  dwell: {r.dwell()}")
    tr = r.tracking
    if tr and "force_mean" in tr:
        _print_iiwa(tr)
    elif tr:
        import math

        print(f"  tracking error (simulated impedance robot, K = diag(2500, 2500, 1200, 180, "
              f"180, 180)): position RMS {tr['position_rms'] * 1e3:.2f} mm, max "
              f"{tr['position_max'] * 1e3:.2f} mm; orientation RMS "
              f"{math.degrees(tr['orientation_rms']):.2f} deg, max "
              f"{math.degrees(tr['orientation_max']):.2f} deg")


#: what each file the demo writes holds (by name pattern)
FILES = (
    ("bridge.mcap", "bridge recording: commanded /setpoints, followed /robot/pose, /mesh, /log; "
                    "iiwa14: /robot/joint_states, /robot/links, /robot/arm"),
    ("tracking.png", "commanded vs followed pose over time (paper Fig. 3(b))"),
    ("tracking-3d.png", "the commanded and followed path on the mesh, 3-D (with the arm)"),
    ("service_stream.csv", "the set-points as received by a plain subscriber"),
    ("demo_server.log", "the server's log"),
)
SERVER_FILES = {"fit": "server recording of the demonstration (/demo, /mesh)",
                "plan": "server recording of the one-period plan (/plan, /setpoints)",
                "stream": "server recording of the stream as sent (/plan, /setpoints, /log)"}


def _print_files(out: Path, server_files: list[Path]) -> None:
    from meshdmp.protocol.recording import summarize

    print(f"  files in {out}/:")
    for name, what in FILES:
        if (out / name).exists():
            print(f"    {name:<19} {what}")
    for p in server_files:
        try:
            s = summarize(p)
            count = f"{s['messages']} messages{'' if s['complete'] else ', INCOMPLETE'}"
        except Exception as exc:  # pragma: no cover - reported, not fatal
            count = f"unreadable: {exc}"
        kind = p.name.split("-", 1)[0]
        print(f"    {p.relative_to(out)}\n      {SERVER_FILES.get(kind, '')}, {count}")
    print("  open the .mcap files in Foxglove, or `meshdmp inspect FILE` (--plot OUT.png)")


def main(args: argparse.Namespace | None = None) -> int:
    """Run the demo; 0 if the stream arrived complete and the bridge played all of it."""
    from meshdmp import surfaces
    from meshdmp.client.bridge import BridgeConfig
    from meshdmp.apps.bridge_cmd import cell_tool, make_robot
    from meshdmp.apps.client_cmds import print_stream_report
    from meshdmp.client.client import Client, new_stream_id
    from meshdmp.apps.plots import plot_recording
    from meshdmp.client.robot import Pose
    from meshdmp.errors import MeshDMPError
    from meshdmp.rotations import quat_angle_many
    from meshdmp.protocol.recording import Recorder

    duration = float(getattr(args, "duration", None) or 15.0)
    robot_kind = getattr(args, "robot", None) or "iiwa14"
    out = Path(getattr(args, "out", None) or "out")
    out.mkdir(parents=True, exist_ok=True)
    rec_dir = out / "server"
    before = set(rec_dir.glob("*.mcap")) if rec_dir.is_dir() else set()
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    db = out / "demo_skills.sqlite"
    server_id = f"demo-{os.getpid()}"
    mesh = surfaces.builtin(MESH)
    print(f"[1/6] starting `meshdmp serve` ({MESH}: a 0.5 m x 0.3 m doubly curved part with a "
          f"crest) on {endpoint}, skills in {db}, recording to {rec_dir}/ ...", flush=True)
    sim = robot_kind == "iiwa14"
    cell_args = ["--cell", f"{ROBOT_ID}={CELL_FILE}"] if sim else []
    with open(out / "demo_server.log", "w") as log:
        proc = start_server_process(endpoint, db, server_id, [MESH],
                                    extra=["--record-dir", str(rec_dir), *cell_args], log=log)
    t_all = time.monotonic()
    report = bridge_report = None
    robot = None
    try:
        with Client([endpoint], timeout=120.0) as c:
            waited = wait_for_server(c, server_id, proc)
            info = c.meshes(MESH)[0]
            print(f"      server {server_id} up after {waited:.1f} s: {info['name']} with "
                  f"{info['n_vertices']} vertices, {info['n_faces']} faces")

            el = surfaces.FENDER_ELLIPSE
            print(f"[2/6] fitting the fender ellipse (ratio {el['ratio']:g}, {el['semi_major'] * 1e3:g} mm "
                  f"semi-major axis across the crest, {el['period']:g} s; alpha {DEMO_ALPHA:g}, "
                  f"N {DEMO_N_BASIS}) through a query ...", flush=True)
            t_demo, X_demo = surfaces.fender_ellipse_demo(mesh)
            fit = c.fit(MESH, t_demo, X_demo, alpha=DEMO_ALPHA, n_basis=DEMO_N_BASIS,
                        name="demo fender ellipse")
            sid = fit["skill"]["id"]
            print(f"      skill {sid}: period {fit['period']:.3f} s, reproduction RMSE "
                  f"{fit['rmse'] * 1e3:.3g} mm (fit {fit['seconds']:.2f} s on the server)")

            print("[3/6] planning one period through a query ...", flush=True)
            t0 = time.monotonic()
            # checked by the server against the bridge's default limits, as the bridge will
            traj = c.plan(MESH, sid, duration=fit["period"], robot=ROBOT_ID if sim else None)
            import numpy as np

            speed = float(np.linalg.norm(traj.velocities, axis=1).max())
            q = traj.orientations
            if q is None:  # the service plans the tool's orientation with every plan
                raise MeshDMPError(f"the plan from {server_id} carries no tool orientations")
            turn = quat_angle_many(q[1:], q[:-1])
            rate = float(turn.max() / traj.dt)
            print(f"      {len(traj)} samples at dt {traj.dt:g} s in "
                  f"{time.monotonic() - t0:.2f} s; peak speed {speed:.3f} m/s, peak tool "
                  f"rotation {rate:.2f} rad/s")
            if sim:
                _print_cell(traj.report.get("cell") or {})
            # with robot1's cell the server pre-flights the 15 s plan before its first chunk
            # (seconds on a busy machine): the bridge waits longer for it
            cfg = BridgeConfig(server_id=server_id,
                               start_timeout=60.0 if sim else BridgeConfig.start_timeout,
                               prebuffer=DEMO_SIM_PREBUFFER if sim else DEMO_PREBUFFER,
                               max_lateness=DEMO_SIM_MAX_LATENESS if sim else BridgeConfig.max_lateness)
            print(f"      bridge limits (the defaults): {cfg.max_speed:g} m/s, "
                  f"{cfg.max_angular_speed:g} rad/s, {cfg.max_jump * 1e3:g} mm per set-point, "
                  f"{cfg.surface_tolerance * 1e3:g} mm from the surface; jitter buffer "
                  f"{cfg.prebuffer * 1e3:g} ms"
                  + (f"; the loop may run up to {cfg.max_lateness:g} s late (the arm's physics "
                     "runs inside the tick: see apps/demo.py)" if sim else ""))
            checks: list[Any] = []
            if sim:
                from meshdmp.cell import load_cell
                from meshdmp.client.bridge.cell_check import CellCheck

                cell = load_cell(CELL_FILE)
                placed = cell.part(MESH)
                robot = make_robot(robot_kind, mesh, Pose.of(placed.position, placed.orientation),
                                   cell_tool(cell))
                checks.append(CellCheck(cell, MESH, mesh, ROBOT_ID))
                print(f"      iiwa14 placed by the same cell file: the part's frame at "
                      f"{placed.pose[:3]} m, yaw {math.degrees(placed.pose[5]):.0f} deg; the bridge "
                      "re-checks the set-points it buffers before the arm moves, then the simulated arm "
                      "waits 5 cm above the stream's first one")
            else:
                robot = make_robot(robot_kind, mesh)

            from meshdmp.client.warm import warm_bridge_kernels

            print(f"      the bridge's 1 kHz loop kernels loaded (numba cache) in "
                  f"{warm_bridge_kernels():.1f} s, before it starts", flush=True)
            print(f"[4/6] bridge + {robot_kind} subscribed; streaming {duration:g} "
                  "s of set-points at 1 kHz (10 per message, 100 Hz) ...", flush=True)
            stream_id = ROBOT_ID if sim else new_stream_id()
            chunks: list[Any] = []
            recorder = Recorder(out / "bridge.mcap", mesh=mesh,
                                metadata={"role": "bridge", "stream_id": stream_id,
                                          "server": server_id, "skill": sid,
                                          "robot": robot_kind})
            try:
                with c.open_stream(stream_id) as rx:
                    bridge = _BridgeThread(c.session, stream_id, robot, recorder, cfg, mesh,
                                           checks)
                    bridge.start()
                    t0 = time.monotonic()
                    rep = c.start_stream(MESH, sid, stream_id=stream_id, duration=duration,
                                         robot=ROBOT_ID if sim else None)
                    print(f"      planned on the server in {rep['plan_seconds']:.2f} s; stream "
                          f"{stream_id} on {rep['setpoints_key']}", flush=True)
                    # the bridge ends after the stream: its jitter buffer, its pre-flight and the
                    # approach come first, and the simulated arm runs behind the wall clock on a
                    # busy machine; wait for its final state that long
                    rx.BRIDGE_GRACE = 60.0 + duration
                    report = rx.run(timeout=30.0, on_chunk=chunks.append)
                    bridge_report = bridge.join(timeout=30.0 + duration)
                print(f"      streamed and played out in {time.monotonic() - t0:.1f} s")
            finally:
                recorder.close()
            _write_csv(out / "service_stream.csv", chunks)

            print("[5/6] drawing the pictures from the bridge's recording ...", flush=True)
            pictures = plot_recording(out / "bridge.mcap", out / "tracking.png")

            summary = report.summary()
            done = [s for st in c.status() for s in st["finished"]
                    if s["stream_id"] == stream_id]
    finally:
        code = stop_server_process(proc)
        if robot is not None:
            robot.close()
    server_files = sorted(set(rec_dir.glob("*.mcap")) - before) if rec_dir.is_dir() else []

    print("[6/6] what happened:")
    print_stream_report(summary)
    if done:
        rt = "SCHED_FIFO" if done[0]["realtime"] else \
            "normal priority (SCHED_FIFO refused: no CAP_SYS_NICE)"
        print(f"  server side: {done[0]['chunks_sent']} chunks sent, streamer thread at {rt}")
    _print_bridge(bridge_report)
    p99 = summary["send_lateness_ms"].get("p99")
    if p99 is not None and p99 > 2.0:
        print(f"  note: send lateness p99 {p99:.2f} ms is above the 2 ms target "
              "(a busy machine?)")
    if len(pictures) < 2:
        print(f"  note: only {len(pictures)} picture(s) written")
    _print_files(out, server_files)
    print(f"server stopped (exit code {code}); demo took {time.monotonic() - t_all:.1f} s")
    ok = (report.complete and bridge_report.outcome == "completed"
          and bridge_report.rejected_total == 0)
    return 0 if ok else 1


if __name__ == "__main__":  # pragma: no cover
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=15.0)
    parser.add_argument("--out", default="out")
    parser.add_argument("--robot", choices=("iiwa14", "point-mass"), default="iiwa14")
    sys.exit(main(parser.parse_args()))
