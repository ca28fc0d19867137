"""The robot side's warm-up (meshdmp.client.warm): after it, a bridge's 1 kHz loop neither
compiles a numba kernel nor loads one from numba's cache (a load measured ~13 ms at the first
tick, a compile 0.35 s on a fresh installation). In a fresh process, each first use of a kernel
signature (numba's compile events, and its cache's ``load_overload``) is counted per thread
while a bridge with no session plays a stream the warm-up did not (a circle on the fender,
through the real control loop, recorder on) to the simulated iiwa14 (the demo's arm, whose state
and recording reach rotation kernels the point mass does not). Without the warm-up that loop
makes first uses (run by hand: 1 compile into an empty cache, 1 load from a warm one)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading

import numpy as np
from numba.core import caching, event

from meshdmp import surfaces
from meshdmp.client.bridge import Bridge, BridgeConfig
from meshdmp.client.robot import Iiwa14Robot, Pose
from meshdmp.client.warm import warm_bridge_kernels
from meshdmp.experiment import face_centre_near
from meshdmp.protocol import setpoints
from meshdmp.protocol.recording import Recorder
from meshdmp.rotations import quat_from_matrix_many


class _FirstUses(event.Listener):
    """The thread of each numba compile, and of each load from numba's cache, while it listens
    (:meth:`listen`)."""

    def __init__(self):
        self.threads: list[str] = []

    def on_start(self, ev):
        self.threads.append(threading.current_thread().name)

    def on_end(self, ev):
        pass

    def listen(self):
        load = caching.Cache.load_overload

        def counted(cache, *args, **kwargs):
            self.threads.append(threading.current_thread().name)
            return load(cache, *args, **kwargs)

        caching.Cache.load_overload = counted  # this test's own process only
        event.register("numba:compile", self)


def _play_after(warm: bool, out) -> dict:
    """The bridge's run (module docstring), after the warm-up or not: 0.5 s on a 1 cm circle in
    the fender's tangent plane at a face centre, the tool's z axis into the part."""
    if warm:
        warm_bridge_kernels()
    listener = _FirstUses()
    listener.listen()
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
            "n": len(records), "loop_first_uses": listener.threads.count("bridge-1kHz"),
            "first_uses": len(listener.threads)}


def _in_a_fresh_process(tmp_path, warm: bool) -> dict:
    out = tmp_path / f"run-{warm}"
    out.mkdir()
    code = (f"import json, pathlib, sys; sys.path.insert(0, {os.path.dirname(__file__)!r}); "
            f"from test_bridge_warm import _play_after; "
            f"print(json.dumps(_play_after({warm}, pathlib.Path({str(out)!r}))))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=900)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_no_kernel_is_compiled_or_loaded_in_the_1khz_loop_after_the_warm_up(tmp_path):
    run = _in_a_fresh_process(tmp_path, True)
    assert run["outcome"] == "completed", run["message"]
    assert run["accepted"] == run["n"]
    # the listener hears this process's first uses (the arm's own kernels, its constructor's)
    assert run["first_uses"] > 0
    assert run["loop_first_uses"] == 0, (
        f"{run['loop_first_uses']} numba kernels compiled or loaded in the 1 kHz loop after "
        "the warm-up")
