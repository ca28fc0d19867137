"""The operator page's copy of a served mesh (:func:`load_part`): the server's geometry reply,
a local file (``--mesh-file NAME=PATH``) or the mesh's ``source``, each checked against what
the server says it serves (content hash, vertex and face counts)."""

from __future__ import annotations

import os
from collections.abc import Mapping
from typing import Any

from meshdmp import Mesh, load_mesh, surfaces
from meshdmp.errors import MeshDMPError
from meshdmp.protocol import binary_parts

__all__ = ["load_part"]


def load_part(info: Mapping[str, Any], mesh_files: Mapping[str, str] | None = None,
              client: Any = None, units: str = "m") -> Any:
    """The page's copy of a served mesh (see the module docstring): the server's geometry
    through ``client`` (a :class:`~meshdmp.client.client.Client`), else a local file
    (``mesh_files``, read in ``units``: ``--units mm`` as the server's) or the mesh's
    ``source`` (read in the unit the server reports, ``file_units``).

    Raises
    ------
    MeshDMPError
        When the geometry cannot be had, or the copy differs from the server's (the message
        names both content hashes).
    """
    name, source = info["name"], str(info.get("source", ""))
    path = (mesh_files or {}).get(name)
    served = info.get("hash")
    if path is None and client is not None and served:
        g = client.geometry(name)
        if g["hash"] != served:
            raise MeshDMPError(f"the server's mesh {name!r} changed while the page fetched it "
                               f"(listed {served}, fetched {g['hash']}): refresh the lists")
        return Mesh(g["vertices"], g["faces"], validate=False, name=name,
                    offset_tolerance=info.get("offset_tolerance"))
    if path is None and source.startswith("builtin:"):
        mesh = surfaces.builtin(source[len("builtin:"):])
    else:
        if path is None:
            units = str(info.get("file_units", "m"))
        path = path or source
        if not os.path.exists(path):
            raise MeshDMPError(f"mesh {name!r} comes from {source!r}, which this page cannot "
                               f"read; start the page with --mesh-file {name}=PATH")
        mesh = load_mesh(path, units=units)
        if len(mesh.vertices) != info["n_vertices"]:
            mesh = load_mesh(path, repair=True, units=units)  # the server may serve it repaired
    if (len(mesh.vertices), len(mesh.faces)) != (info["n_vertices"], info["n_faces"]):
        raise MeshDMPError(
            f"the page's copy of {name!r} ({len(mesh.vertices)} vertices, {len(mesh.faces)} "
            f"faces) is not the server's ({info['n_vertices']} vertices, {info['n_faces']} "
            "faces); give the page the server's file with --mesh-file NAME=PATH")
    if served and binary_parts.mesh_hash(mesh.vertices, mesh.faces) != served:
        raise MeshDMPError(
            f"the page's copy of {name!r} ({path or source}) hashes to "
            f"{binary_parts.mesh_hash(mesh.vertices, mesh.faces)}, the server's mesh to {served}: it is "
            "not the part the server plans on; drop --mesh-file to draw the server's geometry")
    return mesh
