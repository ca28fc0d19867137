"""Scale-out on zenoh's own routing: a router process (a Python session in router mode),
two server processes behind it serving different meshes (and one in common, with a shared
SQLite skill store), a client that only knows the router's endpoint."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import pytest

from meshdmp.client.client import Client
from meshdmp.errors import NoServerError
from meshdmp.server.process import free_port, start_server_process, stop_server_process, \
    wait_for_server


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("router")
    router_ep = f"tcp/127.0.0.1:{free_port()}"
    logs = open(tmp / "cluster.log", "w")
    router = subprocess.Popen([sys.executable, "-m", "meshdmp.apps.cli", "router", "--listen",
                               router_ep], stdout=logs, stderr=logs, start_new_session=True)
    db = tmp / "shared.sqlite"
    behind = ["--mode", "client", "--listen", "none", "--connect", router_ep]
    servers = {
        "srv-a": start_server_process(None, db, "srv-a", ["paper_surface", "plane"],
                                      extra=behind, log=logs),
        "srv-b": start_server_process(None, db, "srv-b", ["cylinder", "plane"],
                                      extra=behind, log=logs),
    }
    with Client([router_ep], timeout=60.0) as c:
        try:
            for sid, proc in servers.items():
                wait_for_server(c, sid, proc)
            yield router_ep, servers, c
        finally:
            for proc in servers.values():
                stop_server_process(proc)
            router.send_signal(signal.SIGTERM)
            router.wait(20)
            logs.close()


def test_queries_reach_the_server_that_has_the_mesh(cluster):
    _, _, c = cluster
    where = {(m["name"], m["server"]) for m in c.meshes()}
    assert where == {("paper_surface", "srv-a"), ("plane", "srv-a"), ("cylinder", "srv-b"),
                     ("plane", "srv-b")}
    assert c.fit("paper_surface")["server"] == "srv-a"
    assert c.fit("cylinder")["server"] == "srv-b"
    # one skill store behind both: each server lists every skill
    skills = c.skills()
    assert len(skills) == 2 and all(sorted(s["servers"]) == ["srv-a", "srv-b"] for s in skills)


def test_killing_one_server_leaves_the_other_answering(cluster):
    _, servers, c = cluster
    fit = c.fit("plane", amplitude=0.2)  # 0.9 m/s: within the default limits
    first = fit["server"]
    other = ({"srv-a", "srv-b"} - {first}).pop()
    sid = fit["skill"]["id"]
    assert len(c.plan("plane", sid, duration=0.5)) == 501
    servers[first].send_signal(signal.SIGKILL)
    servers[first].wait(10)
    t0 = time.monotonic()
    c.wait = 20.0  # allow zenoh to notice the dead link
    traj = c.plan("plane", sid, duration=0.5)
    assert traj.server == other and len(traj) == 501
    print(f"{other} answered {time.monotonic() - t0:.2f} s after {first} was killed")
    c.wait = 0.0
    gone, left = ("paper_surface", "cylinder, plane") if first == "srv-a" else \
        ("cylinder", "paper_surface, plane")
    with pytest.raises(NoServerError, match=f"no server serves mesh '{gone}'.*served: {left}"):
        c.plan(gone, sid)
    assert c.servers() == [other]
