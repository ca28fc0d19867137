"""The input of the cleaning checked (step 1 of :func:`~meshdmp._cleaning.clean_mesh`): the
arrays' shapes and dtypes, face indices in range element by element, finite coordinates; each
refusal a :class:`~meshdmp.errors.DegenerateMeshError` that says what was wrong and what to do.
"""

from __future__ import annotations

import numpy as np

from .errors import DegenerateMeshError
from ._mesh_report import N_LISTED, counted, listed

__all__ = ["MAX_COORDINATE", "as_arrays", "check_finite"]

#: coordinates beyond this magnitude are refused (their products would overflow)
MAX_COORDINATE = 1e100


def as_arrays(vertices, faces, source: str) -> tuple[np.ndarray, np.ndarray]:
    """Validated float64 (n, 3) vertices and int64 (m, 3) faces with indices in range."""
    try:
        V = np.array(vertices, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise DegenerateMeshError(
            f"{source}: vertices are not an array of numbers ({exc}); pass an (n, 3) float array"
        ) from None
    if V.ndim != 2 or V.shape[1] != 3:
        raise DegenerateMeshError(
            f"{source}: vertices must have shape (n, 3), got {V.shape}; pass one xyz row per vertex"
        )
    try:
        F = np.asarray(faces)
    except (TypeError, ValueError) as exc:  # ragged lists
        raise DegenerateMeshError(
            f"{source}: faces are not an (m, 3) array ({exc}); triangulate polygons first"
        ) from None
    if F.size == 0:
        F = F.reshape(0, 3)
    if F.ndim != 2 or F.shape[1] != 3:
        raise DegenerateMeshError(
            f"{source}: faces must have shape (m, 3) (triangles), got {F.shape}; "
            "triangulate polygons first"
        )
    if F.dtype.kind == "f":
        with np.errstate(invalid="ignore"):
            bad = ~np.isfinite(F).all(axis=1) | (F != np.round(F)).any(axis=1)
        if bad.any():
            rows = np.flatnonzero(bad)
            raise DegenerateMeshError(
                f"{source}: {len(rows)} face(s) have non-integer vertex indices, first faces "
                f"{listed(rows)}; faces must hold integer vertex indices"
            )
    elif F.dtype.kind not in "iu":
        raise DegenerateMeshError(
            f"{source}: faces must hold integer vertex indices, got dtype {F.dtype}"
        )
    n = len(V)
    out = (F < 0) | (F >= n)
    if out.any():
        rows = np.flatnonzero(out.any(axis=1))
        values = F[out][:N_LISTED].tolist()
        raise DegenerateMeshError(
            f"{source}: {len(rows)} face(s) refer to vertices outside 0..{n - 1}, first faces "
            f"{listed(rows)} (indices {values}); the face array does not belong to this "
            "vertex array, or it is 1-based (subtract 1)"
        )
    return V, F.astype(np.int64)


def check_finite(V: np.ndarray, vsrc: np.ndarray, source: str) -> None:
    with np.errstate(invalid="ignore"):
        bad = ~(np.abs(V) <= MAX_COORDINATE).all(axis=1)
    if bad.any():
        rows = vsrc[bad]
        raise DegenerateMeshError(
            f"{source}: non-finite or huge (> {MAX_COORDINATE:g}) coordinates at "
            f"{counted(len(rows), 'vertex', 'vertices')} used by faces, first vertices "
            f"{listed(rows)}; fix or remove them (and their faces) before loading"
        )
