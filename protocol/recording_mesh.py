"""The workpiece of a recording as file bytes: binary STL (a ``ModelPrimitive``'s data) and
the attachment (the mesh's original file when known, else a lossless OBJ)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["MEDIA_TYPES", "mesh_attachment", "obj_text", "stl_bytes"]

#: media type of an attached mesh file by suffix (others: application/octet-stream)
MEDIA_TYPES = {".stl": "model/stl", ".obj": "model/obj", ".ply": "application/ply",
               ".glb": "model/gltf-binary", ".off": "application/off"}


def stl_bytes(vertices: ArrayLike, faces: ArrayLike) -> bytes:
    """Binary STL of a triangle mesh (float32 coordinates)."""
    V = np.asarray(vertices, dtype=np.float64)
    F = np.asarray(faces, dtype=np.int64)
    tri = V[F]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    rec = np.zeros(len(F), dtype=[("n", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")])
    rec["n"], rec["v"] = n, tri
    header = b"meshdmp binary STL".ljust(80, b" ")
    return header + np.uint32(len(F)).tobytes() + rec.tobytes()


def obj_text(vertices: ArrayLike, faces: ArrayLike, name: str = "mesh") -> bytes:
    """Wavefront OBJ with full float precision (lossless)."""
    lines = [f"# meshdmp export of {name}", f"o {name}"]
    lines += [f"v {x!r} {y!r} {z!r}" for x, y, z in np.asarray(vertices, dtype=float).tolist()]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in np.asarray(faces, dtype=np.int64).tolist()]
    return ("\n".join(lines) + "\n").encode()


def mesh_attachment(vertices: ArrayLike, faces: ArrayLike, name: str,
                    source: str | os.PathLike[str] | None = None) -> tuple[str, str, bytes]:
    """``(name, media type, bytes)`` of the mesh's attachment: the file ``source`` verbatim
    when it is one, else the mesh as a lossless OBJ."""
    src = Path(source) if source is not None else None
    if src is not None and src.is_file():
        return (f"mesh/{src.name}", MEDIA_TYPES.get(src.suffix.lower(), "application/octet-stream"),
                src.read_bytes())
    return f"mesh/{name}.obj", "model/obj", obj_text(vertices, faces, name)
