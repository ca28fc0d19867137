"""The server's warm-up compiles the warm exact log's entries (issue 20: a server's first
``mesh.log`` costs what its second does)."""

from __future__ import annotations

import subprocess
import sys

#: run in a fresh process: a dispatcher has signatures only once called (compiled or loaded)
_CHECK = """
from meshdmp import _log_query
entries = (_log_query.log_at_position, _log_query.log_at_positions, _log_query.log_at_surface_point)
assert not any(f.signatures for f in entries), "compiled before the warm-up"
from meshdmp.server.warm import warm_kernels
warm_kernels()
print([len(f.signatures) for f in entries])
"""


def test_warm_kernels_reach_the_log_queries():
    out = subprocess.run([sys.executable, "-c", _CHECK], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    counts = eval(out.stdout.strip().splitlines()[-1])
    assert all(n >= 1 for n in counts), counts
