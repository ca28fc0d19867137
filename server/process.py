"""``meshdmp serve`` in a child process: a free loopback port, start, wait until it is up, stop.

One implementation for everything that runs a real server beside itself: ``meshdmp demo``,
the integration tests and the benchmarks. The child is the real command (``python -m
meshdmp.apps.cli serve ...``), in a session of its own, so that a signal to the caller's
process group does not reach it and :func:`stop_server_process` ends it on purpose.
"""

from __future__ import annotations

import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import IO, Any

from meshdmp.errors import NoServerError

__all__ = ["free_port", "start_server_process", "stop_server_process", "wait_for_server"]


def free_port() -> int:
    """A TCP port on 127.0.0.1 that is free right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def start_server_process(endpoint: str | None, db: Path, server_id: str, meshes: list[str],
                         extra: list[str] | None = None,
                         log: IO[Any] | None = None) -> subprocess.Popen[bytes]:
    """``meshdmp serve`` in a child process (stop it with :func:`stop_server_process`).

    ``endpoint`` is where it listens (None: pass ``--listen`` in ``extra``, e.g.
    ``["--listen", "none", "--mode", "client", "--connect", router]``); ``log`` (an open
    file) takes its output, else it is discarded.
    """
    cmd = [sys.executable, "-m", "meshdmp.apps.cli", "serve", "--db", str(db), "--id", server_id]
    if endpoint is not None:
        cmd += ["--listen", endpoint]
    for m in meshes:
        cmd += ["--mesh", m]
    cmd += extra or []
    return subprocess.Popen(cmd, stdout=log or subprocess.DEVNULL,
                            stderr=log or subprocess.DEVNULL,
                            start_new_session=True)


def wait_for_server(client: Any, server_id: str, proc: subprocess.Popen[bytes] | None = None,
                    timeout: float = 120.0) -> float:
    """Wait until ``server_id``'s liveliness token is visible to ``client`` (a
    :class:`meshdmp.client.client.Client`); seconds waited. :class:`NoServerError` when
    ``proc`` exits first or ``timeout`` passes."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if proc is not None and proc.poll() is not None:
            raise NoServerError(f"the server process exited with code {proc.returncode} "
                                "before it was ready")
        if server_id in client.servers(timeout=0.5):
            return time.monotonic() - t0
        time.sleep(0.1)
    raise NoServerError(f"server {server_id} did not come up within {timeout:g} s")


def stop_server_process(proc: subprocess.Popen[bytes], timeout: float = 20.0) -> int:
    """SIGTERM, then SIGKILL after ``timeout``; the exit code."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)
    return int(proc.returncode)
