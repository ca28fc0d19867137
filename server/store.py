"""The skill store: fitted skills kept in a database, so they survive a server restart.

Two back-ends behind one interface (:class:`SQLStore`), chosen by the ``--db`` value
(:func:`parse_store_url`; :func:`meshdmp.server.store_backends.open_store`):

* **SQLite** (stdlib; the default, ``skills.sqlite`` or ``sqlite:///path``): one file. Each
  operation opens its own connection (WAL mode, busy timeout), so servers on *one* machine
  sharing the file share skills.
* **PostgreSQL** (``postgresql://user@host[:port]/db``; :mod:`meshdmp.server.store_postgres`):
  one database every server of a cell reaches over the network; survives any one server.

One schema and its versioned migrations (:data:`MIGRATIONS`) serve both: a store records its
schema version in ``meshdmp_schema``; opening it applies the missing migrations in one
transaction (under a lock, so two servers starting together migrate once), and refuses a
store *newer* than this code understands. A skill's parameters are the JSON text of
``MeshDMP.to_dict()``, stored with its SHA-256 (``sha256``): every read checks it, so a
damaged row is refused, never planned. Every write is one transaction (a fit's row is there
whole or not at all).

Errors: an unknown ``--db`` scheme or a too-new schema is a :class:`ConfigError`; a
database that cannot be reached is :class:`~meshdmp.errors.StoreUnavailableError` (wire code
``unavailable``, with a retry hint).
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import sqlite3
import threading
import time
import uuid
from collections.abc import Callable, Iterator
from contextlib import closing, contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from meshdmp.errors import ConfigError, NotFoundError, SkillError

#: the schema version this code writes and understands
SCHEMA_VERSION = 2


def _backfill_sha256(cur: Any, q: Callable[[str], str]) -> None:
    cur.execute(q("SELECT id, params FROM skills WHERE sha256 IS NULL"))
    for skill_id, text in cur.fetchall():
        cur.execute(q("UPDATE skills SET sha256 = ? WHERE id = ?"), (params_sha256(text), skill_id))


#: version -> (SQL statements, then an optional step in Python); both back-ends run the same
#: (portable SQL: BIGINT, DOUBLE PRECISION and TEXT mean the same to SQLite and PostgreSQL)
MIGRATIONS: dict[int, tuple[list[str], Callable[[Any, Callable[[str], str]], None] | None]] = {
    1: (["""CREATE TABLE IF NOT EXISTS skills (
            id          TEXT PRIMARY KEY,
            name        TEXT NOT NULL,
            mesh        TEXT NOT NULL,
            created_ns  BIGINT NOT NULL,
            rmse        DOUBLE PRECISION,
            period      DOUBLE PRECISION,
            n_basis     INTEGER,
            params      TEXT NOT NULL)"""], None),
    2: (["ALTER TABLE skills ADD COLUMN sha256 TEXT"], _backfill_sha256),
}

_COLUMNS = "id, name, mesh, created_ns, rmse, period, n_basis, sha256"


@dataclass(frozen=True)
class SkillRecord:
    """Summary of a stored skill (what ``skills list`` returns); ``sha256`` is the hash of
    its parameters' JSON text (the same on every server reading the same skill)."""

    id: str
    name: str
    mesh: str
    created_ns: int
    rmse: float | None
    period: float | None
    n_basis: int | None
    sha256: str = ""

    def to_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


def new_skill_id() -> str:
    """A fresh skill id, ``sk_`` + 16 hex digits."""
    return "sk_" + uuid.uuid4().hex[:16]


def params_text(params: dict[str, Any]) -> str:
    """The stored form of a skill's parameters (compact JSON; floats round-trip exactly)."""
    return json.dumps(params, separators=(",", ":"))


def params_sha256(text: str) -> str:
    """SHA-256 (hex) of a skill's stored parameter text."""
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


# -- which store: the --db value ----------------------------------------------------------------

_SCHEME = re.compile(r"^([A-Za-z][A-Za-z0-9+.-]+):")
POSTGRES_SCHEMES = ("postgresql", "postgres")


def parse_store_url(value: str) -> tuple[str, str]:
    """``(backend, target)`` of a ``--db`` value: ``("sqlite", path)`` or
    ``("postgresql", url)``.

    A plain path or ``sqlite:///path`` (``sqlite:////abs/path`` for an absolute one) is an
    SQLite file; ``postgresql://`` / ``postgres://`` a PostgreSQL database. Anything else that
    starts like a URL (``mysql://``, ``postgresql:db``) is refused rather than taken for a file
    name, and so is a password written in the URL (it would show in ``ps`` and in logs).

    Raises
    ------
    ConfigError
        Unknown scheme, empty value, ``:memory:``, or a password in a PostgreSQL URL.
    """
    value = str(value).strip()
    if not value:
        raise ConfigError("the skill store (--db / skills_db) is empty: give an SQLite file "
                          "path or a postgresql://user@host/db URL")
    if value == ":memory:" or value == "sqlite://" or value == "sqlite:///:memory:":
        raise ConfigError("an in-memory skill store would not survive anything: give an SQLite "
                          "file path or a postgresql:// URL")
    m = _SCHEME.match(value)
    if m is None:
        return "sqlite", value
    scheme = m.group(1).lower()
    if scheme == "sqlite":
        if not value.lower().startswith("sqlite:///") or len(value) <= len("sqlite:///"):
            raise ConfigError(f"skill store {value!r}: an SQLite URL is sqlite:///relative/path "
                              "or sqlite:////absolute/path (or give the plain path)")
        return "sqlite", value[len("sqlite:///"):]
    if scheme in POSTGRES_SCHEMES:
        if not value.lower().startswith(scheme + "://"):
            raise ConfigError(f"skill store {value!r}: a PostgreSQL URL is "
                              "postgresql://user@host[:port]/database")
        from urllib.parse import urlsplit

        if urlsplit(value).password is not None:
            raise ConfigError(
                f"skill store {redact_url(value)!r}: do not write the password in the URL (it "
                "would show in the process list and in logs); put it in a file named by "
                "[database] password_file (or --db-password-file), or in the environment "
                "variable named by [database] password_env (default PGPASSWORD)")
        return "postgresql", value
    hint = "" if "://" in value else f" (a file of that name: ./{value})"
    raise ConfigError(f"skill store {value!r}: unknown scheme {scheme!r}; use an SQLite file "
                      f"path (sqlite:///path) or postgresql://user@host/db{hint}")


def redact_url(url: str) -> str:
    """A store URL with any password replaced by ``***`` (for logs and status)."""
    return re.sub(r"^([A-Za-z][A-Za-z0-9+.-]*://[^:/@]*):[^@/]*@", r"\1:***@", url)


# -- the store ----------------------------------------------------------------------------------

class SQLStore:
    """What both back-ends share: the skill operations and the migrations, written once
    against a DB-API cursor (``?`` placeholders; :meth:`_q` adapts them).

    Subclasses give :meth:`_transaction` (a cursor inside one transaction, committed when the
    block ends, rolled back if it raises) and :meth:`_migration_lock`.
    """

    backend = "sql"
    #: shown in errors and status (never with a password)
    url = ""
    #: the schema version found when opening (before migrating)
    found_version = 0

    def _q(self, sql: str) -> str:
        return sql

    @contextmanager
    def _transaction(self, *, write: bool = False,
                     timeout: float | None = None) -> Iterator[Any]:  # pragma: no cover
        raise NotImplementedError
        yield

    def _migration_lock(self, cur: Any) -> None:
        """Serialise migrations between processes (called first in the migration's
        transaction)."""

    def _table_exists(self, cur: Any, name: str) -> bool:  # pragma: no cover
        raise NotImplementedError

    # -- schema ----------------------------------------------------------------------------
    def migrate(self) -> int:
        """Bring the schema to :data:`SCHEMA_VERSION`; the version found before.

        Raises
        ------
        ConfigError
            The store's schema is newer than this code understands.
        """
        q = self._q
        with self._transaction(write=True) as cur:
            self._migration_lock(cur)
            has_meta = self._table_exists(cur, "meshdmp_schema")
            if has_meta:
                cur.execute("SELECT version FROM meshdmp_schema")
                row = cur.fetchone()
                version = int(row[0]) if row else 0
            else:  # a store from before versioning (version 1) or a new one
                version = 1 if self._table_exists(cur, "skills") else 0
                cur.execute("CREATE TABLE meshdmp_schema (version INTEGER NOT NULL)")
                cur.execute(q("INSERT INTO meshdmp_schema VALUES (?)"), (version,))
            if version > SCHEMA_VERSION:
                raise ConfigError(
                    f"skill store {self.url} has schema version {version}, newer than this "
                    f"meshdmp understands (up to {SCHEMA_VERSION}): a newer meshdmp wrote it. "
                    "Upgrade meshdmp on this server, or give it another --db")
            for v in range(version + 1, SCHEMA_VERSION + 1):
                statements, step = MIGRATIONS[v]
                for sql in statements:
                    cur.execute(sql)
                if step is not None:
                    step(cur, q)
            if version < SCHEMA_VERSION:
                cur.execute(q("UPDATE meshdmp_schema SET version = ?"), (SCHEMA_VERSION,))
        self.found_version = version
        return version

    def schema_version(self) -> int:
        """The schema version the store records now."""
        with self._transaction() as cur:
            cur.execute("SELECT version FROM meshdmp_schema")
            return int(cur.fetchone()[0])

    # -- skills ----------------------------------------------------------------------------
    def add(self, params: dict[str, Any], *, mesh: str, name: str | None = None,
            rmse: float | None = None, period: float | None = None,
            n_basis: int | None = None, skill_id: str | None = None,
            created_ns: int | None = None) -> SkillRecord:
        """Store a skill's parameters (one transaction); its record (a new id unless given)."""
        text = params_text(params)
        return self.add_text(text, mesh=mesh, name=name, rmse=rmse, period=period,
                             n_basis=n_basis, skill_id=skill_id, created_ns=created_ns)

    def add_text(self, text: str, *, mesh: str, name: str | None = None,
                 rmse: float | None = None, period: float | None = None,
                 n_basis: int | None = None, skill_id: str | None = None,
                 created_ns: int | None = None) -> SkillRecord:
        """:meth:`add` for parameters already in their stored text (a copy keeps its bytes)."""
        rec = SkillRecord(id=skill_id or new_skill_id(), name=name or "", mesh=mesh,
                          created_ns=time.time_ns() if created_ns is None else created_ns,
                          rmse=rmse, period=period, n_basis=n_basis,
                          sha256=params_sha256(text))
        with self._transaction(write=True) as cur:
            cur.execute(self._q(f"INSERT INTO skills ({_COLUMNS}, params) "
                                "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)"),
                        (rec.id, rec.name, rec.mesh, rec.created_ns, rec.rmse, rec.period,
                         rec.n_basis, rec.sha256, text))
        return rec

    def list(self) -> list[SkillRecord]:
        """Every stored skill, oldest first."""
        with self._transaction() as cur:
            cur.execute(f"SELECT {_COLUMNS} FROM skills ORDER BY created_ns, id")
            rows = cur.fetchall()
        return [SkillRecord(*row) for row in rows]

    def get_text(self, skill_id: str) -> tuple[SkillRecord, str]:
        """A skill's record and stored parameter text, its hash checked.

        Raises
        ------
        NotFoundError
            No skill with that id.
        SkillError
            The stored text does not match its recorded SHA-256 (a damaged row).
        """
        with self._transaction() as cur:
            cur.execute(self._q(f"SELECT {_COLUMNS}, params FROM skills WHERE id = ?"),
                        (skill_id,))
            row = cur.fetchone()
        if row is None:
            raise NotFoundError(f"no skill {skill_id!r} in {self.url}; list the stored "
                                "skills with `meshdmp skills`, or fit one first")
        rec, text = SkillRecord(*row[:8]), str(row[8])
        digest = params_sha256(text)
        if digest != rec.sha256:
            raise SkillError(f"stored skill {skill_id!r} in {self.url} is damaged: its "
                             f"parameters hash to {digest[:12]}..., the store recorded "
                             f"{str(rec.sha256)[:12]}...; delete it and fit it again")
        return rec, text

    def get(self, skill_id: str) -> tuple[SkillRecord, dict[str, Any]]:
        """A skill's record and parameters (see :meth:`get_text` for the errors)."""
        rec, text = self.get_text(skill_id)
        return rec, json.loads(text)

    def exists(self, skill_id: str, *, timeout: float | None = None) -> bool:
        """Whether a skill with that id is stored (cheap: no parameters read)."""
        with self._transaction(timeout=timeout) as cur:
            cur.execute(self._q("SELECT 1 FROM skills WHERE id = ?"), (skill_id,))
            return cur.fetchone() is not None

    def delete(self, skill_id: str) -> SkillRecord:
        """Delete a skill (one transaction); the record deleted (NotFoundError if absent)."""
        with self._transaction(write=True) as cur:
            cur.execute(self._q(f"DELETE FROM skills WHERE id = ? RETURNING {_COLUMNS}"),
                        (skill_id,))
            row = cur.fetchone()
        if row is None:
            raise NotFoundError(f"no skill {skill_id!r} in {self.url}; list the stored "
                                "skills with `meshdmp skills`")
        return SkillRecord(*row)

    def __len__(self) -> int:
        with self._transaction() as cur:
            cur.execute("SELECT COUNT(*) FROM skills")
            return int(cur.fetchone()[0])

    # -- health (a file is always there; PostgreSQL overrides these) ------------------------
    def check_available(self) -> None:
        """Raise StoreUnavailableError now if the store is known to be unreachable."""

    def health(self) -> dict[str, Any]:
        """The store as ``status`` reports it."""
        return {"backend": self.backend, "url": self.url, "available": True,
                "schema_version": SCHEMA_VERSION}

    def close(self) -> None:
        """Release connections (a no-op for SQLite)."""


class SkillStore(SQLStore):
    """Skills in an SQLite file (``":memory:"`` is refused: it would not survive anything).

    Parameters
    ----------
    path : str or Path
        Database file; created with its parent directory if missing.
    """

    backend = "sqlite"

    def __init__(self, path: str | os.PathLike[str]) -> None:
        if str(path) == ":memory:":
            raise ValueError("SkillStore needs a file path (skills must survive a restart)")
        self.path = Path(path)
        self.url = str(self.path)
        self._local = threading.local()
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with closing(self._connect()) as con:
            con.execute("PRAGMA journal_mode=WAL")
        self.migrate()

    def _connect(self) -> sqlite3.Connection:
        # autocommit mode: _transaction opens each transaction itself
        con = sqlite3.connect(self.path, timeout=10.0, isolation_level=None)
        con.execute("PRAGMA busy_timeout = 10000")
        return con

    def _reader(self) -> sqlite3.Connection:
        """This thread's read connection, opened once (opening one costs more than the
        look-up a plan makes; in autocommit mode every SELECT sees the latest commit, also
        another process's)."""
        con: sqlite3.Connection | None = getattr(self._local, "con", None)
        if con is None or self._local.pid != os.getpid():
            con = self._local.con = self._connect()
            self._local.pid = os.getpid()
        return con

    def exists(self, skill_id: str, *, timeout: float | None = None) -> bool:
        """Whether a skill with that id is stored (through this thread's read connection:
        every plan of a cached skill asks)."""
        return self._reader().execute("SELECT 1 FROM skills WHERE id = ?",
                                      (skill_id,)).fetchone() is not None

    @contextmanager
    def _transaction(self, *, write: bool = False,
                     timeout: float | None = None) -> Iterator[Any]:
        with closing(self._connect()) as con:
            cur = con.cursor()
            cur.execute("BEGIN IMMEDIATE" if write else "BEGIN")
            try:
                yield cur
            except BaseException:
                con.rollback()
                raise
            con.commit()

    def _table_exists(self, cur: Any, name: str) -> bool:
        cur.execute("SELECT 1 FROM sqlite_master WHERE type = 'table' AND name = ?", (name,))
        return cur.fetchone() is not None

    def health(self) -> dict[str, Any]:
        return {**super().health(), "url": f"sqlite:///{self.path}"}


@dataclass(frozen=True)
class DatabaseOptions:
    """How to reach a PostgreSQL store (the ``[database]`` table; nothing secret in it)."""

    password_file: str | None = None
    password_env: str | None = None
    sslmode: str | None = None
    sslrootcert: str | None = None
    sslcert: str | None = None
    sslkey: str | None = None
    connect_timeout_s: float = 3.0
    pool_size: int = 4
