"""The robot-side bridge (split by concern in the next commit)."""

from .playout import Bridge, BridgeConfig, BridgeReport, Ingest, Playout, SetpointValidator, run_bridge

__all__ = [
    "Bridge",
    "BridgeConfig",
    "BridgeReport",
    "Ingest",
    "Playout",
    "SetpointValidator",
    "run_bridge",
]
