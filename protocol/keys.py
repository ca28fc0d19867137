"""Key expressions of the MeshDMP service, all under :data:`PREFIX`.

See ``protocol/README.md`` for what each key carries. Identifiers placed in a
key (stream ids, server ids) are restricted to ``[A-Za-z0-9_-]{1,64}`` so they
can never contain zenoh's special characters (``/ * $ ? # @``).
"""

from __future__ import annotations

import re

from meshdmp.errors import ProtocolError

#: versioned root of every key
PREFIX = "meshdmp/v1"

# -- queryables (request -> reply, JSON) ---------------------------------------------------
MESHES = f"{PREFIX}/meshes"                   # list meshes + info
FIT = f"{PREFIX}/skills/fit"                  # fit a skill from a demonstration
SKILLS_LIST = f"{PREFIX}/skills/list"         # list stored skills
SKILLS_GET = f"{PREFIX}/skills/get"           # one skill (parameters)
SKILLS_DELETE = f"{PREFIX}/admin/skills/delete"  # delete a skill (changes the server: admin)
PLAN = f"{PREFIX}/plan"                       # plan a trajectory
STREAM_START = f"{PREFIX}/stream/start"       # start a set-point stream
STREAM_STOP = f"{PREFIX}/stream/stop"         # stop a set-point stream
WARMUP = f"{PREFIX}/admin/cache/warmup"       # admin: warm the geodesic cache

#: key expression a client may query to reach every server's request handlers
ALL_QUERYABLES = (MESHES, FIT, SKILLS_LIST, SKILLS_GET, SKILLS_DELETE, PLAN,
                  STREAM_START, STREAM_STOP, WARMUP)

# -- liveliness -------------------------------------------------------------------------------
SERVERS = f"{PREFIX}/servers"                 # liveliness tokens live under here


def server_token(server_id: str) -> str:
    """Liveliness token key announcing one server: ``meshdmp/v1/servers/{server_id}``."""
    return f"{SERVERS}/{check_id(server_id, what='server id')}"


# -- streams (publish/subscribe) --------------------------------------------------------------
def setpoints_key(stream_id: str) -> str:
    """Binary set-point chunks of one stream: ``meshdmp/v1/stream/{stream_id}/setpoints``."""
    return f"{PREFIX}/stream/{check_id(stream_id, what='stream id')}/setpoints"


def control_key(stream_id: str) -> str:
    """JSON header/end messages of one stream: ``meshdmp/v1/stream/{stream_id}/control``."""
    return f"{PREFIX}/stream/{check_id(stream_id, what='stream id')}/control"


_ID = re.compile(r"[A-Za-z0-9_-]{1,64}")


def check_id(value: object, *, what: str) -> str:
    """Return ``value`` if it is a valid key chunk identifier, else raise ProtocolError."""
    if not isinstance(value, str) or not _ID.fullmatch(value):
        raise ProtocolError(f"{what} {value!r} is not valid: use 1 to 64 characters from "
                            "A-Z a-z 0-9 _ -")
    return value
