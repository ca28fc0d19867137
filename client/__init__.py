"""meshdmp.client: talk to MeshDMP planning servers over zenoh.

``Client`` (requests with timeouts and errors that say whether the server is absent or
refusing, or the request was bad), ``StreamReceiver`` (one set-point stream, with gap
and lateness accounting); the robot-side bridge lives in ``meshdmp.client.bridge``.
Imported lazily, so ``import meshdmp.client`` stays cheap.
"""

from __future__ import annotations

__all__ = ["Client", "PlannedTrajectory", "StreamReceiver", "StreamReport"]


def __getattr__(name: str):
    if name in __all__:
        from . import client

        return getattr(client, name)
    raise AttributeError(f"module 'meshdmp.client' has no attribute {name!r}")
