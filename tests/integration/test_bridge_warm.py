"""The robot side's warm-up (meshdmp.client.warm): after it, a bridge's 1 kHz loop compiles
nothing. In a process with an empty numba cache (a fresh installation), numba's compile events
are counted per thread while a bridge with no session plays a stream the warm-up did not (the
fender's ellipse, through the real control loop, recorder on) to the simulated iiwa14 (the
demo's arm, whose state and recording reach rotation kernels the point mass does not). Without
the warm-up that loop compiles (two kernels, 0.35 s, in the demo on a fresh installation)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading

import numpy as np
from numba.core import event

from meshdmp import surfaces
from meshdmp.client.bridge import Bridge, BridgeConfig
from meshdmp.client.robot import Iiwa14Robot, Pose
from meshdmp.client.warm import warm_bridge_kernels
from meshdmp.experiment import face_centre_near
from meshdmp.protocol import setpoints
from meshdmp.protocol.recording import Recorder
from meshdmp.rotations import quat_from_matrix_many


class _Compiles(event.Listener):
    """The thread of each numba compile that starts while it listens."""

    def __init__(self):
        self.threads: list[str] = []

    def on_start(self, ev):
        self.threads.append(threading.current_thread().name)

    def on_end(self, ev):
        pass


def _play_after(warm: bool, out) -> dict:
    """The bridge's run (module docstring), after the warm-up or not: 0.5 s on a 1 cm circle in
    the fender's tangent plane at a face centre, the tool's z axis into the part."""
    if warm:
        warm_bridge_kernels()
    listener = _Compiles()
    event.register("numba:compile", listener)
    fender = surfaces.builtin("fender")
    robot = Iiwa14Robot(fender)
    g = face_centre_near(fender, [0.0, 0.0, 0.0])
    n = fender.normal(g)
    x = np.cross(n, [0.0, 0.0, 1.0] if abs(n[2]) < 0.9 else [1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(n, x)
    t = np.arange(500) / 1000.0
    w = 2 * np.pi * 2.0
    P = g.position + 0.01 * (np.cos(w * t)[:, None] * x + np.sin(w * t)[:, None] * y)
    V = 0.01 * w * (-np.sin(w * t)[:, None] * x + np.cos(w * t)[:, None] * y)
    Q = np.tile(quat_from_matrix_many(np.column_stack([x, np.cross(-n, x), -n])), (len(t), 1))
    robot.start_at(Pose(P[0], Q[0]))
    records = setpoints.setpoint_records(0, np.round(t * 1e9).astype(np.int64), P, Q,
                                         np.tile(n, (len(t), 1)), V, last=True)
    try:
        recorder = Recorder(out / "bridge.mcap", fender)
        bridge = Bridge(None, "after-warm", robot, recorder,
                        config=BridgeConfig(state_rate_hz=0.0, max_lateness=600.0), mesh=fender)
        bridge.start()
        try:
            for i in range(0, len(records), 10):
                bridge.feed_chunk(setpoints.encode_chunk(records[i:i + 10]))
            bridge.wait(timeout=600.0)
        finally:
            report = bridge.close()
            recorder.close()
            robot.close()
    finally:
        event.unregister("numba:compile", listener)
    return {"outcome": report.outcome, "message": report.message, "accepted": report.accepted,
            "n": len(records), "loop_compiles": listener.threads.count("bridge-1kHz"),
            "compiles": len(listener.threads)}


def _in_a_fresh_process(tmp_path, warm: bool) -> dict:
    cache = tmp_path / f"numba-{warm}"
    out = tmp_path / f"run-{warm}"
    out.mkdir()
    code = (f"import json, pathlib, sys; sys.path.insert(0, {os.path.dirname(__file__)!r}); "
            f"from test_bridge_warm import _play_after; "
            f"print(json.dumps(_play_after({warm}, pathlib.Path({str(out)!r}))))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=900, env={**os.environ, "NUMBA_CACHE_DIR": str(cache)})
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_no_kernel_compiles_in_the_1khz_loop_after_the_warm_up(tmp_path):
    run = _in_a_fresh_process(tmp_path, True)
    assert run["outcome"] == "completed", run["message"]
    assert run["accepted"] == run["n"]
    # the listener hears this process's compiles (the arm's own kernels, its constructor's)
    assert run["compiles"] > 0
    assert run["loop_compiles"] == 0, (
        f"{run['loop_compiles']} numba compiles in the 1 kHz loop after the warm-up")
