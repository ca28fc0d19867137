"""Server configuration: a TOML file (``tomllib``) overridden by command-line flags.

Example (every key optional)::

    [server]
    id = "planner-1"              # liveliness token meshdmp/v1/servers/planner-1
    workers = 1                   # planning processes (each loads every mesh once)
    skills_db = "skills.sqlite"   # the skill store: an SQLite file (servers on one machine
                                  # sharing it share skills) or postgresql://user@host/db
                                  # (every server of a cell; see [database])
    max_pending = 64              # queued numerics requests before replying "busy"
    switch_interval_ms = 0.5      # Python GIL switch interval of the streamer process
    worker_nice = 10              # workers run at lower CPU priority than the streamer
    warm_kernels = true           # compile (or load) every numba kernel before the token

    [zenoh]
    mode = "peer"                 # peer | client | router
    listen = ["tcp/127.0.0.1:7447"]
    connect = []
    multicast = false             # multicast scouting
    config = "zenoh.json5"        # optional base zenoh config (ACL, TLS, users)
    [zenoh.settings]              # optional raw settings, "json/path" = value
    "transport/link/tx/lease" = 1000

    [stream]                      # defaults for stream requests that leave them out
    rate_hz = 1000.0
    chunk_size = 10
    lead_s = 0.05
    delay_s = 0.2
    spin_us = 1000                # pacing: sleep until this long before, then spin
    realtime_priority = 10        # SCHED_FIFO for streamer threads if allowed (0: never)
    streamer_mode = "client"      # streamer process session: client of the server, or
                                  # "peer" on an ephemeral loopback port (direct to peers)

    [database]                    # reaching a PostgreSQL skill store (ignored for SQLite)
    password_file = "db-password" # the password, first line of this file ...
    password_env = "MESHDMP_DB_PASSWORD"  # ... or this environment variable (libpq's own
                                  # PGPASSWORD / PGPASSFILE work too); never in the URL
    sslmode = "verify-full"       # libpq's: disable | prefer | require | verify-ca | verify-full
    sslrootcert = "db-ca.crt"     # the CA that signed the database server's certificate
    sslcert = "db-client.crt"     # a client certificate, if the database asks for one
    sslkey = "db-client.key"
    connect_timeout_s = 3.0
    pool_size = 4                 # connections per server process

    [recording]                   # MCAP recordings (meshdmp.server.recorder); off if absent
    dir = "recordings"            # fit-*.mcap, plan-*.mcap, stream-*.mcap are written here

    [cells]                       # robot cells (meshdmp.cell): robot id = cell file; a plan
    robot1 = "cell.toml"          # naming "robot": "robot1", or a stream to stream_id robot1,
                                  # is checked against that robot's arm

    [[mesh]]
    name = "paper_surface"        # the name in keys: meshdmp/v1/plan/paper_surface
    builtin = "paper_surface"     # a meshdmp.surfaces.builtin name ...
    # file = "../shared/meshes/small/torus_1k.obj"   # ... or a mesh file (meshdmp.load_mesh)
    # repair = true
    # units = "mm"                # the file's length unit: m (default), cm, mm, in
    warm = [[0.0, 0.0, 0.0]]      # centres warmed at start-up
    cache_mb = 512                # geodesic cache size limit

Relative paths in the file are relative to the file's directory. The file is checked against
its schema (msgspec Structs below: each key's type and range); an unknown section or key, or
a value of the wrong type, is a ConfigError naming its path (``$.server.workerz``) and what
is allowed there.
"""

from __future__ import annotations

import os
import re
import socket
import uuid
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

import msgspec
from msgspec import UNSET, Meta, UnsetType

from meshdmp.protocol.zconfig import DEFAULT_ENDPOINT
from meshdmp.errors import ConfigError
from meshdmp.io import read_toml
from meshdmp.protocol import codec
from meshdmp.protocol.codec import XYZ
from meshdmp.protocol.keys import ID_PATTERN, check_id, check_mesh_name
from meshdmp.protocol.setpoints import MAX_CHUNK_RECORDS

__all__ = ["ConfigError", "MeshSpec", "ServerConfig", "cell_spec", "default_meshes",
           "load_config", "mesh_spec"]


@dataclass
class MeshSpec:
    """One mesh to preload: a built-in surface or a file."""

    name: str
    builtin: str | None = None
    file: str | None = None
    repair: bool = False
    warm: list[list[float]] = field(default_factory=list)
    cache_mb: float = 512.0
    units: str = "m"

    @property
    def source(self) -> str:
        return f"builtin:{self.builtin}" if self.builtin else str(self.file)


@dataclass
class ServerConfig:
    """Everything ``meshdmp serve`` needs (see the module docstring for the TOML keys)."""

    server_id: str = ""
    meshes: list[MeshSpec] = field(default_factory=list)
    skills_db: str = "skills.sqlite"
    workers: int = 1
    max_pending: int = 64
    mode: str = "peer"
    listen: list[str] = field(default_factory=lambda: [DEFAULT_ENDPOINT])
    connect: list[str] = field(default_factory=list)
    multicast: bool = False
    zenoh_config: str | None = None
    zenoh_settings: dict[str, Any] = field(default_factory=dict)
    rate_hz: float = 1000.0
    chunk_size: int = 10
    lead_s: float = 0.05
    delay_s: float = 0.2
    spin_us: int = 1000
    realtime_priority: int = 10
    streamer_mode: str = "client"
    switch_interval_ms: float = 0.5
    worker_nice: int = 10
    record_dir: str | None = None
    warm_kernels: bool = True
    #: robot id -> cell file
    cells: dict[str, str] = field(default_factory=dict)
    db_password_file: str | None = None
    db_password_env: str | None = None
    db_sslmode: str | None = None
    db_sslrootcert: str | None = None
    db_sslcert: str | None = None
    db_sslkey: str | None = None
    db_connect_timeout_s: float = 3.0
    db_pool_size: int = 4

    def __post_init__(self) -> None:
        from .store import parse_store_url

        parse_store_url(self.skills_db)  # ConfigError: neither a path nor a known scheme
        if self.db_password_file and self.db_password_env:
            raise ConfigError("[database] gives both password_file and password_env: "
                              "keep one")
        if not self.server_id:
            host = re.sub(r"[^A-Za-z0-9_-]", "-", socket.gethostname())[:32] or "host"
            self.server_id = f"srv-{host}-{uuid.uuid4().hex[:6]}"
        check_id(self.server_id, what="server id")
        if not isinstance(self.workers, int) or not 1 <= self.workers <= 64:
            raise ConfigError(f"workers must be an integer 1..64, got {self.workers!r}")
        names = [m.name for m in self.meshes]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ConfigError(f"mesh name(s) {', '.join(dup)} configured twice; give each "
                              "[[mesh]] its own name")
        from meshdmp.cell import load_cell
        from meshdmp.io import unit_scale

        for m in self.meshes:
            try:
                unit_scale(m.units)
            except ValueError as exc:
                raise ConfigError(f"mesh {m.name!r}: {exc}") from None
        for robot, path in self.cells.items():
            check_id(robot, what="robot id")
            load_cell(path)  # CellError (a ConfigError) naming the file and the key

    @property
    def stream_defaults(self) -> dict[str, Any]:
        """Defaults for stream requests (see ``StreamStartRequest.with_defaults``)."""
        return {"rate_hz": self.rate_hz, "chunk_size": self.chunk_size, "lead_s": self.lead_s,
                "delay_s": self.delay_s}

    def database_options(self) -> Any:
        """The :class:`~meshdmp.server.store.DatabaseOptions` of the ``[database]`` keys."""
        from .store import DatabaseOptions

        return DatabaseOptions(
            password_file=self.db_password_file, password_env=self.db_password_env,
            sslmode=self.db_sslmode, sslrootcert=self.db_sslrootcert, sslcert=self.db_sslcert,
            sslkey=self.db_sslkey, connect_timeout_s=self.db_connect_timeout_s,
            pool_size=self.db_pool_size)

    def to_dict(self) -> dict[str, Any]:
        """Plain data (picklable, for worker processes)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ServerConfig:
        d = dict(d)
        d["meshes"] = [MeshSpec(**m) for m in d.get("meshes", [])]
        return cls(**d)


def cell_spec(value: str) -> tuple[str, str]:
    """``(robot id, cell file)`` of a ``--cell ID=FILE`` word (ConfigError if malformed)."""
    robot, sep, path = value.partition("=")
    if not sep or not robot or not path:
        raise ConfigError(f"--cell {value!r}: expected ROBOT_ID=CELL_FILE (e.g. "
                          "robot1=cell.toml)")
    check_id(robot, what="robot id")
    return robot, path


def mesh_spec(value: str, *, base: Path | None = None) -> MeshSpec:
    """A mesh from a command-line word: a built-in name, or a file path (named by its stem).

    ``NAME=SOURCE`` names it explicitly (``bunny=../shared/meshes/small/bunny.obj``).
    """
    from meshdmp import surfaces

    name, sep, source = value.partition("=")
    if not sep:
        name, source = "", value
    if source in surfaces.BUILTIN:
        return MeshSpec(name=check_mesh_name(name or source), builtin=source)
    path = Path(source)
    if base is not None and not path.is_absolute():
        path = base / path
    if not path.exists():
        raise ConfigError(f"mesh {source!r} is neither a built-in surface "
                          f"({', '.join(surfaces.BUILTIN)}) nor an existing file")
    stem = re.sub(r"[^A-Za-z0-9_.-]", "_", path.stem)[:64]
    return MeshSpec(name=check_mesh_name(name or stem), file=str(path))


# -- the TOML file's schema (msgspec): types and limits per key; unknown sections and keys
# are refused, naming their path (e.g. ``$.server``) and what is allowed there. UNSET: the
# key is absent, so ServerConfig's default applies.


class _Table(msgspec.Struct, forbid_unknown_fields=True, kw_only=True):
    def given(self) -> dict[str, Any]:
        """The keys the file gives, by ServerConfig field name."""
        return {k: v for k, v in msgspec.structs.asdict(self).items() if v is not UNSET}


class _ServerTable(_Table, kw_only=True):
    server_id: Annotated[str, Meta(pattern=ID_PATTERN)] | UnsetType = msgspec.field(
        default=UNSET, name="id")
    workers: Annotated[int, Meta(ge=1, le=64)] | UnsetType = UNSET
    skills_db: str | UnsetType = UNSET
    max_pending: Annotated[int, Meta(ge=1)] | UnsetType = UNSET
    switch_interval_ms: Annotated[float, Meta(gt=0)] | UnsetType = UNSET
    worker_nice: int | UnsetType = UNSET
    warm_kernels: bool | UnsetType = UNSET


class _ZenohTable(_Table, kw_only=True):
    mode: Literal["peer", "client", "router"] | UnsetType = UNSET
    listen: list[str] | UnsetType = UNSET
    connect: list[str] | UnsetType = UNSET
    multicast: bool | UnsetType = UNSET
    zenoh_config: str | UnsetType = msgspec.field(default=UNSET, name="config")
    zenoh_settings: dict[str, Any] | UnsetType = msgspec.field(default=UNSET, name="settings")


class _StreamTable(_Table, kw_only=True):
    # the ranges of the stream-start request fields these are defaults for
    rate_hz: Annotated[float, Meta(ge=1.0, le=10_000.0)] | UnsetType = UNSET
    chunk_size: Annotated[int, Meta(ge=1, le=MAX_CHUNK_RECORDS)] | UnsetType = UNSET
    lead_s: Annotated[float, Meta(ge=0.0, le=10.0)] | UnsetType = UNSET
    delay_s: Annotated[float, Meta(ge=0.0, le=10.0)] | UnsetType = UNSET
    spin_us: Annotated[int, Meta(ge=0)] | UnsetType = UNSET
    realtime_priority: Annotated[int, Meta(ge=0, le=99)] | UnsetType = UNSET
    streamer_mode: Literal["client", "peer"] | UnsetType = UNSET


class _DatabaseTable(_Table, kw_only=True):
    db_password_file: str | UnsetType = msgspec.field(default=UNSET, name="password_file")
    db_password_env: Annotated[str, Meta(pattern=r"^[A-Za-z_][A-Za-z0-9_]*$")] | UnsetType = \
        msgspec.field(default=UNSET, name="password_env")
    db_sslmode: Literal["disable", "allow", "prefer", "require", "verify-ca",
                        "verify-full"] | UnsetType = msgspec.field(default=UNSET, name="sslmode")
    db_sslrootcert: str | UnsetType = msgspec.field(default=UNSET, name="sslrootcert")
    db_sslcert: str | UnsetType = msgspec.field(default=UNSET, name="sslcert")
    db_sslkey: str | UnsetType = msgspec.field(default=UNSET, name="sslkey")
    db_connect_timeout_s: Annotated[float, Meta(gt=0, le=60)] | UnsetType = msgspec.field(
        default=UNSET, name="connect_timeout_s")
    db_pool_size: Annotated[int, Meta(ge=1, le=64)] | UnsetType = msgspec.field(
        default=UNSET, name="pool_size")


class _RecordingTable(_Table, kw_only=True):
    record_dir: str | UnsetType = msgspec.field(default=UNSET, name="dir")


class _MeshTable(msgspec.Struct, forbid_unknown_fields=True, kw_only=True):
    name: str | None = None
    builtin: str | None = None
    file: str | None = None
    repair: bool = False
    units: Literal["m", "cm", "mm", "in"] = "m"
    warm: list[XYZ] = msgspec.field(default_factory=list)
    cache_mb: Annotated[float, Meta(gt=0)] = 512.0


class _ConfigFile(msgspec.Struct, forbid_unknown_fields=True, kw_only=True):
    server: _ServerTable = msgspec.field(default_factory=_ServerTable)
    zenoh: _ZenohTable = msgspec.field(default_factory=_ZenohTable)
    stream: _StreamTable = msgspec.field(default_factory=_StreamTable)
    recording: _RecordingTable = msgspec.field(default_factory=_RecordingTable)
    database: _DatabaseTable = msgspec.field(default_factory=_DatabaseTable)
    mesh: list[_MeshTable] | _MeshTable = msgspec.field(default_factory=list)
    cells: dict[Annotated[str, Meta(pattern=ID_PATTERN)], str] = msgspec.field(
        default_factory=dict)


def load_config(path: str | os.PathLike[str] | None = None, **overrides: Any) -> ServerConfig:
    """Read a TOML configuration and apply ``overrides`` (None values are ignored).

    Raises
    ------
    ConfigError
        Unreadable file, bad TOML, unknown section or key, a value of the wrong type or
        out of range (naming its path, e.g. ``$.stream.chunk_size``), a mesh without a source.
    """
    values: dict[str, Any] = {}
    meshes: list[MeshSpec] = []
    if path is not None:
        path = Path(path)
        data = read_toml(path, "server config", ConfigError)
        try:
            conf = msgspec.convert(data, _ConfigFile)
        except msgspec.ValidationError as exc:
            raise ConfigError(f"server config {path}: {codec.describe(exc, _ConfigFile)}") \
                from None
        base = path.parent
        for table in (conf.server, conf.zenoh, conf.stream, conf.recording, conf.database):
            values.update(table.given())
        tables = conf.mesh if isinstance(conf.mesh, list) else [conf.mesh]
        meshes = [_mesh_from_toml(m, i, base, path) for i, m in enumerate(tables)]
        for key in ("zenoh_config", "record_dir", "db_password_file", "db_sslrootcert",
                    "db_sslcert", "db_sslkey"):
            if isinstance(values.get(key), str) and not Path(values[key]).is_absolute():
                values[key] = str(base / values[key])
        values["cells"] = {robot: str(base / f) if not Path(f).is_absolute() else f
                           for robot, f in conf.cells.items()}
        if isinstance(values.get("skills_db"), str):
            values["skills_db"] = _store_relative_to(values["skills_db"], base, path)
    extra_meshes = overrides.pop("meshes", None)
    extra_cells = overrides.pop("cells", None)
    if extra_cells:
        values["cells"] = {**values.get("cells", {}), **extra_cells}
    values.update({k: v for k, v in overrides.items() if v is not None})
    if extra_meshes:
        meshes = list(extra_meshes)
    values["meshes"] = meshes or default_meshes()
    try:
        return ServerConfig(**values)
    except TypeError as exc:
        raise ConfigError(f"bad server configuration: {exc}") from None


def _store_relative_to(value: str, base: Path, path: Path) -> str:
    """A file's ``skills_db``: an SQLite path relative to the file's folder; a URL as is."""
    from .store import parse_store_url

    try:
        backend, target = parse_store_url(value)
    except ConfigError as exc:
        raise ConfigError(f"server config {path}: {exc} - at `$.server.skills_db`") from None
    if backend != "sqlite" or Path(target).is_absolute():
        return value
    return str(base / target)


def default_meshes() -> list[MeshSpec]:
    """Every built-in surface (what a server serves when nothing is configured)."""
    from meshdmp import surfaces

    return [MeshSpec(name=n, builtin=n) for n in surfaces.BUILTIN]


def _mesh_from_toml(m: _MeshTable, i: int, base: Path, path: Path) -> MeshSpec:
    if bool(m.builtin) == bool(m.file):
        raise ConfigError(f"server config {path}: each [[mesh]] needs exactly one of 'builtin' "
                          f"or 'file' - at `$.mesh[{i}]`")
    spec = mesh_spec(m.builtin or m.file or "", base=base)
    spec.name = check_mesh_name(spec.name if m.name is None else m.name)
    spec.repair = m.repair
    spec.units = m.units
    spec.warm = [list(c) for c in m.warm]
    spec.cache_mb = m.cache_mb
    return spec
