"""Opening the skill store a ``--db`` value names, and copying one store into another.

Above both back-ends (:mod:`.store`: the contract and SQLite; :mod:`.store_postgres`), so
neither imports the other's module.
"""

from __future__ import annotations

from collections.abc import Callable

from meshdmp.errors import ConfigError

from .store import DatabaseOptions, SkillStore, SQLStore, parse_store_url


def open_store(value: str, options: DatabaseOptions | None = None, *,
               on_change: Callable[[str], None] | None = None,
               monitor: bool = True) -> SQLStore:
    """The skill store a ``--db`` value names (:func:`parse_store_url`), migrated.

    ``on_change(message)`` hears a PostgreSQL store go unreachable and come back (the
    server logs it); ``monitor`` runs the store's reconnect probe thread.
    """
    backend, target = parse_store_url(value)
    if backend == "sqlite":
        return SkillStore(target)
    from .store_postgres import PostgresSkillStore  # psycopg loads only when used

    return PostgresSkillStore(target, options or DatabaseOptions(), on_change=on_change,
                              monitor=monitor)


def copy_store(source: SQLStore, target: SQLStore) -> tuple[int, int]:
    """Copy every skill of ``source`` into ``target`` with its id, record and exact parameter
    bytes (checked by hash on both sides); ``(copied, already there)``. A skill already in the
    target with the same hash is skipped; one with another hash is an error."""
    copied = same = 0
    for rec in source.list():
        _, text = source.get_text(rec.id)
        if target.exists(rec.id):
            there, _ = target.get_text(rec.id)
            if there.sha256 != rec.sha256:
                raise ConfigError(f"skill {rec.id} is in both stores with different parameters "
                                  f"({source.url}: {rec.sha256[:12]}..., {target.url}: "
                                  f"{there.sha256[:12]}...); nothing was overwritten")
            same += 1
            continue
        new = target.add_text(text, mesh=rec.mesh, name=rec.name, rmse=rec.rmse,
                              period=rec.period, n_basis=rec.n_basis, skill_id=rec.id,
                              created_ns=rec.created_ns)
        if new.sha256 != rec.sha256:  # pragma: no cover - add_text hashes the same text
            raise AssertionError("copy changed a skill's bytes")
        copied += 1
    return copied, same
