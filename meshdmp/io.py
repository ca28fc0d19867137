"""Reading triangle meshes from files.

:func:`read_mesh_arrays` reads the raw ``(vertices, faces)`` of an STL, OBJ,
PLY, OFF or GLB file with trimesh (no processing: trimesh's ``process=True``
merges vertices with its own tolerance and hides what the file held);
:func:`load_mesh` reads a file and builds a :class:`meshdmp.Mesh`, which cleans
and validates it (:func:`meshdmp._cleaning.clean_mesh`).

Every failure is a :class:`~meshdmp.errors.MeshFileError` (an
``InvalidMeshError``, so a ``ValueError``) naming the file and what to do: a
missing file, an unknown extension, a file the parser rejects, or a file with
no triangles (a point cloud, polylines, an empty scene).  OBJ materials are
skipped (``skip_materials=True``: no Pillow needed for textured OBJ files);
OBJ loaders split vertices at UV seams, which the welding in ``clean_mesh``
undoes.  A GLB scene is flattened into one mesh with its node transforms
applied.

Units: everything inside meshdmp is SI (metres).  A file written in another unit is
read with ``units=`` (:data:`UNITS`: ``"m"``, ``"cm"``, ``"mm"``, ``"in"``) and its
vertices are scaled to metres before the mesh is built::

    mesh = load_mesh("hood.stl", units="mm")          # a CAD export in millimetres
    unit_scale("mm")                                  # 0.001 (UnitsError on "mmm")
    extent_warning(mesh_extent(mesh.vertices), "m")   # None, or the warning text
    # "... 1432 m across ... likely in millimetres: pass units='mm' (--units mm)"

:func:`mesh_extent` is the largest side of the axis-aligned bounding box (m);
:func:`extent_warning` says when that is implausible for a workpiece (more than
:data:`MAX_PLAUSIBLE_EXTENT` = 5 m or less than :data:`MIN_PLAUSIBLE_EXTENT` = 5 mm)
and names the unit that would make it plausible.  The server, the bridge and the GUI
take ``--units`` beside ``--mesh`` and call these.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path
from typing import Any
import numpy as np

from .errors import InvalidMeshError, MeshFileError, UnitsError
from .mesh import Mesh

__all__ = [
    "read_toml",
    "MAX_PLAUSIBLE_EXTENT",
    "MIN_PLAUSIBLE_EXTENT",
    "SUPPORTED_FORMATS",
    "UNITS",
    "extent_warning",
    "load_mesh",
    "mesh_extent",
    "read_mesh_arrays",
    "unit_scale",
]

#: file extensions read (case-insensitive), and the trimesh file type of each
SUPPORTED_FORMATS = {"stl": "stl", "obj": "obj", "ply": "ply", "off": "off", "glb": "glb"}


_REEXPORT = "re-export it from the modelling tool"

#: length units of mesh files: metres per unit
UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001, "in": 0.0254}
_UNIT_NAMES = {"m": "metres", "cm": "centimetres", "mm": "millimetres", "in": "inches"}
#: a workpiece larger than this (m, largest bounding-box side) is probably in a smaller unit
MAX_PLAUSIBLE_EXTENT = 5.0
#: a workpiece smaller than this (m) is probably in a larger unit
MIN_PLAUSIBLE_EXTENT = 0.005


def unit_scale(units: str) -> float:
    """Metres per ``units`` (one of :data:`UNITS`).

    Raises
    ------
    UnitsError
        An unknown unit (the message lists the known ones).
    """
    try:
        return UNITS[units]
    except (KeyError, TypeError):
        raise UnitsError(f"unknown length unit {units!r}; use one of "
                         f"{', '.join(UNITS)} (m, cm, mm, inches)") from None


def mesh_extent(vertices) -> float:
    """Largest side of the axis-aligned bounding box of ``vertices`` (n, 3)."""
    V = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    return float((V.max(axis=0) - V.min(axis=0)).max()) if len(V) else 0.0


def extent_warning(extent: float, units: str = "m", what: str = "the mesh") -> str | None:
    """A warning when an extent (m, after conversion from ``units``) is implausible for a
    workpiece, naming the unit that would make it plausible; None when it is plausible.

    Parameters
    ----------
    extent : float
        Largest bounding-box side in metres (:func:`mesh_extent` of the converted vertices).
    units : str
        The unit the file was read in (what the user gave, default metres).
    what : str
        Names the mesh in the message (e.g. its file).
    """
    scale = unit_scale(units)
    if MIN_PLAUSIBLE_EXTENT <= extent <= MAX_PLAUSIBLE_EXTENT or not np.isfinite(extent):
        return None
    raw = extent / scale  # the extent in the file's own numbers
    fits = [u for u, s in UNITS.items()
            if u != units and MIN_PLAUSIBLE_EXTENT <= raw * s <= MAX_PLAUSIBLE_EXTENT]
    # prefer the unit that puts it nearest a typical workpiece (0.5 m)
    fits.sort(key=lambda u: abs(np.log(raw * UNITS[u] / 0.5)))
    side = "larger" if extent > MAX_PLAUSIBLE_EXTENT else "smaller"
    text = (f"{what} is {extent:.4g} m across read in {_UNIT_NAMES[units]} ({raw:.4g} {units}), "
            f"{side} than a plausible workpiece ({MIN_PLAUSIBLE_EXTENT * 1e3:g} mm to "
            f"{MAX_PLAUSIBLE_EXTENT:g} m)")
    if fits:
        u = fits[0]
        return (f"{text}: the file is likely in {_UNIT_NAMES[u]}; pass units={u!r} "
                f"(--units {u}), which makes it {raw * UNITS[u]:.4g} m")
    return f"{text}: check the file's unit (--units {'|'.join(UNITS)})"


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


def load_mesh(path: str | os.PathLike, *, repair: bool = False, units: str = "m",
              **kwargs) -> "Mesh":
    """Read a mesh file and build a validated :class:`meshdmp.Mesh`.

    Parameters
    ----------
    path : str or path-like
        An ``.stl``, ``.obj``, ``.ply``, ``.off`` or ``.glb`` file.
    repair : bool
        Apply the documented repairs (slivers, non-manifold edges, pinched
        vertices, largest component, small holes filled); see :mod:`meshdmp._cleaning`.
    units : str
        The file's length unit (:data:`UNITS`); the vertices are scaled to metres before
        the mesh is built, so every length in ``kwargs`` is in metres.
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
    UnitsError
        An unknown ``units``.
    """
    scale = unit_scale(units)
    vertices, faces = read_mesh_arrays(path)
    if scale != 1.0:
        vertices = vertices * scale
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


def read_toml(path: str | os.PathLike[str], what: str, error: type[Exception]) -> dict[str, Any]:
    """A TOML file's tables, or ``error`` naming ``what`` and the file: unreadable, not TOML.

    One reader for the configuration files (the server's config, a robot's cell file).
    """
    import tomllib

    p = Path(path)
    try:
        return tomllib.loads(p.read_text(encoding="utf-8"))
    except OSError as exc:
        raise error(f"cannot read {what} {p}: {exc.strerror or exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{what} {p} is not valid TOML: {exc}") from None
