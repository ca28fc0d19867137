"""The robot-side bridge: a set-point stream played out at 1 kHz to a robot backend, safely.

Data flow and threads::

    zenoh callbacks ──(raw bytes)──▶ ingest thread ──(accepted set-points)──▶ 1 kHz loop ──▶ backend
      setpoints, control,            decode, order,                           play-out clock,     .command(t, pose)
      liveliness                     validate, count                          watchdog, stop ramp
                                                                                    │
                                                                                    └──▶ Recorder queue (MCAP)

Nothing blocking runs in the loop: callbacks only append to deques, the ingest
thread does the decoding and the checks (including ``mesh.project``), the
recorder's writer thread does the file I/O.

Modules, by concern (the robot-safety code in pieces):

* :mod:`.config`: :class:`BridgeConfig`, limits and timing;
* :mod:`.checks`: :class:`SetpointValidator`, what may reach the robot (rejection reasons);
* :mod:`.ingest`: :class:`Ingest`, decoding, sequence handling, control messages, liveliness;
* :mod:`.buffer`: the jitter buffer the play-out clock samples;
* :mod:`.playout`: :class:`Playout`, the state machine of the 1 kHz loop (approach, play,
  watchdog);
* :mod:`.stop`: the stop ramp and the commanded-pose bookkeeping (base of :class:`Playout`);
* :mod:`.report`: :class:`BridgeReport`;
* :mod:`.session`: :class:`Bridge` (threads, zenoh subscriptions, state publication) and
  :func:`run_bridge`.
"""

from __future__ import annotations

from .checks import REJECT_REASONS, SetpointValidator
from .config import BridgeConfig
from .ingest import Ingest
from .playout import Playout
from .report import BridgeReport
from .session import Bridge, run_bridge

__all__ = [
    "REJECT_REASONS",
    "Bridge",
    "BridgeConfig",
    "BridgeReport",
    "Ingest",
    "Playout",
    "SetpointValidator",
    "run_bridge",
]
