"""A planned trajectory as the client returns it, and how a plan reply becomes one.

A plan reply comes in one of two shapes (protocol/README.md, plan): JSON parts numbered
``part`` of ``parts``, each holding a slice of the samples (:func:`from_json_parts`), or one
JSON reply with the report followed by binary parts (:func:`from_binary_parts`,
:mod:`meshdmp.protocol.binary_parts`). Both give the same :class:`PlannedTrajectory`, bit
for bit.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from meshdmp.errors import ProtocolError, ServiceError
from meshdmp.protocol import binary_parts

__all__ = ["PLAN_REPORT_FIELDS", "PlannedTrajectory", "from_binary_parts", "from_json_parts"]

#: plan reply fields that describe the whole plan (PlannedTrajectory.report)
PLAN_REPORT_FIELDS = ("peaks", "limits", "tool_orientation", "time_scaling", "cell")


@dataclass
class PlannedTrajectory:
    """A trajectory returned by :meth:`Client.plan` (arrays of length n).

    Attributes
    ----------
    t : ndarray, shape (n,)  seconds
    positions, velocities, normals, centres : ndarray, shape (n, 3)  m, m/s, unit, m
    orientations : ndarray, shape (n, 4) or None  unit quaternions x, y, z, w
    hit_boundary : ndarray of bool, shape (n,)
    server, mesh, skill : str
    dt : float
    clearance : dict or None
        Tool clearance summary when the request gave a ``tool`` (protocol/README.md, plan).
    report : dict
        ``peaks``, ``limits``, ``tool_orientation`` and ``time_scaling`` of the reply
        (protocol/README.md, plan).
    """

    t: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    normals: np.ndarray
    orientations: np.ndarray | None
    hit_boundary: np.ndarray
    centres: np.ndarray | None
    server: str
    mesh: str
    skill: str
    dt: float
    clearance: dict[str, Any] | None = None
    report: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.t)


def _with_head(key: str, head: dict[str, Any], *, t: np.ndarray, positions: np.ndarray,
               velocities: np.ndarray, normals: np.ndarray, orientations: np.ndarray | None,
               hit_boundary: np.ndarray, centres: np.ndarray | None) -> PlannedTrajectory:
    """The trajectory of these arrays with the plan's fields from its (first) JSON reply,
    checked against the sample count that reply announces."""
    if len(t) != head["n"]:
        raise ServiceError(f"{key}: plan reply holds {len(t)} samples, expected {head['n']}")
    return PlannedTrajectory(
        t=t, positions=positions, velocities=velocities, normals=normals,
        orientations=orientations, hit_boundary=hit_boundary, centres=centres,
        server=head["server"], mesh=head["mesh"], skill=head["skill"], dt=float(head["dt"]),
        clearance=head.get("clearance"), report={k: head.get(k) for k in PLAN_REPORT_FIELDS})


def from_json_parts(key: str, replies: list[dict[str, Any]]) -> PlannedTrajectory:
    """A plan from its JSON parts (any order; every part once)."""
    parts = {r["part"]: r for r in replies}
    n_parts = replies[0]["parts"]
    if sorted(parts) != list(range(n_parts)) or len(replies) != n_parts:
        raise ServiceError(f"{key}: incomplete plan reply ({len(parts)} of {n_parts} parts, "
                           f"{len(replies)} replies); the server may have gone away — retry")
    ordered = [parts[i] for i in range(n_parts)]

    def cat(name: str, width: int | None) -> np.ndarray | None:
        if any(p.get(name) is None for p in ordered):
            return None
        a = np.concatenate([np.asarray(p[name], float).reshape(-1, *(() if width is None
                                                                    else (width,)))
                            for p in ordered])
        return a

    def need(name: str, width: int | None) -> np.ndarray:
        a = cat(name, width)
        if a is None:
            raise ProtocolError(f"a plan reply part without {name!r}")
        return a

    return _with_head(
        key, ordered[0], t=need("t", None), positions=need("positions", 3),
        velocities=need("velocities", 3), normals=need("normals", 3),
        orientations=cat("orientations", 4),
        hit_boundary=np.concatenate([np.asarray(p["hit_boundary"], bool) for p in ordered]),
        centres=cat("centres", 3))


def from_binary_parts(key: str, heads: list[dict[str, Any]],
                      blobs: list[bytes]) -> PlannedTrajectory:
    """A plan from its JSON reply and binary parts (protocol/README.md, plan)."""
    head = heads[0]
    if len(heads) != 1 or len(blobs) != head["parts"]:
        raise ServiceError(f"{key}: incomplete plan reply ({len(blobs)} of {head['parts']} "
                           f"binary parts, {len(heads)} JSON replies); the server may have "
                           "gone away — retry")
    try:
        a = binary_parts.assemble_plan([binary_parts.decode_plan_part(b) for b in blobs])
    except ProtocolError as exc:
        raise ServiceError(f"{key}: unreadable plan reply: {exc}") from None
    return _with_head(key, head, t=a.t, positions=a.positions, velocities=a.velocities,
                      normals=a.normals, orientations=a.orientations,
                      hit_boundary=a.hit_boundary, centres=a.centres)
