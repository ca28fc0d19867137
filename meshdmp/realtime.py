"""Real-time priority (``SCHED_FIFO``) for a pacing thread: the server's streamer and the
bridge's 1 kHz loop ask for it, run at normal priority when refused, and say which they got.
And :func:`freeze_start_up_heap`, which keeps the garbage collector's full collections short.

A non-root process gets ``SCHED_FIFO`` only up to its ``RLIMIT_RTPRIO`` (Docker: ``ulimits:
rtprio``, docker/compose.rt.yaml) or with ``CAP_SYS_NICE``; under cgroup v1 the cgroup's
real-time budget (``cpu.rt_runtime_us``) must also be > 0.
"""

from __future__ import annotations

import gc
import os
import threading


def sched_fifo(priority: int) -> tuple[bool, str]:
    """Ask for ``SCHED_FIFO`` at ``priority`` for the calling thread (Linux).

    Parameters
    ----------
    priority : int
        1..99 (capped at the system's maximum); <= 0 asks for nothing.

    Returns
    -------
    granted : bool
        True if the thread now runs at ``SCHED_FIFO``.
    description : str
        One line for a log: ``"SCHED_FIFO priority 10"`` or ``"normal priority (SCHED_FIFO
        refused: ...)"`` with the reason.
    """
    if priority <= 0:
        return False, "normal priority (real-time priority not asked for)"
    if not hasattr(os, "sched_setscheduler"):
        return False, "normal priority (SCHED_FIFO does not exist on this system)"
    try:
        prio = min(int(priority), os.sched_get_priority_max(os.SCHED_FIFO))
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(prio))
        return True, f"SCHED_FIFO priority {prio}"
    except (OSError, ValueError) as exc:
        return False, f"normal priority (SCHED_FIFO refused: {_why(exc, priority)})"


def probe(priority: int) -> tuple[bool, str]:
    """:func:`sched_fifo` in a short-lived thread: what a pacing thread of this process gets.

    Parameters
    ----------
    priority : int
        As for :func:`sched_fifo`.

    Returns
    -------
    granted, description : bool, str
        As for :func:`sched_fifo`; the calling thread keeps its own policy.
    """
    out: list[tuple[bool, str]] = []
    th = threading.Thread(target=lambda: out.append(sched_fifo(priority)), name="rt-probe")
    th.start()
    th.join()
    return out[0]


def _why(exc: Exception, priority: int) -> str:
    try:
        import resource  # POSIX only: elsewhere the plain message

        soft = resource.getrlimit(resource.RLIMIT_RTPRIO)[0]
    except (ImportError, AttributeError, OSError):
        return str(exc)
    if soft != resource.RLIM_INFINITY and soft < priority:
        return f"{exc}; RLIMIT_RTPRIO is {soft} and no CAP_SYS_NICE"
    return f"{exc}; RLIMIT_RTPRIO allows it, so the cgroup's real-time budget is 0"


def freeze_start_up_heap() -> None:
    """Move every object alive now out of the garbage collector's reach (``gc.collect()``, then
    ``gc.freeze()``), for a process whose start-up state (meshes and their derived arrays,
    numba's dispatchers, the modules) lives as long as it does: a full collection later scans
    only what was allocated since. Without it a full collection of the start-up heap holds the
    interpreter for ~50 ms wherever it falls (a server worker's first fit after its warm-up; the
    bridge's 1 kHz loop, 46 ms measured in the iiwa14 demo). Called by the server's workers after
    their warm-up and by :meth:`meshdmp.client.bridge.Bridge.start` before its threads start."""
    gc.collect()
    gc.freeze()
