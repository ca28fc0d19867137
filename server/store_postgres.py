"""The PostgreSQL skill store (psycopg 3 with a psycopg-pool connection pool).

Same schema, operations and migrations as the SQLite store (:class:`~.store.SQLStore`); what
is PostgreSQL's own:

* **Credentials and TLS** come from :class:`~.store.DatabaseOptions` (the server config's
  ``[database]`` table): the password is read from ``password_file`` or the environment
  variable ``password_env`` when the store opens, never taken from the command line or the
  URL; ``sslmode`` / ``sslrootcert`` / ``sslcert`` / ``sslkey`` are libpq's. libpq's own
  variables (``PGPASSWORD``, ``PGPASSFILE``, ``PGSSLMODE``, ...) work as usual.
* **Faults**: an operation that cannot reach the database raises
  :class:`~meshdmp.errors.StoreUnavailableError` (``unavailable``, retry hint) and marks the
  store *down*; while down, operations fail at once instead of waiting. A probe thread
  (``meshdmp-store-probe``) tries a fresh connection every :data:`PROBE_DOWN_S` while down
  (and checks the pool every :data:`PROBE_UP_S` while up): when the database answers again
  it replaces the pool's broken connections and marks the store up, so a server reconnects
  by itself within about a second of the database's return. ``on_change`` hears both
  transitions (the server logs them; ``status`` shows :meth:`health`).
* **Migrations** run under ``pg_advisory_xact_lock``, so servers starting together migrate
  once.
"""

from __future__ import annotations

import logging
import os
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import psycopg
from psycopg import conninfo as pg_conninfo
from psycopg_pool import ConnectionPool, PoolTimeout

from meshdmp.errors import ConfigError, StoreUnavailableError

from .store import SCHEMA_VERSION, DatabaseOptions, SQLStore, redact_url

#: probe period while the database is unreachable / reachable, s
PROBE_DOWN_S = 0.5
PROBE_UP_S = 1.0
#: what an ``unavailable`` reply tells the client to wait before retrying, s
RETRY_AFTER_S = 1.0
#: advisory lock key of the migrations ("meshdmp" in ASCII)
_MIGRATION_LOCK = 0x6D65736864_6D70

# the pool logs each failed background connection attempt; the store says it once
logging.getLogger("psycopg.pool").setLevel(logging.CRITICAL)

_CONNECTION_ERRORS = (psycopg.OperationalError, psycopg.InterfaceError, PoolTimeout)


def build_conninfo(url: str, options: DatabaseOptions) -> str:
    """libpq connection string: the URL, the password read from its file or environment
    variable, TLS settings and the connect timeout.

    Raises
    ------
    ConfigError
        The password file cannot be read, or the named environment variable is unset.
    """
    extra: dict[str, Any] = {"connect_timeout": max(1, int(round(options.connect_timeout_s))),
                             "application_name": "meshdmp"}
    if options.password_file:
        try:
            with open(options.password_file, encoding="utf-8") as f:
                extra["password"] = f.readline().rstrip("\r\n")
        except OSError as exc:
            raise ConfigError(f"cannot read the database password file "
                              f"{options.password_file}: {exc.strerror}") from None
    elif options.password_env:
        if options.password_env not in os.environ:
            raise ConfigError(f"the database password is to come from the environment "
                              f"variable {options.password_env}, which is not set")
        extra["password"] = os.environ[options.password_env]
    for key in ("sslmode", "sslrootcert", "sslcert", "sslkey"):
        value = getattr(options, key)
        if value is not None:
            extra[key] = value
    try:
        return pg_conninfo.make_conninfo(url, **extra)
    except psycopg.ProgrammingError as exc:
        raise ConfigError(f"skill store {redact_url(url)}: {exc}") from None


class PostgresSkillStore(SQLStore):
    """Skills in a PostgreSQL database (see the module docstring).

    Parameters
    ----------
    url : str
        ``postgresql://user@host[:port]/database`` (no password in it).
    options : DatabaseOptions
    on_change : callable, optional
        ``on_change(message)`` when the database becomes unreachable or reachable again.
    monitor : bool
        Run the probe thread (off, e.g. for a one-off copy: every operation tries the
        database, and one that succeeds marks the store up again).

    Raises
    ------
    StoreUnavailableError
        The database cannot be reached at start.
    ConfigError
        Bad credentials or TLS settings (the database refused them), or a schema newer than
        this code understands.
    """

    backend = "postgresql"

    def __init__(self, url: str, options: DatabaseOptions, *,
                 on_change: Callable[[str], None] | None = None, monitor: bool = True) -> None:
        self.url = redact_url(url)
        self.options = options
        self._conninfo = build_conninfo(url, options)
        self._on_change = on_change
        self._lock = threading.Lock()
        self.available = True
        self.since_ns = time.time_ns()
        self.outages = 0
        self.last_error: str | None = None
        self._down_at = 0.0
        self._closed = threading.Event()
        self._thread: threading.Thread | None = None
        self._probe_connection()  # a clear error now beats a pool that waits
        self.pool = ConnectionPool(
            self._conninfo, min_size=1, max_size=max(1, options.pool_size), open=False,
            timeout=max(1.0, options.connect_timeout_s), reconnect_timeout=1.0,
            check=ConnectionPool.check_connection, name=f"meshdmp-{id(self):x}")
        self.pool.open(wait=True, timeout=max(1.0, options.connect_timeout_s) + 2.0)
        self.migrate()
        if monitor:
            self._thread = threading.Thread(target=self._probe_loop, daemon=True,
                                            name="meshdmp-store-probe")
            self._thread.start()

    def _q(self, sql: str) -> str:
        return sql.replace("?", "%s")

    def _probe_connection(self) -> None:
        """Connect once, outside the pool: StoreUnavailableError if unreachable, ConfigError
        if the database refuses the credentials or TLS settings."""
        try:
            with psycopg.connect(self._conninfo, autocommit=True) as con:
                con.execute("SELECT 1")
        except psycopg.OperationalError as exc:
            text = _first_line(exc)
            if any(s in text for s in ("password authentication failed", "no password",
                                       "no pg_hba.conf entry", "SSL", "certificate",
                                       "does not exist")):
                raise ConfigError(f"skill store {self.url}: the database refused the "
                                  f"connection: {text} (check the user, database, password "
                                  "and the [database] TLS settings)") from None
            raise StoreUnavailableError(f"cannot reach the skill store {self.url}: {text}",
                                        RETRY_AFTER_S) from None

    # -- transactions ---------------------------------------------------------------------
    @contextmanager
    def _transaction(self, *, write: bool = False,
                     timeout: float | None = None) -> Iterator[Any]:
        if self._thread is not None:  # a store without its probe tries every time
            self.check_available()
        try:
            with self.pool.connection(timeout=timeout) as con:  # commit, or roll back
                with con.cursor() as cur:
                    yield cur
            if not self.available:
                self._mark_up()
        except _CONNECTION_ERRORS as exc:
            self._mark_down(exc)
            raise StoreUnavailableError(
                f"the skill store {self.url} is unreachable ({_first_line(exc)}); retry in "
                f"{RETRY_AFTER_S:g} s", RETRY_AFTER_S) from None

    def _migration_lock(self, cur: Any) -> None:
        cur.execute("SELECT pg_advisory_xact_lock(%s)", (_MIGRATION_LOCK,))

    def _table_exists(self, cur: Any, name: str) -> bool:
        cur.execute("SELECT to_regclass(%s)", (name,))
        return cur.fetchone()[0] is not None

    # -- health ---------------------------------------------------------------------------
    def check_available(self) -> None:
        if not self.available:
            raise StoreUnavailableError(
                f"the skill store {self.url} is unreachable since "
                f"{time.monotonic() - self._down_at:.1f} s ({self.last_error}); the server "
                f"reconnects by itself: retry in {RETRY_AFTER_S:g} s", RETRY_AFTER_S)

    def health(self) -> dict[str, Any]:
        with self._lock:
            return {"backend": self.backend, "url": self.url, "available": self.available,
                    "since_ns": self.since_ns, "outages": self.outages,
                    "last_error": self.last_error, "schema_version": SCHEMA_VERSION,
                    "pool": self.pool.get_stats().get("pool_size")}

    def _mark_down(self, exc: BaseException) -> None:
        with self._lock:
            self.last_error = _first_line(exc)
            if not self.available:
                return
            self.available = False
            self.outages += 1
            self.since_ns = time.time_ns()
            self._down_at = time.monotonic()
        self._tell(f"skill store {self.url} unreachable ({self.last_error}); fits answer "
                   "'unavailable', plans of loaded skills go on from memory; reconnecting")

    def _mark_up(self) -> None:
        with self._lock:
            if self.available:
                return
            self.available = True
            self.since_ns = time.time_ns()
            took = time.monotonic() - self._down_at
        self._tell(f"skill store {self.url} reachable again: reconnected after {took:.1f} s")

    def _tell(self, message: str) -> None:
        if self._on_change is not None:
            try:
                self._on_change(message)
            except Exception:  # a logger must not break the store
                pass

    def _probe_loop(self) -> None:
        while not self._closed.wait(PROBE_UP_S if self.available else PROBE_DOWN_S):
            try:
                if self.available:
                    with self.pool.connection(timeout=PROBE_UP_S) as con:
                        con.execute("SELECT 1")
                else:
                    with psycopg.connect(self._conninfo, autocommit=True,
                                         connect_timeout=1) as con:
                        con.execute("SELECT 1")
                    self.pool.check()  # drop the broken connections, open new ones
                    self._mark_up()
            except _CONNECTION_ERRORS as exc:
                self._mark_down(exc)
            except Exception as exc:  # pragma: no cover - keep probing whatever happens
                self._mark_down(exc)

    def close(self) -> None:
        self._closed.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self.pool.close(timeout=2.0)


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip() or type(exc).__name__
    return text.splitlines()[0]
