"""Reading triangle meshes from files.

:func:`read_mesh_arrays` reads the raw ``(vertices, faces)`` of an STL, OBJ,
PLY, OFF or GLB file with trimesh (no processing: trimesh's ``process=True``
merges vertices with its own tolerance and hides what the file held);
:func:`load_mesh` reads a file and builds a :class:`meshdmp.Mesh`, which cleans
and validates it (:func:`meshdmp._validate.clean_mesh`).

Every failure is a :class:`~meshdmp.errors.MeshFileError` (an
``InvalidMeshError``, so a ``ValueError``) naming the file and what to do: a
missing file, an unknown extension, a file the parser rejects, or a file with
no triangles (a point cloud, polylines, an empty scene).  OBJ materials are
skipped (``skip_materials=True``: no Pillow needed for textured OBJ files);
OBJ loaders split vertices at UV seams, which the welding in ``clean_mesh``
undoes.  A GLB scene is flattened into one mesh with its node transforms
applied.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path
from typing import Any
import numpy as np

from .errors import InvalidMeshError, MeshFileError
from .mesh import Mesh

__all__ = ["SUPPORTED_FORMATS", "load_mesh", "read_mesh_arrays"]

#: file extensions read (case-insensitive), and the trimesh file type of each
SUPPORTED_FORMATS = {"stl": "stl", "obj": "obj", "ply": "ply", "off": "off", "glb": "glb"}


_REEXPORT = "re-export it from the modelling tool"


def _check_text_encoding(p: Path, ext: str) -> None:
    """Refuse an OBJ, or an STL that is not well-formed binary, that is not UTF-8 text.

    Checked here, not left to trimesh: whether trimesh then guesses an encoding
    depends on which optional packages happen to be installed, and garbage would
    come out as "no triangles" instead of "not a valid file".
    """
    if ext not in ("obj", "stl"):
        return
    data = p.read_bytes()
    if ext == "stl" and len(data) >= 84:
        n_faces = int.from_bytes(data[80:84], "little")
        if len(data) == 84 + 50 * n_faces:
            return  # well-formed binary STL
    try:
        data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise MeshFileError(
            f"{p}: not a valid {ext.upper()} file (neither well-formed binary data nor UTF-8 "
            f"text: byte {exc.start} is 0x{data[exc.start]:02x}); {_REEXPORT}"
        ) from None


def read_mesh_arrays(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """Raw vertex and face arrays of a mesh file, without any cleaning.

    Parameters
    ----------
    path : str or path-like
        An ``.stl``, ``.obj``, ``.ply``, ``.off`` or ``.glb`` file
        (extension case-insensitive).

    Returns
    -------
    vertices : array of float64, shape (n, 3)
        As stored (an STL file has three per face; an OBJ file with texture
        coordinates has duplicates along UV seams).
    faces : array of int64, shape (m, 3)
        0-based vertex indices; polygons are triangulated by trimesh.

    Raises
    ------
    MeshFileError
        Missing file, unsupported extension, unreadable content, or no triangles.
    """
    p = Path(path)
    ext = p.suffix.lower().lstrip(".")
    if ext not in SUPPORTED_FORMATS:
        raise MeshFileError(
            f"{p}: unsupported mesh format {p.suffix or '(no extension)'!r}; use one of "
            f"{', '.join('.' + e for e in SUPPORTED_FORMATS)} (convert others with MeshLab "
            "or trimesh)"
        )
    if not p.exists():
        raise MeshFileError(f"{p}: no such file; check the path (relative to {Path.cwd()})")
    if not p.is_file():
        raise MeshFileError(f"{p}: not a regular file; give the path of a mesh file")
    _check_text_encoding(p, ext)
    import trimesh  # heavy import, only when a file is read

    options: dict[str, Any] = {"skip_materials": True} if ext == "obj" else {}
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # parser chatter is not the caller's problem
            loaded = trimesh.load(
                str(p), file_type=SUPPORTED_FORMATS[ext], force="mesh", process=False, **options
            )
    except ModuleNotFoundError as exc:
        # trimesh asks charset_normalizer (when absent) to guess a text file's encoding
        raise MeshFileError(f"{p}: not a valid {ext.upper()} file ({exc}); {_REEXPORT}") from None
    except Exception as exc:  # noqa: BLE001 - any parser failure is a bad file here
        raise MeshFileError(
            f"{p}: could not read it as {ext.upper()} ({type(exc).__name__}: {exc}); the file is "
            "damaged or not what its extension says; re-export it"
        ) from None
    vertices = np.asarray(getattr(loaded, "vertices", np.empty((0, 3))), dtype=np.float64)
    faces = np.asarray(getattr(loaded, "faces", np.empty((0, 3))))
    if faces.size == 0:
        raise MeshFileError(
            f"{p}: the file holds no triangles (a point cloud, polylines or an empty scene?); "
            "MeshDMP needs a triangle mesh (reconstruct a surface first, e.g. Poisson "
            "reconstruction in MeshLab or Open3D)"
        )
    return vertices.reshape(-1, 3), faces.reshape(-1, 3).astype(np.int64)


def load_mesh(path: str | os.PathLike, *, repair: bool = False, **kwargs) -> "Mesh":
    """Read a mesh file and build a validated :class:`meshdmp.Mesh`.

    Parameters
    ----------
    path : str or path-like
        An ``.stl``, ``.obj``, ``.ply``, ``.off`` or ``.glb`` file.
    repair : bool
        Apply the documented repairs (slivers, non-manifold edges, pinched
        vertices, largest component, small holes filled); see :mod:`meshdmp._validate`.
    **kwargs
        Passed to :class:`meshdmp.Mesh` (e.g. ``max_faces``, or ``hole_perimeter``:
        holes with a shorter perimeter are filled by ``repair=True``, in mesh units).

    Returns
    -------
    Mesh
        Named after the file's stem.

    Raises
    ------
    MeshFileError
        The file cannot be read (see :func:`read_mesh_arrays`).
    InvalidMeshError
        A subclass saying what is wrong with the mesh itself; the message names
        the file.
    """
    vertices, faces = read_mesh_arrays(path)
    kwargs.setdefault("name", Path(path).stem)
    try:
        return Mesh(vertices, faces, repair=repair, **kwargs)
    except MeshFileError:
        raise
    except InvalidMeshError as exc:
        message = str(exc)
        if str(path) in message:
            raise
        message = message.removeprefix("<arrays>: ").removeprefix(f"{kwargs['name']}: ")
        raise type(exc)(f"{path}: {message}") from None
