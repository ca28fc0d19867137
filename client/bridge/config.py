"""Limits and timing of the bridge: :class:`BridgeConfig` (SI units).

The four set-point limits (``max_jump``, ``max_angle_jump``, ``max_speed``,
``max_angular_speed``) take their defaults from :class:`meshdmp.limits.MotionLimits`, which the
planning server checks plans against; the bridge publishes them in its state.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

from meshdmp.limits import MotionLimits

__all__ = ["BridgeConfig"]


@dataclass
class BridgeConfig:
    """Limits and timing of the bridge (SI units: m, rad, s).

    Attributes
    ----------
    rate_hz : float
        Control loop rate (1 kHz).
    prebuffer : float
        Jitter buffer before play-out starts (s): the play-out starts this long after the
        first set-point arrives, or the header's ``lead_ns`` when that is longer (a server
        sending further ahead buys the bridge a deeper buffer; without this the lead would
        only shift the stream and tolerate no more jitter).
    max_gap : float
        Longest hole in the set-point times bridged by interpolation (s).
    stall_timeout : float
        No chunk for this long while streaming is a fault (s).
    start_timeout : float
        Give up if no set-point arrives within this time (s).
    stop_time, max_decel : float
        Stop ramp: ``T_stop = max(stop_time, |v0| / max_decel)`` (s, m/s^2).
    hold_time : float
        Hold the final pose this long before the run ends (s).
    max_extrapolation : float
        Longest stop beyond the last buffered set-point (m): when the buffer is dry
        the ramp continues along the last velocity, leaving the planned path; if the
        rest of the ramp would go farther, it is shortened (deceleration raised to
        ``v^2 / (2 max_extrapolation)``).
    max_jump, max_angle_jump : float
        Largest step between consecutive accepted set-points (m, rad): a set-point is
        at most ``max_jump`` from the accepted path (its last point, or that point moved
        on by its velocity over the elapsed time) and turns at most
        ``max_angle_jump`` per ``seq`` step.
    seq_window : int
        Plausible ``seq``: at most this far beyond the last accepted one (records); a
        set-point farther ahead is rejected (``seq_window``) and moves nothing.
    max_speed, max_angular_speed : float
        Speed limits (m/s, rad/s), on the velocity field and on finite differences.
    surface_tolerance : float
        Largest distance of a set-point from the mesh, when the mesh is known (m).
    approach_speed, approach_angular_speed : float
        Peak speeds of the approach to the first set-point (m/s, rad/s).
    max_approach_distance : float
        Refuse a stream whose first set-point is farther from the robot (m).
    spin : float
        Busy-wait window before each tick (s).
    max_lateness : float
        A tick this late (s) is a fault (``overrun``): the loop was starved and a real
        driver would have faulted too.  Late ticks below it are run back to back
        (catch-up) so the commanded trajectory keeps its 1 ms steps.
    server_id : str or None
        Liveliness token to watch (``meshdmp/v1/servers/{id}``); None: the one the
        stream header names, or else any server token seen alive.
    record_every : int
        Record every n-th tick (1: all).
    switch_interval : float or None
        ``sys.setswitchinterval`` while running (the GIL hand-over period; Python's
        5 ms default would let another thread delay a tick by 5 ms).  None: leave it.
    realtime_priority : int
        If > 0, the 1 kHz loop asks for ``SCHED_FIFO`` at this priority (see
        :mod:`meshdmp.realtime`); refused, it runs at normal priority.  The report's
        ``realtime`` says which it got.
    state_rate_hz : float
        Rate of the bridge's state publication on ``meshdmp/v1/stream/{id}/bridge``
        (:class:`~meshdmp.protocol.setpoints.BridgeState`, from its own thread); 0: none.
    """

    rate_hz: float = 1000.0
    prebuffer: float = 0.02
    max_gap: float = 0.02
    stall_timeout: float = 0.25
    start_timeout: float = 10.0
    stop_time: float = 0.1
    max_decel: float = 2.0
    hold_time: float = 0.1
    max_extrapolation: float = 0.01
    max_jump: float = MotionLimits.max_jump  # the four set-point limits: meshdmp.limits
    max_angle_jump: float = MotionLimits.max_angle_jump
    seq_window: int = 100
    max_speed: float = MotionLimits.max_speed
    max_angular_speed: float = MotionLimits.max_angular_speed
    surface_tolerance: float = 0.002
    approach_speed: float = 0.05
    approach_angular_speed: float = 0.5
    max_approach_distance: float = 0.3
    spin: float = 0.0003
    max_lateness: float = 0.2
    server_id: str | None = None
    record_every: int = 1
    switch_interval: float | None = 0.0005
    realtime_priority: int = 0
    state_rate_hz: float = 25.0

    def __post_init__(self) -> None:
        for name in ("rate_hz", "stop_time", "max_decel", "max_jump", "max_angle_jump",
                     "max_speed", "max_angular_speed", "surface_tolerance", "approach_speed",
                     "approach_angular_speed"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"bridge config: {name} must be a positive number, got {v!r}")
        if not (isinstance(self.state_rate_hz, (int, float)) and 0 <= self.state_rate_hz <= 1000):
            raise ValueError(f"bridge config: state_rate_hz must be 0..1000, got "
                             f"{self.state_rate_hz!r}")
        if not (isinstance(self.seq_window, int) and self.seq_window >= 1):
            raise ValueError(f"bridge config: seq_window must be an int >= 1, got "
                             f"{self.seq_window!r}")
        if self.record_every < 1:
            raise ValueError(f"bridge config: record_every must be >= 1, got {self.record_every}")

    def to_dict(self) -> dict[str, Any]:
        """JSON-able dict."""
        return asdict(self)
