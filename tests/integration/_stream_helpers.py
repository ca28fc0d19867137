"""Helpers of the bridge tests: the stand-in set-point server process and loopback sessions."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

from meshdmp.server.process import free_port

__all__ = ["Publisher", "free_port", "session"]

PUBLISHER = Path(__file__).with_name("_stream_publisher.py")
ROOT = Path(__file__).resolve().parents[2]


class Publisher:
    """The stand-in server process (see _stream_publisher.py)."""

    def __init__(self, **opts):
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        opts["listen"] = self.endpoint
        self.endpoints = [self.endpoint]
        if opts.get("rogue"):
            opts["rogue_listen"] = f"tcp/127.0.0.1:{free_port()}"
            self.endpoints.append(opts["rogue_listen"])
        self.proc = subprocess.Popen([sys.executable, str(PUBLISHER), json.dumps(opts)],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                                     cwd=ROOT)
        line = self.proc.stdout.readline().strip()
        assert line == "ready", f"publisher did not start: {line!r}"

    def go(self) -> None:
        self.proc.stdin.write("go\n")
        self.proc.stdin.flush()
        assert self.proc.stdout.readline().strip() == "streaming"

    def kill(self) -> int:
        kill_ns = time.time_ns()
        self.proc.send_signal(signal.SIGKILL)
        self.proc.wait(timeout=10)
        return kill_ns

    def close(self) -> None:
        if self.proc.poll() is None:
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        for f in (self.proc.stdin, self.proc.stdout):
            f.close()


def session(*endpoints, listen=()):
    import zenoh

    from meshdmp.protocol.zconfig import make_config

    return zenoh.open(make_config(mode="peer", connect=list(endpoints), listen=list(listen),
                                  multicast=False, extra={"transport/link/tx/lease": 1000}))
