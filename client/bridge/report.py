"""What a bridge run did: :class:`BridgeReport`."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

__all__ = ["BridgeReport"]


@dataclass
class BridgeReport:
    """What a bridge run did.

    ``outcome``: ``completed`` (played to the end), ``rejected`` (every set-point
    rejected: the robot did not move), ``source_lost``, ``stall``,
    ``underrun``, ``overrun`` (the loop itself was starved), ``robot_fault`` (the backend
    stopped itself, e.g. at a joint limit), ``server_stopped``, ``server_error``, ``interrupted`` (operator
    stop), ``refused`` (first set-point too far from the robot), ``no_stream``.
    Times are bridge-clock seconds since the loop started; ``dry_at`` is when the
    buffered data would have run out at nominal rate, ``fault_at`` when the
    watchdog acted (``detect_delay = fault_at - dry_at``: negative when the
    watchdog acted before the buffer ran dry, e.g. on liveliness).
    ``extrapolated``: ticks of the stop ramp commanded past the last buffered
    set-point; ``gap_ranges``, ``control_refused``, ``refusals``: see :class:`~meshdmp.client.bridge.ingest.Ingest`.
    ``realtime``: the 1 kHz loop's scheduling, e.g. ``"SCHED_FIFO priority 10"``.
    ``held_ticks``, ``holds``, ``longest_hold`` (s), ``longest_hold_at``: the dwell mid-stream,
    ticks whose deadline passed while the robot still had the previous commanded pose (the
    1 kHz loop ran late: starved of CPU, or the GIL held by another thread), in how many holds,
    the longest and the bridge time of the pose held (see
    :meth:`~meshdmp.client.bridge.playout.Playout._count_hold`).
    """

    stream_id: str
    outcome: str = "no_stream"
    message: str = ""
    ticks: int = 0
    commanded: int = 0
    late_ticks: int = 0
    max_lateness: float = 0.0
    held_ticks: int = 0
    holds: int = 0
    longest_hold: float = 0.0
    longest_hold_at: float | None = None
    p99_lateness: float = 0.0
    chunks: int = 0
    bad_chunks: int = 0
    received: int = 0
    accepted: int = 0
    played: int = 0
    rejected: dict[str, int] = field(default_factory=dict)
    duplicates: int = 0
    gaps: int = 0
    missing: int = 0
    gap_ranges: list[tuple[int, int]] = field(default_factory=list)
    control_refused: int = 0
    refusals: list[str] = field(default_factory=list)
    realtime: str = ""
    first_setpoint_at: float | None = None
    play_started_at: float | None = None
    fault_at: float | None = None
    dry_at: float | None = None
    detect_delay: float | None = None
    stop_started_at: float | None = None
    stopped_at: float | None = None
    stop_duration: float | None = None
    stop_distance: float = 0.0
    extrapolated: int = 0
    max_step: float = 0.0
    max_angle_step: float = 0.0
    max_buffer: int = 0
    tracking: dict[str, Any] | None = None
    events: list[tuple[float, str, str]] = field(default_factory=list)

    @property
    def rejected_total(self) -> int:
        """Set-points rejected for any reason."""
        return sum(self.rejected.values())

    def dwell(self) -> str:
        """The dwell in words: how many ticks were held mid-stream, the longest hold and when
        (seconds into the play-out)."""
        if not self.held_ticks:
            return "no tick held mid-stream (no dwell)"
        at = "" if self.longest_hold_at is None else \
            f" at {self.longest_hold_at - (self.play_started_at or 0.0):.3f} s into the play-out"
        return (f"{self.held_ticks} ticks held mid-stream (the commanded pose still while the "
                f"loop ran late) in {self.holds} hold(s), longest {self.longest_hold * 1e3:.1f} ms"
                + at)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able dict."""
        d = asdict(self)
        d["rejected_total"] = self.rejected_total
        return d
