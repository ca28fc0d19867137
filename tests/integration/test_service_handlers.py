"""Request handlers, skill store and server configuration, without a zenoh session.

The handlers are plain functions: these tests call them on real built-in meshes and
the real MeshDMP, exactly as the worker processes do.
"""

from __future__ import annotations

import json
import threading

import numpy as np
import pytest

from meshdmp.errors import MessageTooLargeError, NotFoundError, OffSurfaceError
from meshdmp.limits import MotionLimits
from meshdmp.protocol import messages
from meshdmp.protocol import setpoints
from meshdmp.server import handlers, workers
from meshdmp.server.config import ConfigError, ServerConfig, load_config, mesh_spec
from meshdmp.server.store import SkillStore


@pytest.fixture(scope="module")
def catalog(tmp_path_factory):
    db = tmp_path_factory.mktemp("skills") / "skills.sqlite"
    config = ServerConfig(server_id="unit", meshes=[mesh_spec("paper_surface")],
                          skills_db=str(db), worker_nice=0)
    return workers.build_catalog(config)


@pytest.fixture(scope="module")
def fitted(catalog):
    return handlers.handle_fit(catalog, "paper_surface", messages.FitRequest(name="figure-8"))


def test_fit_stores_a_skill_that_a_new_store_sees(catalog, fitted):
    assert fitted["ok"] and fitted["server"] == "unit"
    skill = fitted["skill"]
    assert skill["id"].startswith("sk_") and skill["mesh"] == "paper_surface"
    assert skill["name"] == "figure-8"
    assert 0 < fitted["rmse"] < 0.05  # metres, on a ~2.8 m wide surface
    assert fitted["period"] == pytest.approx(2.0, rel=1e-6)
    reopened = SkillStore(catalog.store.path)  # what a restarted server would open
    record, params = reopened.get(skill["id"])
    assert record.rmse == pytest.approx(fitted["rmse"]) and params["n_basis"] == 20
    json.dumps(fitted)  # the reply is JSON-able


def test_fit_from_recorded_samples(catalog):
    from meshdmp import surfaces

    t, X = surfaces.figure8_demo(catalog.mesh("paper_surface").mesh, dt=0.01)
    req = messages.FitRequest.decode(messages.FitRequest(demo=messages.Demonstration(t=t, positions=X),
                                               n_basis=12).encode())
    rep = handlers.handle_fit(catalog, "paper_surface", req)
    assert rep["skill"]["n_basis"] == 12 and rep["rmse"] < 0.05


#: the paper's unit-scale surface (2.8 m wide) runs its figure-8 at ~4.5 m/s: plan it for a
#: robot with such limits (the default bridge limits refuse it, see test_limits_service.py)
FAST = MotionLimits(max_speed=10.0, max_angular_speed=30.0, max_jump=0.02, max_angle_jump=0.2)


def test_plan_is_chunked_and_reassembles(catalog, fitted):
    req = messages.PlanRequest(skill=fitted["skill"]["id"], duration=1.0, dt=0.001, limits=FAST)
    parts = handlers.handle_plan(catalog, "paper_surface", req, part_samples=300)
    assert [p["part"] for p in parts] == [0, 1, 2, 3] and {p["parts"] for p in parts} == {4}
    assert [p["offset"] for p in parts] == [0, 300, 600, 900]
    n = parts[0]["n"]
    assert n == 1001
    pos = np.concatenate([np.asarray(p["positions"]) for p in parts])
    q = np.concatenate([np.asarray(p["orientations"]) for p in parts])
    nrm = np.concatenate([np.asarray(p["normals"]) for p in parts])
    t = np.concatenate([p["t"] for p in parts])
    assert pos.shape == (n, 3) and q.shape == (n, 4)
    np.testing.assert_allclose(np.diff(t), 0.001, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-9)
    # the tool z axis points into the surface: z = -normal (filtered, so approximately)
    zs = np.array([_z_axis(qi) for qi in q])
    assert np.median(np.einsum("ij,ij->i", zs, -nrm)) > 0.99
    # every sample is on the surface
    mesh = catalog.mesh("paper_surface").mesh
    d = mesh.project_many(pos[::50])[3]
    assert np.abs(d).max() < 1e-6
    for p in parts:
        json.dumps(p)


def _z_axis(q):
    x, y, z, w = q
    return np.array([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])


def test_plan_errors_name_what_is_missing(catalog, fitted):
    with pytest.raises(NotFoundError, match="no skill 'sk_missing'"):
        handlers.handle_plan(catalog, "paper_surface", messages.PlanRequest(skill="sk_missing"))
    with pytest.raises(NotFoundError, match="serves paper_surface"):
        handlers.handle_plan(catalog, "torus", messages.PlanRequest(skill=fitted["skill"]["id"]))
    with pytest.raises(OffSurfaceError):
        handlers.handle_plan(catalog, "paper_surface",
                             messages.PlanRequest(skill=fitted["skill"]["id"], duration=0.1,
                                             start=np.array([0.0, 0.0, 50.0])))


def test_stream_records_follow_the_layout(catalog, fitted):
    req = messages.StreamStartRequest(skill=fitted["skill"]["id"], duration=0.5,
                                 limits=FAST).with_defaults(
        {"chunk_size": 20})
    records, meta = handlers.stream_records(catalog, "paper_surface", req)
    assert len(records) == meta["n_setpoints"] == 501
    assert meta["chunk_size"] == 20 and meta["rate_hz"] == 1000.0
    assert meta["lead_ns"] == 50_000_000
    np.testing.assert_array_equal(np.diff(records["t_ns"]), 1_000_000)
    assert records["flags"][-1] & setpoints.LAST_SETPOINT and not records["flags"][:-1].any() & 2
    last = setpoints.decode_chunk(setpoints.encode_chunk(records[500:]))
    assert last.end and last.first_seq == 500


def test_warmup_reports_progress_and_stats(catalog):
    mesh = catalog.mesh("paper_surface").mesh
    centres = mesh.vertices[[100, 400, 700]]
    seen = []
    rep = handlers.handle_warmup(catalog, "paper_surface", messages.WarmupRequest(centres=centres),
                                 progress=lambda d, t: seen.append((d, t)))
    assert seen == [(1, 3), (2, 3), (3, 3)]
    assert rep["type"] == "result" and rep["centres"] == 3
    assert rep["stats"]["entries"] >= 3
    path = messages.WarmupRequest(path=mesh.vertices[[100, 120]], spacing=1e-9)
    with pytest.raises(MessageTooLargeError, match="larger 'spacing'"):
        handlers.handle_warmup(catalog, "paper_surface", path)
    with pytest.raises(OffSurfaceError):
        handlers.handle_warmup(catalog, "paper_surface",
                               messages.WarmupRequest(centres=np.array([[0.0, 0, 99]])))


def test_skill_handlers(catalog, fitted, tmp_path):
    store = SkillStore(tmp_path / "s.sqlite")
    rec = store.add({"n_basis": 3}, mesh="plane", name="x", rmse=0.1, period=1.0, n_basis=3)
    listed = handlers.handle_skills_list(store, messages.SkillsListRequest(), "srv")
    assert [s["id"] for s in listed["skills"]] == [rec.id]
    got = handlers.handle_skill_get(store, messages.SkillGetRequest(skill=rec.id), "srv")
    assert got["params"] == {"n_basis": 3} and got["skill"]["mesh"] == "plane"
    assert handlers.handle_skill_delete(store, messages.SkillDeleteRequest(skill=rec.id),
                                        "srv")["deleted"]["id"] == rec.id
    with pytest.raises(NotFoundError):
        handlers.handle_skill_delete(store, messages.SkillDeleteRequest(skill=rec.id), "srv")
    assert len(store) == 0


def test_store_survives_concurrent_writers(tmp_path):
    store = SkillStore(tmp_path / "c.sqlite")
    errors = []

    def add(k):
        try:
            for i in range(10):
                SkillStore(store.path).add({"i": i}, mesh="m", name=f"{k}-{i}")
        except Exception as exc:  # pragma: no cover - the assertion below reports it
            errors.append(exc)

    threads = [threading.Thread(target=add, args=(k,)) for k in range(4)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert not errors and len(store) == 40


def test_worker_tasks_answer_garbage_with_structured_errors(catalog, tmp_path):
    config = ServerConfig(server_id="w", meshes=[mesh_spec("plane")],
                          skills_db=str(tmp_path / "w.sqlite"), worker_nice=0)
    workers._init(config.to_dict(), None, None)  # what each worker process runs at start
    try:
        assert set(workers.hello()["meshes"]) == {"plane"}
        for fn in (workers.run_fit, workers.run_plan):
            for payload in (b"", b"\xff", b"[]", b'{"version": 9}', b'{"version": 1}'):
                rep = messages.decode_reply(fn("plane", payload)[0])
                assert rep["ok"] is False and rep["error"]["code"] in messages.CLIENT_FAULT_CODES
        records, err = workers.run_stream_plan("plane", b'{"version": 1, "skill": "sk_x"}')
        assert records is None and messages.decode_reply(err)["error"]["code"] == "not_found"
        rep = messages.decode_reply(workers.run_plan("nowhere", messages.PlanRequest(skill="sk_x")
                                                .encode())[0])
        assert rep["error"]["code"] == "not_found"
    finally:
        workers._CATALOG = None


def test_toml_config_and_flags(tmp_path):
    (tmp_path / "server.toml").write_text("""
[server]
id = "planner-1"
workers = 2
skills_db = "db/skills.sqlite"
[zenoh]
listen = ["tcp/127.0.0.1:17999"]
[zenoh.settings]
"transport/link/tx/lease" = 1000
[stream]
chunk_size = 20
[[mesh]]
name = "surface"
builtin = "paper_surface"
warm = [[0.5, 0.5, 0.6]]
[[mesh]]
builtin = "plane"
""")
    cfg = load_config(tmp_path / "server.toml", workers=1)
    assert cfg.server_id == "planner-1" and cfg.workers == 1  # the flag wins
    assert cfg.skills_db == str(tmp_path / "db" / "skills.sqlite")
    assert cfg.listen == ["tcp/127.0.0.1:17999"]
    assert cfg.zenoh_settings == {"transport/link/tx/lease": 1000}
    assert cfg.stream_defaults["chunk_size"] == 20
    assert [(m.name, m.builtin, m.warm) for m in cfg.meshes] == [
        ("surface", "paper_surface", [[0.5, 0.5, 0.6]]), ("plane", "plane", [])]
    assert ServerConfig.from_dict(cfg.to_dict()) == cfg


@pytest.mark.parametrize("text, match", [
    ("[server]\nworkerz = 2\n", r"unknown field `workerz` - at `\$.server`; allowed: id, "),
    ("[serve]\n", "unknown field `serve`; allowed: cells, database, mesh, recording, server, stream, zenoh"),
    ("[[mesh]]\nbuiltin = 'plane'\nwarm = [[0, 0]]\n", r"length 3, got 2 - at `\$.mesh\[0\].warm\[0\]`"),
    ("[[mesh]]\nbuiltin = 'plane'\ncolour = 1\n", r"`colour` - at `\$.mesh\[0\]`; allowed: builtin, cache_mb"),
    ("[stream]\nchunk_size = 0\n", r"`int` >= 1 - at `\$.stream.chunk_size`"),
    ("[zenoh]\nmode = 'p2p'\n", "expected one of: client, peer, router"),
    ("[server]\nworkers = '2'\n", r"Expected `int`, got `str` - at `\$.server.workers`"),
    ("[[mesh]]\nname = 'a'\n", "exactly one of 'builtin' or 'file'"),
    ("[[mesh]]\nbuiltin = 'plane'\n[[mesh]]\nbuiltin = 'plane'\n", "configured twice"),
    ("[[mesh]]\nfile = 'missing.stl'\n", "neither a built-in"),
    ("[[mesh]]\nbuiltin = 'plane'\nname = 'a/b'\n", "mesh name"),
    ("[server\n", "not valid TOML"),
])
def test_bad_config_files_say_what_is_wrong(tmp_path, text, match):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigError if "mesh name" not in match else Exception, match=match):
        load_config(path)


def test_the_shipped_example_config_is_valid(tmp_path):
    from pathlib import Path

    import meshdmp.server

    example = Path(meshdmp.server.__file__).parent / "server.example.toml"
    cfg = load_config(example, skills_db=str(tmp_path / "s.sqlite"), worker_nice=0)
    assert cfg.server_id == "planner-1" and cfg.listen == ["tcp/127.0.0.1:7447"]
    cat = workers.build_catalog(cfg)  # loads the meshes and warms the configured centres
    assert set(cat.meshes) == {"paper_surface", "plane"}
    assert cat.mesh("paper_surface").cache.stats().entries >= 1


def test_a_cached_skill_deleted_by_another_server_is_gone(catalog):
    """The per-thread read connection of SkillStore.exists sees another process's delete."""
    rep = handlers.handle_fit(catalog, "paper_surface", messages.FitRequest(name="doomed"))
    sid = rep["skill"]["id"]
    catalog.skill(sid)  # cached now, and the store's read connection open
    assert catalog.store.exists(sid)
    SkillStore(catalog.store.path).delete(sid)  # another server sharing the file
    assert not catalog.store.exists(sid)
    with pytest.raises(NotFoundError):
        catalog.skill(sid)
