"""Server configuration: a TOML file (``tomllib``) overridden by command-line flags.

Example (every key optional)::

    [server]
    id = "planner-1"              # liveliness token meshdmp/v1/servers/planner-1
    workers = 1                   # planning processes (each loads every mesh once)
    skills_db = "skills.sqlite"   # SQLite file; share it between servers to share skills
    max_pending = 64              # queued numerics requests before replying "busy"
    switch_interval_ms = 0.5      # Python GIL switch interval of the streamer process
    worker_nice = 10              # workers run at lower CPU priority than the streamer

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

    [recording]                   # MCAP recordings (meshdmp.server.recorder); off if absent
    dir = "recordings"            # fit-*.mcap, plan-*.mcap, stream-*.mcap are written here

    [[mesh]]
    name = "paper_surface"        # the name in keys: meshdmp/v1/plan/paper_surface
    builtin = "paper_surface"     # a meshdmp.surfaces.builtin name ...
    # file = "../shared/meshes/small/torus_1k.obj"   # ... or a mesh file (meshdmp.load_mesh)
    # repair = true
    warm = [[0.0, 0.0, 0.0]]      # centres warmed at start-up
    cache_mb = 512                # geodesic cache size limit

Relative paths in the file are relative to the file's directory.
"""

from __future__ import annotations

import os
import re
import socket
import tomllib
import uuid
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from meshdmp.protocol.zconfig import DEFAULT_ENDPOINT
from meshdmp.errors import ConfigError
from meshdmp.protocol.keys import check_id, check_mesh_name

__all__ = ["ConfigError", "MeshSpec", "ServerConfig", "default_meshes", "load_config",
           "mesh_spec"]


@dataclass
class MeshSpec:
    """One mesh to preload: a built-in surface or a file."""

    name: str
    builtin: str | None = None
    file: str | None = None
    repair: bool = False
    warm: list[list[float]] = field(default_factory=list)
    cache_mb: float = 512.0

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

    def __post_init__(self) -> None:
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

    @property
    def stream_defaults(self) -> dict[str, Any]:
        """Defaults for stream requests (see ``StreamStartRequest.with_defaults``)."""
        return {"rate_hz": self.rate_hz, "chunk_size": self.chunk_size, "lead_s": self.lead_s,
                "delay_s": self.delay_s}

    def to_dict(self) -> dict[str, Any]:
        """Plain data (picklable, for worker processes)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ServerConfig:
        d = dict(d)
        d["meshes"] = [MeshSpec(**m) for m in d.get("meshes", [])]
        return cls(**d)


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


_SECTIONS = {
    "server": {"id": "server_id", "workers": "workers", "skills_db": "skills_db",
               "max_pending": "max_pending", "switch_interval_ms": "switch_interval_ms",
               "worker_nice": "worker_nice"},
    "zenoh": {"mode": "mode", "listen": "listen", "connect": "connect",
              "multicast": "multicast", "config": "zenoh_config",
              "settings": "zenoh_settings"},
    "stream": {"rate_hz": "rate_hz", "chunk_size": "chunk_size", "lead_s": "lead_s",
               "delay_s": "delay_s", "spin_us": "spin_us",
               "realtime_priority": "realtime_priority", "streamer_mode": "streamer_mode"},
    "recording": {"dir": "record_dir"},
}
_MESH_KEYS = {"name", "builtin", "file", "repair", "warm", "cache_mb"}


def load_config(path: str | os.PathLike | None = None, **overrides: Any) -> ServerConfig:
    """Read a TOML configuration and apply ``overrides`` (None values are ignored).

    Raises
    ------
    ConfigError
        Unreadable file, bad TOML, unknown section or key, a mesh without a source.
    """
    values: dict[str, Any] = {}
    meshes: list[MeshSpec] = []
    if path is not None:
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text(encoding="utf-8"))
        except OSError as exc:
            raise ConfigError(f"cannot read server config {path}: {exc.strerror}") from None
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"server config {path} is not valid TOML: {exc}") from None
        base = path.parent
        for section, table in data.items():
            if section == "mesh":
                meshes.extend(_mesh_from_toml(m, base, path) for m in _as_tables(table, path))
                continue
            if section not in _SECTIONS or not isinstance(table, dict):
                raise ConfigError(f"{path}: unknown section [{section}]; known: "
                                  f"{', '.join([*_SECTIONS, 'mesh'])}")
            for key, value in table.items():
                if key not in _SECTIONS[section]:
                    raise ConfigError(f"{path}: unknown key {key!r} in [{section}]; known: "
                                      f"{', '.join(_SECTIONS[section])}")
                values[_SECTIONS[section][key]] = value
        for key in ("skills_db", "zenoh_config", "record_dir"):
            if isinstance(values.get(key), str) and not Path(values[key]).is_absolute():
                values[key] = str(base / values[key])
    extra_meshes = overrides.pop("meshes", None)
    values.update({k: v for k, v in overrides.items() if v is not None})
    if extra_meshes:
        meshes = list(extra_meshes)
    values["meshes"] = meshes or default_meshes()
    try:
        return ServerConfig(**values)
    except TypeError as exc:
        raise ConfigError(f"bad server configuration: {exc}") from None


def default_meshes() -> list[MeshSpec]:
    """Every built-in surface (what a server serves when nothing is configured)."""
    from meshdmp import surfaces

    return [MeshSpec(name=n, builtin=n) for n in surfaces.BUILTIN]


def _as_tables(table: Any, path: Path) -> list[dict[str, Any]]:
    if isinstance(table, dict):
        return [table]
    if isinstance(table, list) and all(isinstance(t, dict) for t in table):
        return table
    raise ConfigError(f"{path}: [[mesh]] entries must be tables")


def _mesh_from_toml(m: dict[str, Any], base: Path, path: Path) -> MeshSpec:
    unknown = sorted(set(m) - _MESH_KEYS)
    if unknown:
        raise ConfigError(f"{path}: unknown key(s) {', '.join(unknown)} in [[mesh]]; known: "
                          f"{', '.join(sorted(_MESH_KEYS))}")
    if bool(m.get("builtin")) == bool(m.get("file")):
        raise ConfigError(f"{path}: each [[mesh]] needs exactly one of 'builtin' or 'file' "
                          f"(got {m})")
    spec = mesh_spec(m.get("builtin") or m["file"], base=base)
    spec.name = check_mesh_name(m.get("name", spec.name))
    spec.repair = bool(m.get("repair", False))
    spec.warm = [list(map(float, c)) for c in m.get("warm", [])]
    spec.cache_mb = float(m.get("cache_mb", 512.0))
    if any(len(c) != 3 for c in spec.warm):
        raise ConfigError(f"{path}: mesh {spec.name!r}: 'warm' must be a list of [x, y, z]")
    return spec
