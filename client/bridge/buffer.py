"""The jitter buffer: accepted set-points in time order, sampled by the play-out clock.

Between the bracketing set-points a sample is the linear interpolation of position and the
slerp of orientation (a stream slower than the loop is upsampled); a hole longer than
``max_gap`` is reported as a gap, no data as dry.
"""

from __future__ import annotations

import collections

import numpy as np

from meshdmp.rotations import quat_slerp

__all__ = ["SetpointBuffer"]


class SetpointBuffer:
    """Accepted set-points in time order; consumed as the play-out clock passes."""

    def __init__(self, max_gap: float):
        self.max_gap = max_gap
        self.t: collections.deque = collections.deque()
        self.p: collections.deque = collections.deque()
        self.q: collections.deque = collections.deque()
        self.last_t: float | None = None
        self.last_seq = -1
        self.size_max = 0

    def push(self, seq: int, t: float, p: np.ndarray, q: np.ndarray) -> None:
        if self.q and float(q @ self.q[-1]) < 0:
            q = -q  # sign continuity for slerp
        self.t.append(t)
        self.p.append(p)
        self.q.append(q)
        self.last_t, self.last_seq = t, seq
        self.size_max = max(self.size_max, len(self.t))

    def sample(self, s: float) -> tuple[str, np.ndarray | None, np.ndarray | None]:
        """``("ok", p, q)``, or ``("dry"|"gap", None, None)`` when ``s`` has no data."""
        t = self.t
        while len(t) >= 2 and t[1] <= s:
            t.popleft()
            self.p.popleft()
            self.q.popleft()
        if not t or s < t[0] - 1e-12:
            return ("dry", None, None) if not t else ("before", None, None)
        if len(t) == 1:
            if s - t[0] <= 1e-9:
                return "ok", self.p[0], self.q[0]
            return "dry", None, None
        t0, t1 = t[0], t[1]
        if t1 - t0 > self.max_gap + 1e-9:
            return "gap", None, None
        a = (s - t0) / (t1 - t0)
        return "ok", self.p[0] + a * (self.p[1] - self.p[0]), quat_slerp(self.q[0], self.q[1], a)
