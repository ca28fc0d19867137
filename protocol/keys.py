"""Key expressions of the MeshDMP service, all under :data:`PREFIX`.

See ``protocol/README.md`` for what each key carries. Requests that need a mesh
carry the mesh name in the key (``meshdmp/v1/plan/{mesh}``), so zenoh itself
routes a query to a server that serves that mesh. Names placed in a key are
restricted (stream and server ids to ``[A-Za-z0-9_-]{1,64}``, mesh names also
allow ``.``) so they can never contain zenoh's special characters
(``/ * $ ? # @``).

Everything that changes the server other than fitting a skill lives under
``meshdmp/v1/admin/`` so an access-control rule can keep it to the admin.
"""

from __future__ import annotations

import re

from meshdmp.errors import ProtocolError

#: versioned root of every key
PREFIX = "meshdmp/v1"
ADMIN = f"{PREFIX}/admin"

# -- request/reply (queries; JSON) --------------------------------------------------------------
SKILLS_LIST = f"{PREFIX}/skills/list"            # list stored skills
SKILLS_GET = f"{PREFIX}/skills/get"              # one skill with its parameters
SKILLS_DELETE = f"{ADMIN}/skills/delete"          # delete a skill
#: the stop queryable of every stream on a server
STREAM_STOP_ALL = f"{PREFIX}/stream/*/stop"

STATUS_ALL = f"{PREFIX}/status/*"


def status_key(server_id: str) -> str:
    """Server status (streams, workers, pending requests): ``meshdmp/v1/status/{server_id}``."""
    return f"{PREFIX}/status/{check_id(server_id, what='server id')}"


# -- liveliness ---------------------------------------------------------------------------------
SERVERS = f"{PREFIX}/servers"                    # liveliness tokens: {SERVERS}/{server_id}
SERVERS_ALL = f"{SERVERS}/*"

#: a stream, server or skill id (also a msgspec ``Meta(pattern=...)``: anchored, no newline)
ID_PATTERN = r"^[A-Za-z0-9_-]{1,64}\Z"
_ID = re.compile(ID_PATTERN)
_MESH = re.compile(r"[A-Za-z0-9_.-]{1,64}")


def check_id(value: object, *, what: str) -> str:
    """Return ``value`` if it is a valid stream/server/skill id, else raise ProtocolError."""
    if not isinstance(value, str) or not _ID.match(value):
        raise ProtocolError(f"{what} {value!r} is not valid: use 1 to 64 characters from "
                            "A-Z a-z 0-9 _ -")
    return value


def check_mesh_name(value: object) -> str:
    """Return ``value`` if it is a valid mesh name for a key, else raise ProtocolError."""
    if not isinstance(value, str) or not _MESH.fullmatch(value) or value in (".", ".."):
        raise ProtocolError(f"mesh name {value!r} is not valid: use 1 to 64 characters from "
                            "A-Z a-z 0-9 _ - . (rename the mesh in the server configuration)")
    return value


def _mesh_key(kind: str, mesh: str) -> str:
    return f"{PREFIX}/{kind}/{mesh if mesh == '*' else check_mesh_name(mesh)}"


def meshes_key(mesh: str = "*") -> str:
    """Mesh info: ``meshdmp/v1/meshes/{mesh}`` (``*`` lists every mesh of every server)."""
    return _mesh_key("meshes", mesh)


def geometry_key(mesh: str) -> str:
    """A served mesh's geometry (binary vertices and faces): ``meshdmp/v1/geometry/{mesh}``."""
    return _mesh_key("geometry", mesh)


def fit_key(mesh: str) -> str:
    """Fit a skill on a mesh: ``meshdmp/v1/fit/{mesh}``."""
    return _mesh_key("fit", mesh)


def plan_key(mesh: str) -> str:
    """Plan a trajectory on a mesh: ``meshdmp/v1/plan/{mesh}``."""
    return _mesh_key("plan", mesh)


def stream_start_key(mesh: str) -> str:
    """Start a set-point stream on a mesh: ``meshdmp/v1/streams/start/{mesh}``."""
    return _mesh_key("streams/start", mesh)


def warmup_key(mesh: str) -> str:
    """Admin: warm the geodesic cache of a mesh: ``meshdmp/v1/admin/warmup/{mesh}``."""
    return f"{ADMIN}/warmup/{mesh if mesh == '*' else check_mesh_name(mesh)}"


def server_token(server_id: str) -> str:
    """Liveliness token announcing one server: ``meshdmp/v1/servers/{server_id}``."""
    return f"{SERVERS}/{check_id(server_id, what='server id')}"


def setpoints_key(stream_id: str) -> str:
    """Binary set-point chunks of one stream: ``meshdmp/v1/stream/{stream_id}/setpoints``."""
    return f"{PREFIX}/stream/{check_id(stream_id, what='stream id')}/setpoints"


def control_key(stream_id: str) -> str:
    """JSON header/end messages of one stream: ``meshdmp/v1/stream/{stream_id}/control``."""
    return f"{PREFIX}/stream/{check_id(stream_id, what='stream id')}/control"


#: every bridge's state (``meshdmp/v1/stream/*/bridge``)
BRIDGE_STATE_ALL = f"{PREFIX}/stream/*/bridge"


def bridge_state_key(stream_id: str) -> str:
    """JSON state of the robot-side bridge following a stream (published by the bridge):
    ``meshdmp/v1/stream/{stream_id}/bridge``."""
    return f"{PREFIX}/stream/{check_id(stream_id, what='stream id')}/bridge"


def stream_stop_key(stream_id: str) -> str:
    """Stop one stream: ``meshdmp/v1/stream/{stream_id}/stop``."""
    return f"{PREFIX}/stream/{check_id(stream_id, what='stream id')}/stop"


#: the request kinds whose key ends in the mesh name
MESH_KINDS = ("meshes", "geometry", "fit", "plan", "streams/start", "admin/warmup")


def mesh_of(key: str) -> str | None:
    """The ``{mesh}`` of a per-mesh request key (:data:`MESH_KINDS`), else None."""
    kind, _, mesh = str(key).removeprefix(PREFIX + "/").rpartition("/")
    return mesh if kind in MESH_KINDS else None


def last_chunk(key: str) -> str:
    """The last ``/``-separated chunk of a key (the mesh name of a per-mesh key)."""
    return str(key).rsplit("/", 1)[-1]


def stream_id_of(key: str) -> str:
    """The ``{stream_id}`` of ``meshdmp/v1/stream/{stream_id}/...``."""
    parts = str(key).split("/")
    if len(parts) < 4 or "/".join(parts[:3]) != f"{PREFIX}/stream":
        raise ProtocolError(f"{key!r} is not a stream key (meshdmp/v1/stream/{{id}}/...)")
    return check_id(parts[3], what="stream id")
