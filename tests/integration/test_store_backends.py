"""The skill store's two back-ends, SQLite (a file) and PostgreSQL (a real server started by
the ``postgres`` fixture, password + TLS), held to the same contract: operations,
transactions, the versioned migrations, the hash check, the refusals of the ``--db`` value,
and the credentials."""

from __future__ import annotations

import sqlite3
import threading

import psycopg
import pytest

from meshdmp.errors import ConfigError, NotFoundError, SkillError, StoreUnavailableError
from meshdmp.server.config import load_config
from meshdmp.server.store import (SCHEMA_VERSION, DatabaseOptions, SkillStore, SQLStore,
                                  params_sha256, parse_store_url)
from meshdmp.server.store_backends import copy_store, open_store

V1_SCHEMA = """CREATE TABLE skills (id TEXT PRIMARY KEY, name TEXT NOT NULL, mesh TEXT NOT NULL,
created_ns BIGINT NOT NULL, rmse DOUBLE PRECISION, period DOUBLE PRECISION, n_basis INTEGER,
params TEXT NOT NULL)"""


def _pg_execute(postgres, db: str, *sql: str) -> None:
    opts = postgres.options()
    with psycopg.connect(postgres.url(db), password=postgres.password, sslmode="verify-full",
                         sslrootcert=opts["sslrootcert"], autocommit=True) as con:
        for s in sql:
            con.execute(s)


@pytest.fixture(params=["sqlite", "postgresql"])
def backend(request, tmp_path):
    """``(open(), run_sql(*statements))`` of a fresh empty store of each back-end."""
    if request.param == "sqlite":
        path = tmp_path / "skills.sqlite"

        def run_sql(*sql: str) -> None:
            with sqlite3.connect(path) as con:
                for s in sql:
                    con.execute(s)

        return (lambda: open_store(str(path))), run_sql
    postgres = request.getfixturevalue("postgres")
    db = postgres.create_database()
    options = DatabaseOptions(**postgres.options())
    stores: list[SQLStore] = []

    def open_pg() -> SQLStore:
        stores.append(open_store(postgres.url(db), options))
        return stores[-1]

    request.addfinalizer(lambda: [s.close() for s in stores])
    return open_pg, lambda *sql: _pg_execute(postgres, db, *sql)


def test_operations_and_hash(backend):
    open_, _ = backend
    st = open_()
    params = {"weights": [0.1, 1e-300, 2.0 / 3.0], "period": 1.25}
    rec = st.add(params, mesh="plane", name="circle", rmse=1e-4, period=1.25, n_basis=5)
    assert rec.sha256 == params_sha256('{"weights":[0.1,1e-300,0.6666666666666666],'
                                       '"period":1.25}')
    got, back = st.get(rec.id)
    assert got == rec and back == params  # floats round-trip exactly
    assert [r.id for r in st.list()] == [rec.id] and len(st) == 1 and st.exists(rec.id)
    assert st.health()["available"] is True and st.schema_version() == SCHEMA_VERSION
    assert st.delete(rec.id) == rec and len(st) == 0 and not st.exists(rec.id)
    with pytest.raises(NotFoundError, match="no skill"):
        st.delete(rec.id)
    with pytest.raises(NotFoundError, match="fit one first"):
        st.get(rec.id)


def test_a_damaged_row_is_refused(backend):
    open_, run_sql = backend
    st = open_()
    rec = st.add({"w": [1.0, 2.0]}, mesh="plane")
    run_sql(f"UPDATE skills SET params = '{{\"w\":[1.0,2.5]}}' WHERE id = '{rec.id}'")
    with pytest.raises(SkillError, match=f"stored skill '{rec.id}'.*damaged.*fit it again"):
        st.get(rec.id)


def test_migration_from_version_1_keeps_and_hashes_the_skills(backend):
    open_, run_sql = backend
    run_sql(V1_SCHEMA, "INSERT INTO skills VALUES ('sk_old', 'old', 'plane', 1, 0.5, 2.0, 4, "
                       "'{\"a\":1}')")
    st = open_()
    assert st.found_version == 1 and st.schema_version() == SCHEMA_VERSION
    rec, params = st.get("sk_old")
    assert params == {"a": 1} and rec.sha256 == params_sha256('{"a":1}') and rec.n_basis == 4
    assert open_().found_version == SCHEMA_VERSION  # a second opening has nothing to do


def test_a_newer_schema_is_refused(backend):
    open_, run_sql = backend
    open_()
    run_sql(f"UPDATE meshdmp_schema SET version = {SCHEMA_VERSION + 1}")
    with pytest.raises(ConfigError, match=f"schema version {SCHEMA_VERSION + 1}, newer than "
                       f"this meshdmp understands \\(up to {SCHEMA_VERSION}\\).*Upgrade"):
        open_()


def test_concurrent_writers_lose_nothing(backend):
    """8 threads, each with its own store (own connections), 25 skills each at once."""
    open_, _ = backend
    open_()
    ids: list[str] = []
    lock = threading.Lock()
    errors: list[BaseException] = []

    def writer(k: int) -> None:
        try:
            st = open_()
            for i in range(25):
                rec = st.add({"k": k, "i": i}, mesh="m", name=f"{k}-{i}")
                with lock:
                    ids.append(rec.id)
        except BaseException as exc:  # pragma: no cover - reported below
            errors.append(exc)

    threads = [threading.Thread(target=writer, args=(k,)) for k in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    st = open_()
    assert len(ids) == 200 and sorted(r.id for r in st.list()) == sorted(ids)
    assert all(st.get(i)[1]["i"] in range(25) for i in ids[::17])


def test_copy_sqlite_to_postgres_keeps_the_bytes(tmp_path, postgres):
    src = SkillStore(tmp_path / "s.sqlite")
    recs = [src.add({"w": [i / 3.0, 1e-17 * i]}, mesh="plane", name=f"s{i}", rmse=i * 0.1)
            for i in range(5)]
    dst = open_store(postgres.url(postgres.create_database()),
                     DatabaseOptions(**postgres.options()), monitor=False)
    try:
        assert copy_store(src, dst) == (5, 0)
        assert copy_store(src, dst) == (0, 5)  # again: nothing doubled
        for rec in recs:
            assert dst.get_text(rec.id) == src.get_text(rec.id)  # record and bytes
    finally:
        dst.close()


def test_credentials_and_tls_are_checked(postgres, tmp_path, monkeypatch):
    db = postgres.create_database()
    good = postgres.options()
    wrong = tmp_path / "wrong"
    wrong.write_text("not-the-password\n")
    with pytest.raises(ConfigError, match="password authentication failed"):
        open_store(postgres.url(db), DatabaseOptions(**{**good, "password_file": str(wrong)}))
    with pytest.raises(ConfigError, match="no pg_hba.conf entry.*no encryption"):
        open_store(postgres.url(db), DatabaseOptions(**{**good, "sslmode": "disable"}))
    # the password from the environment works as the file does
    monkeypatch.setenv("MESHDMP_TEST_DB_PW", postgres.password)
    st = open_store(postgres.url(db), DatabaseOptions(
        password_env="MESHDMP_TEST_DB_PW", sslmode="verify-full",
        sslrootcert=good["sslrootcert"]))
    st.close()
    with pytest.raises(ConfigError, match="environment variable MESHDMP_UNSET_PW"):
        open_store(postgres.url(db), DatabaseOptions(password_env="MESHDMP_UNSET_PW"))


def test_unreachable_database_at_start(postgres):
    port = postgres.port + 1 if postgres.port < 65535 else postgres.port - 1
    with pytest.raises(StoreUnavailableError, match="cannot reach the skill store"):
        open_store(f"postgresql://meshdmp@127.0.0.1:{port}/x", DatabaseOptions(
            connect_timeout_s=1))


@pytest.mark.parametrize("value, match", [
    ("postgresql:skills", "a PostgreSQL URL is postgresql://user@host"),
    ("mysql://u@h/db", "unknown scheme 'mysql'"),
    ("postgresql://u:secret@h/db", "do not write the password in the URL"),
    (":memory:", "in-memory"),
    ("sqlite://rel.db", "sqlite:///relative/path"),
])
def test_bad_db_values_are_refused(value, match):
    with pytest.raises(ConfigError, match=match):
        parse_store_url(value)
    with pytest.raises(ConfigError, match=match):
        load_config(None, skills_db=value)


def test_db_values_that_name_files(tmp_path):
    assert parse_store_url("skills.sqlite") == ("sqlite", "skills.sqlite")
    assert parse_store_url("sqlite:///a/b.db") == ("sqlite", "a/b.db")
    assert parse_store_url("sqlite:////abs/b.db") == ("sqlite", "/abs/b.db")
    assert parse_store_url("C:\\skills.db") == ("sqlite", "C:\\skills.db")
    assert parse_store_url("postgres://u@h/db") == ("postgresql", "postgres://u@h/db")
    conf = tmp_path / "s.toml"
    conf.write_text('[server]\nskills_db = "sqlite:///db/s.sqlite"\n[database]\n'
                    'password_file = "pw"\nsslmode = "verify-full"\n')
    cfg = load_config(conf)
    assert cfg.skills_db == str(tmp_path / "db" / "s.sqlite")
    assert cfg.database_options().password_file == str(tmp_path / "pw")
    conf.write_text('[database]\nsslmode = "sometimes"\n')
    with pytest.raises(ConfigError, match=r"\$\.database\.sslmode"):
        load_config(conf)
