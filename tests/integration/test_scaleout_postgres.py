"""Scale-out with one PostgreSQL skill store (issue 24's acceptance): a zenoh router and two
server processes behind it (as on two machines: each its own process, no shared file), both
configured with the same ``postgresql://`` store (password file, TLS verified), a client that
knows only the router.

Each server serves ``plane`` (so the router picks one for a fit) and the same plane under a
name only it serves (``pa`` on srv-a, ``pb`` on srv-b), so a test can ask each server for a
plan of the same skill. The SQLite counterpart (two folders) shows what PostgreSQL fixes.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from meshdmp.server.process import free_port, start_server_process, stop_server_process, \
    wait_for_server
from meshdmp.client.client import Client
from meshdmp.errors import RequestRefusedError
from meshdmp.protocol import keys
from meshdmp.protocol import messages
from meshdmp.server.store import params_sha256, params_text

MESHES = {"srv-a": ["plane", "pa=plane"], "srv-b": ["plane", "pb=plane"]}
OWN = {"srv-a": "pa", "srv-b": "pb"}
FIT = {"amplitude": 0.2, "dt": 0.01}  # 0.9 m/s on the plane (within the default limits); 0.1 s fits


class Fleet:
    def __init__(self, tmp, postgres):
        self.tmp = tmp
        self.log = open(tmp / "fleet.log", "w")
        self.router_ep = f"tcp/127.0.0.1:{free_port()}"
        self.router = subprocess.Popen([sys.executable, "-m", "meshdmp.apps.cli", "router",
                                        "--listen", self.router_ep], stdout=self.log,
                                       stderr=self.log, start_new_session=True)
        self.postgres = postgres
        self.config = tmp / "server.toml"
        self.database = postgres.create_database("fleet")
        self.config.write_text(postgres.toml(self.database))
        self.servers: dict[str, subprocess.Popen] = {}
        self.client = Client([self.router_ep], timeout=60.0)

    def start(self, sid: str, db: str | None = None) -> None:
        """Start server ``sid``: on the shared PostgreSQL store (its URL, and the config
        file's [database] password file and TLS settings), or on the SQLite file ``db``."""
        extra = ["--mode", "client", "--listen", "none", "--connect", self.router_ep]
        if db is None:
            extra += ["--config", str(self.config)]
        self.servers[sid] = start_server_process(
            None, db or self.postgres.url(self.database), sid, MESHES[sid], extra=extra,
            log=self.log)

    def wait(self, *sids: str) -> None:
        for sid in sids:
            wait_for_server(self.client, sid, self.servers[sid])

    def kill(self, sid: str) -> None:
        proc = self.servers.pop(sid)
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)

    def plan_on(self, sid: str, skill: str, duration: float = 0.5):
        traj = self.client.plan(OWN[sid], skill, duration=duration)
        assert traj.server == sid
        return traj

    def close(self) -> None:
        for proc in self.servers.values():
            stop_server_process(proc)
        self.client.close()
        self.router.send_signal(signal.SIGTERM)
        self.router.wait(20)
        self.log.close()


@pytest.fixture(scope="module")
def fleet(tmp_path_factory, postgres):
    f = Fleet(tmp_path_factory.mktemp("pgfleet"), postgres)
    try:
        f.start("srv-a")
        f.start("srv-b")
        f.wait("srv-a", "srv-b")
        yield f
    finally:
        f.close()


def test_a_skill_fitted_through_the_router_is_planned_by_either_server(fleet):
    c = fleet.client
    fit = c.fit("plane", **FIT)
    sid = fit["skill"]["id"]
    a, b = fleet.plan_on("srv-a", sid), fleet.plan_on("srv-b", sid)
    assert len(a) == 501 and np.array_equal(a.positions, b.positions)
    assert np.array_equal(a.orientations, b.orientations)
    stores = {s["server"]: s["store"] for s in c.status()}
    assert all(st["backend"] == "postgresql" and st["available"] for st in stores.values())
    assert stores["srv-a"]["url"] == stores["srv-b"]["url"] and "***" not in stores["srv-a"]["url"]


@pytest.mark.parametrize("victim", ["srv-a", "srv-b"])
def test_sigkill_either_server_the_other_plans_at_once_restart_serves_again(fleet, victim):
    c = fleet.client
    sid = c.fit("plane", **FIT)["skill"]["id"]
    other = ({"srv-a", "srv-b"} - {victim}).pop()
    fleet.kill(victim)
    t0 = time.monotonic()
    c.wait = 20.0  # zenoh may take a moment to notice the dead link
    try:
        traj = c.plan("plane", sid, duration=0.5)
    finally:
        c.wait = 0.0
    assert traj.server == other and len(traj) == 501
    print(f"{other} planned {sid} {time.monotonic() - t0:.2f} s after {victim} was killed")
    fleet.start(victim)
    fleet.wait(victim)
    # the restarted server reads the skill from the shared store: both serve it, identically
    assert np.array_equal(fleet.plan_on(victim, sid).positions,
                          fleet.plan_on(other, sid).positions)


def _per_server(c: Client, key: str, request: messages.Request) -> dict[str, dict]:
    replies = c._get(key, request, target="all")
    return {r["server"]: r for r in replies}


def test_2x50_concurrent_fits_through_two_servers(fleet):
    c = fleet.client
    before = {s["id"] for s in c.skills()}
    t0 = time.monotonic()
    with ThreadPoolExecutor(max_workers=100) as pool:
        futures = [pool.submit(c.fit, OWN[sid], name=f"{sid}-{i}", **FIT)
                   for i in range(50) for sid in ("srv-a", "srv-b")]
        results = [f.result() for f in futures]  # any refusal raises here
    seconds = time.monotonic() - t0
    made = {r["skill"]["id"]: r for r in results}
    assert len(made) == 100 and {r["server"] for r in results} == {"srv-a", "srv-b"}
    print(f"100 concurrent fits through two servers in {seconds:.1f} s")
    lists = _per_server(c, keys.SKILLS_LIST, messages.SkillsListRequest())
    assert set(lists) == {"srv-a", "srv-b"}
    by_server = {s: {k["id"]: k for k in r["skills"]} for s, r in lists.items()}
    for s, skills in by_server.items():
        assert set(skills) - before == set(made), s
    for skill_id, fit in made.items():
        got = _per_server(c, keys.SKILLS_GET, messages.SkillGetRequest(skill=skill_id))
        hashes = {s: params_sha256(params_text(r["params"])) for s, r in got.items()}
        assert set(hashes) == {"srv-a", "srv-b"}
        assert set(hashes.values()) == {fit["skill"]["sha256"]}  # identical, and as stored
        assert by_server["srv-a"][skill_id] == by_server["srv-b"][skill_id] == got["srv-a"]["skill"]


def test_database_outage_plans_go_on_fits_unavailable_reconnect(fleet):
    c = fleet.client
    skill = c.fit("plane", **FIT)["skill"]["id"]
    reference = {sid: fleet.plan_on(sid, skill).positions for sid in OWN}  # loaded on both
    fleet.postgres.stop()
    stopped = time.monotonic()
    plans = fits = 0
    refusals: list[RequestRefusedError] = []
    while time.monotonic() - stopped < 10.0:
        for sid in OWN:
            assert np.array_equal(fleet.plan_on(sid, skill).positions, reference[sid])
            plans += 1
        if fits < 6:  # a few fits on each server during the outage
            for sid in OWN:
                with pytest.raises(RequestRefusedError) as err:
                    c.fit(OWN[sid], **FIT)
                refusals.append(err.value)
                fits += 1
        time.sleep(0.1)
    assert all(e.code == "unavailable" and e.details["retry_after_s"] > 0 for e in refusals)
    assert all("skill store" in str(e) and "retry" in str(e) for e in refusals)
    down = {s["server"]: s["store"] for s in c.status()}
    assert all(not st["available"] and st["outages"] >= 1 for st in down.values()), down
    fleet.postgres.start()
    back = time.monotonic()
    reconnected: dict[str, float] = {}
    while len(reconnected) < 2 and time.monotonic() - back < 15.0:
        for s in c.status(timeout=2.0):
            if s["store"]["available"] and s["server"] not in reconnected:
                reconnected[s["server"]] = time.monotonic() - back
        time.sleep(0.1)
    print(f"outage of 10 s: {plans} plans all served from memory, {fits} fits refused "
          "'unavailable'; reconnected " + ", ".join(f"{k} {v:.2f} s" for k, v in
                                                   sorted(reconnected.items()))
          + " after the database's return")
    assert set(reconnected) == {"srv-a", "srv-b"} and max(reconnected.values()) < 5.0
    for sid in OWN:  # fits work again on both, through the workers' own connections
        t0 = time.monotonic()
        while True:
            try:
                assert c.fit(OWN[sid], **FIT)["server"] == sid
                break
            except RequestRefusedError as exc:
                assert exc.code == "unavailable" and time.monotonic() - back < 5.0
                time.sleep(0.2)
        print(f"{sid}: first fit after the return {time.monotonic() - t0:.2f} s later")
    log = (fleet.tmp / "fleet.log").read_text()
    for sid in OWN:
        assert f"meshdmp server {sid}: skill store" in log and "unreachable" in log
        assert f"meshdmp server {sid}: skill store" in log and "reconnected after" in log


def test_sqlite_files_on_two_machines_lose_the_skill(fleet, tmp_path):
    """The same fleet shape with an SQLite file per server (two folders, as on two machines):
    the skill lives only where it was fitted (docs/service.md says so)."""
    c = fleet.client
    for sid in OWN:
        fleet.kill(sid)
    for sid in OWN:
        fleet.start(sid, db=str(tmp_path / sid / "skills.sqlite"))
    fleet.wait(*OWN)
    fit = c.fit("plane", **FIT)
    where, skill = fit["server"], fit["skill"]["id"]
    other = ({"srv-a", "srv-b"} - {where}).pop()
    with pytest.raises(RequestRefusedError, match=f"no skill '{skill}'") as err:
        fleet.plan_on(other, skill)
    assert err.value.code == "not_found"
    fleet.kill(where)
    with pytest.raises(RequestRefusedError, match=f"no skill '{skill}'"):
        c.wait = 20.0
        try:
            c.plan("plane", skill, duration=0.5)
        finally:
            c.wait = 0.0
