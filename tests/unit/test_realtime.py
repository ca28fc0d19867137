"""meshdmp.realtime: SCHED_FIFO asked for, granted or refused as the process's privileges
and limits say, and said so.  A child process gets a container's defaults: ``RLIMIT_RTPRIO``
0 (compose.rt.yaml's ``ulimits: rtprio`` raises it) and no ``CAP_SYS_NICE``."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from meshdmp.realtime import probe, sched_fifo

pytestmark = pytest.mark.skipif(not hasattr(os, "sched_setscheduler"), reason="Linux only")

CHILD = ("import os; from meshdmp.realtime import sched_fifo; g, d = sched_fifo(10); "
         "print(g, os.sched_getscheduler(0) == os.SCHED_FIFO, d, sep='|')")


def _child(drop_cap_sys_nice: bool) -> tuple[bool, bool, str]:
    """Run CHILD with RLIMIT_RTPRIO 0 (a container's default) and, if asked and root, without
    CAP_SYS_NICE (as a container's non-root user: util-linux setpriv)."""
    import resource

    def no_rtprio() -> None:  # lowering a limit needs no privilege
        resource.setrlimit(resource.RLIMIT_RTPRIO, (0, 0))

    argv = [sys.executable, "-c", CHILD]
    if drop_cap_sys_nice and os.geteuid() == 0:
        argv = ["setpriv", "--bounding-set", "-sys_nice", "--inh-caps", "-sys_nice", *argv]
    out = subprocess.run(argv, preexec_fn=no_rtprio, capture_output=True, text=True,
                         timeout=60, check=True)
    granted, fifo, text = out.stdout.strip().split("|")
    return granted == "True", fifo == "True", text


def test_refused_without_the_limit_says_why():
    granted, fifo, text = _child(drop_cap_sys_nice=True)
    assert (granted, fifo) == (False, False)
    assert text.startswith("normal priority (SCHED_FIFO refused: ")
    assert "RLIMIT_RTPRIO is 0 and no CAP_SYS_NICE" in text


def test_granted_with_cap_sys_nice():
    """Root has CAP_SYS_NICE: granted whatever the limit (a non-root user: refused)."""
    granted, fifo, text = _child(drop_cap_sys_nice=False)
    if os.geteuid() == 0:
        assert (granted, fifo, text) == (True, True, "SCHED_FIFO priority 10")
    else:
        assert (granted, fifo) == (False, False) and "RLIMIT_RTPRIO is 0" in text


def test_not_asked_and_probe_leaves_the_caller_alone():
    assert sched_fifo(0) == (False, "normal priority (real-time priority not asked for)")
    before = os.sched_getscheduler(0)
    granted, text = probe(10)
    assert os.sched_getscheduler(0) == before  # the probe's thread took it, not this one
    assert text == "SCHED_FIFO priority 10" if granted else text.startswith("normal priority")
