"""meshdmp.client: the robot side of MeshDMP, talking to planning servers over zenoh.

``Client`` (requests with timeouts and errors that say whether the server is absent or
refusing, or the request was bad), ``StreamReceiver`` (one set-point stream, with gap
and lateness accounting); the robot-side bridge is the package ``meshdmp.client.bridge``,
the robot backends it drives ``meshdmp.client.robot``, the operator page
``meshdmp.client.gui``.
"""

from __future__ import annotations

from .client import Client, PlannedTrajectory, StreamReceiver, StreamReport

__all__ = ["Client", "PlannedTrajectory", "StreamReceiver", "StreamReport"]
