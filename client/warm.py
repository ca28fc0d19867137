"""Load (or compile) the robot side's numba kernels before a bridge's 1 kHz loop starts.

The bridge's per-tick work (the set-point checks, the play-out's interpolation, the simulated
robots' step, the recorder's poses) calls compiled kernels (``cache=True``). The first call of
each in a process compiles it (a fresh installation: ~0.35 s of compiling in the 1 kHz loop's
first tick, measured with the iiwa14 demo) or loads it from numba's cache (~13 ms), and each
array type (a set-point decoded from the wire is read-only) is a kernel of its own. So
:func:`warm_bridge_kernels` runs the real thing once on a scratch :class:`Bridge` without a
session: 0.3 s of set-points on a small built-in plane, encoded and fed as chunks, played out
by the real control loop to a simulated impedance robot with a recorder in a temporary
folder. ``meshdmp bridge`` and the demo call it before their bridge subscribes (a library
user calls it before :func:`~meshdmp.client.bridge.run_bridge`), and the installation runs this
module once (``python -m meshdmp.client.warm``, after the server's
warm-up) so even a first bridge finds the cache warm. A simulated arm's own kernels are
loaded by its constructor (:class:`~meshdmp.client.robot.Iiwa14Robot`).
"""

from __future__ import annotations

import math
import tempfile
import time
from pathlib import Path

import numpy as np

__all__ = ["warm_bridge_kernels"]

#: the scratch stream: set-points at 1 kHz on a 5 cm circle, 10 per chunk
_N, _CHUNK, _RADIUS = 300, 10, 0.05


def warm_bridge_kernels() -> float:
    """Play 0.3 s of set-points through a scratch bridge (module docstring); the seconds it
    took."""
    from meshdmp import surfaces
    from meshdmp.errors import MeshDMPError
    from meshdmp.protocol import setpoints
    from meshdmp.protocol.recording import Recorder

    from .bridge import Bridge, BridgeConfig
    from .robot import SimulatedImpedanceRobot

    t0 = time.perf_counter()
    plane = surfaces.plane(size=0.4, n=6, jitter=0.0)
    t = np.arange(_N) / 1000.0
    w = 2 * math.pi * 0.5
    P = np.stack([_RADIUS * np.cos(w * t), _RADIUS * np.sin(w * t), np.zeros(_N)], 1)
    V = np.stack([-_RADIUS * w * np.sin(w * t), _RADIUS * w * np.cos(w * t), np.zeros(_N)], 1)
    down = np.array([1.0, 0.0, 0.0, 0.0])  # the tool's z axis into the plane
    records = setpoints.setpoint_records(0, np.round(t * 1e9).astype(np.int64), P,
                                         np.tile(down, (_N, 1)), np.tile([0.0, 0.0, 1.0], (_N, 1)),
                                         V, last=True)
    # compiling is what this run is for: its loop may fall behind by a compile's seconds
    config = BridgeConfig(prebuffer=0.02, start_timeout=10.0, state_rate_hz=0.0,
                          max_lateness=600.0)
    with tempfile.TemporaryDirectory(prefix="meshdmp-bridge-warm-") as tmp:
        recorder = Recorder(Path(tmp) / "warm.mcap", plane, salvage=False)
        try:
            bridge = Bridge(None, "warm-up", SimulatedImpedanceRobot(), recorder,
                            config=config, mesh=plane)
            bridge.start()
            try:
                for i in range(0, _N, _CHUNK):
                    bridge.feed_chunk(setpoints.encode_chunk(records[i:i + _CHUNK]))
                bridge.wait(timeout=900.0)
            finally:
                report = bridge.close()
        finally:
            recorder.close()
    if report.outcome != "completed" or report.commanded < _N:
        raise MeshDMPError(f"the bridge's warm-up did not play its {_N} set-points "
                           f"({report.commanded} commanded): {report.outcome}: {report.message}")
    return time.perf_counter() - t0


def main() -> int:
    """``python -m meshdmp.client.warm``: warm numba's on-disk cache for the robot side (the
    bridge's loop, and the simulated iiwa14's impedance law, which its constructor loads)."""
    seconds = warm_bridge_kernels()
    t0 = time.perf_counter()
    from .robot import Iiwa14Robot

    Iiwa14Robot().close()
    print(f"meshdmp: the bridge's kernels are compiled (numba cache) in {seconds:.1f} s, the "
          f"simulated iiwa14's in {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
