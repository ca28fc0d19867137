"""`meshdmp store copy`: an SQLite skill store moved into PostgreSQL keeps every skill (same
ids, records and bytes), and the skills plan bit for bit as before (the real handlers on both
stores, as the worker processes run them)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np

from meshdmp.protocol import messages
from meshdmp.server import handlers, workers
from meshdmp.server.config import ServerConfig, mesh_spec


def _catalog(db: str, **database: str) -> handlers.Catalog:
    options = {f"db_{k}": v for k, v in database.items()}
    return workers.build_catalog(ServerConfig(server_id="mig", meshes=[mesh_spec("plane")],
                                              skills_db=db, worker_nice=0, **options))


def test_store_copy_sqlite_to_postgres_keeps_every_skill_bit_for_bit(tmp_path, postgres):
    sqlite = _catalog(str(tmp_path / "skills.sqlite"))
    for i, (amplitude, period) in enumerate([(0.2, 2.0), (0.15, 1.5), (0.1, 3.0)]):
        demo = messages.Demonstration(builtin="figure8", dt=0.01, amplitude=amplitude,
                                 period=period)
        handlers.handle_fit(sqlite, "plane", messages.FitRequest(demo=demo, name=f"s{i}"))
    url = postgres.url(postgres.create_database("mig"))
    opts = postgres.options()
    cmd = [sys.executable, "-m", "meshdmp.apps.cli", "store", "copy", str(sqlite.store.url),
           url, "--db-password-file", opts["password_file"]]
    # TLS settings come from libpq's environment here (the [database] table works too)
    env = {"PGSSLMODE": "verify-full", "PGSSLROOTCERT": opts["sslrootcert"]}
    import os

    out = subprocess.run(cmd, capture_output=True, text=True, timeout=120,
                         env={**os.environ, **env})
    assert out.returncode == 0, out.stderr
    assert "3 skill(s) copied" in out.stdout and "3 in the target now" in out.stdout
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=120,
                           env={**os.environ, **env})
    assert "0 skill(s) copied" in again.stdout and "3 already there" in again.stdout

    # plans from two fresh servers' state (a plan's numerics depend on what the mesh's geodesic
    # cache holds, so both start from the same: nothing cached), one on each store
    sqlite = _catalog(str(tmp_path / "skills.sqlite"))
    pg = _catalog(url, **opts)
    try:
        before, after = sqlite.store.list(), pg.store.list()
        assert before == after  # ids, names, times, rmse, hashes
        for rec in before:
            assert pg.store.get_text(rec.id) == sqlite.store.get_text(rec.id)
            req = messages.PlanRequest(skill=rec.id, duration=1.0)
            a, b = handlers.plan(sqlite, "plane", req), handlers.plan(pg, "plane", req)
            for field in ("t", "positions", "velocities", "normals", "orientations"):
                assert np.array_equal(getattr(a, field), getattr(b, field)), field
            assert len(a.t) == 1001
    finally:
        pg.store.close()
