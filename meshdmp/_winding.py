"""Face winding: which faces to flip so that neighbours agree (and whether any choice does:
a Moebius strip has none), and the signed volume that says which way a closed mesh faces.

Used by the cleaning's steps ``orient`` and ``outward`` (:mod:`meshdmp._cleaning`).
"""

from __future__ import annotations

import numpy as np

from ._mesh_topology import Edges, half_edge_ends, label_components

__all__ = ["orientation_flips", "signed_volume"]


def orientation_flips(F: np.ndarray, E: Edges, labels: np.ndarray):
    """Which faces to flip so neighbours agree; None-safe for non-orientable parts.

    Builds the orientation double cover (face ``f`` kept = node ``f``, flipped =
    node ``f + m``; a consistently wound neighbour pair joins ``f-g`` and
    ``f+m - g+m``, an inconsistent one ``f - g+m`` and ``f+m - g``) and finds its
    connected components, i.e. a breadth-first search that propagates the
    orientation of a seed face.  The surface is orientable iff no face lies in
    the same component as its own flip.

    Returns ``(flip (m,) bool, bad (m,) bool)`` where ``bad`` marks faces of
    non-orientable components; ``flip`` is relative to the lowest face of each
    component.
    """
    m = len(F)
    Fr = F.ravel()
    s1, _ = half_edge_ends(F, E.h1)
    _, e2 = half_edge_ends(F, E.h2)
    f1, f2 = E.h1 // 3, E.h2 // 3
    same = Fr[s1] == Fr[e2]
    a = np.concatenate([f1, f1 + m])
    b = np.concatenate([np.where(same, f2, f2 + m), np.where(same, f2 + m, f2)])
    _, cover = label_components(2 * m, a, b)
    bad = cover[:m] == cover[m:]
    _, root = np.unique(labels, return_index=True)  # lowest face of each component
    flip = cover[:m] != cover[root[labels]]
    return flip, bad


def signed_volume(V: np.ndarray, F: np.ndarray) -> float:
    c = V.mean(axis=0)
    p0, p1, p2 = V[F[:, 0]] - c, V[F[:, 1]] - c, V[F[:, 2]] - c
    return float(np.einsum("ij,ij->i", p0, np.cross(p1, p2)).sum() / 6.0)
