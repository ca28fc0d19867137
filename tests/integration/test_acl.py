"""Access control with zenoh's own security: user/password authentication and an ACL with
``default_permission: "deny"`` (server/acl.py; shipped as docker/zenoh/).

Real processes on 127.0.0.1 with multicast scouting off: a `meshdmp router` holding the ACL,
a `meshdmp serve` behind it (identity ``planner``, its streamer too), and sessions here for
each identity; then a standalone server enforcing the same rules itself. For every rule an
unauthorised session is refused and the client says "no server, or access control refuses
this session" instead of returning nothing; the authorised session works.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from meshdmp.client.bridge import BridgeConfig, run_bridge
from meshdmp.client.client import Client
from meshdmp.client.zconfig import make_config, open_session
from meshdmp.errors import MeshDMPError, NoServerError
from meshdmp.protocol import keys
from meshdmp.protocol import setpoints as sp
from meshdmp.robot import SimulatedImpedanceRobot
from meshdmp.server import acl
from meshdmp.server.demo import free_port, start_server_process, stop_server_process, \
    wait_for_server

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = ROOT / "docker" / "zenoh"
BRIDGES = ["robot1", "robot2"]
MESH = "plane"
REFUSED = "access control refuses this session"


def _deployment(tmp: Path) -> Path:
    """The shipped configuration (example passwords), with users.txt at a local path."""
    out = tmp / "zenoh"
    acl.write_deployment(out, acl.default_identities(bridges=BRIDGES, example=True),
                         example=True)
    return out


def _client(dep: Path, who: str | None, endpoint: str, **kw) -> Client:
    """A client session of identity ``who`` (a role, a bridge's stream id, or None).

    A known identity's session first waits (up to 10 s) until it sees a server token: a
    fresh session learns of the queryables a moment after it opens, and a query sent
    before would find none (the same empty answer as a refusal).
    """
    name = f"bridge-{who}" if who in BRIDGES else who
    c = Client([endpoint], config_file=None if who is None else str(dep / f"{name}.json5"),
               timeout=30.0, **kw)
    deadline = time.monotonic() + 10.0
    while who in (*BRIDGES, "admin", "operator") and not c.servers(timeout=0.5):
        if time.monotonic() > deadline:
            break  # the test's own assertions say what is wrong
        time.sleep(0.05)
    return c


@pytest.fixture(scope="module")
def routed(tmp_path_factory):
    """router (ACL) + server behind it; yields (deployment dir, router endpoint, admin client)."""
    tmp = tmp_path_factory.mktemp("acl")
    dep = _deployment(tmp)
    ep = f"tcp/127.0.0.1:{free_port()}"
    log = open(tmp / "cluster.log", "w")
    router = subprocess.Popen([sys.executable, "-m", "meshdmp.cli", "router", "--listen", ep,
                               "--zenoh-config", str(dep / "router.json5")], stdout=log,
                              stderr=log, start_new_session=True)
    server = start_server_process(None, tmp / "skills.sqlite", "acl-srv", [MESH], log=log,
                                  extra=["--mode", "client", "--listen", "none", "--connect",
                                         ep, "--zenoh-config", str(dep / "server.json5")])
    try:
        with _client(dep, "admin", ep) as admin:
            wait_for_server(admin, "acl-srv", server, timeout=60)
            yield dep, ep, admin
    finally:
        stop_server_process(server)
        router.send_signal(signal.SIGTERM)
        try:
            router.wait(20)
        except subprocess.TimeoutExpired:
            os.killpg(router.pid, signal.SIGKILL)
            router.wait(5)
        log.close()


@pytest.fixture(scope="module")
def skill(routed):
    dep, ep, admin = routed
    return admin.fit(MESH, name="acl", amplitude=0.2)["skill"]["id"]  # 0.9 m/s: within limits


def test_shipped_configuration_is_what_the_generator_writes(tmp_path):
    acl.main([str(tmp_path), "--example", "--bridge", "robot1", "--bridge", "robot2",
              "--dictionary-path", "/etc/meshdmp/zenoh/users.txt"])
    shipped = sorted(p.name for p in SHIPPED.iterdir())
    assert shipped == sorted(p.name for p in tmp_path.iterdir())
    for name in shipped:
        assert (SHIPPED / name).read_text() == (tmp_path / name).read_text(), name
    router = make_config(mode="router", config_file=SHIPPED / "router.json5")
    assert router.get_json("access_control/default_permission") == '"deny"'
    # a client session never applies the file's ACL (its router is not authenticated to it)
    streamer = make_config(mode="client", config_file=SHIPPED / "server-standalone.json5")
    assert streamer.get_json("access_control/enabled") == "false"


def test_generator_refuses_bad_identities(tmp_path):
    with pytest.raises(MeshDMPError, match="without ':'"):
        acl.Identity("eve", "a:b", "operator")
    with pytest.raises(MeshDMPError, match="role"):
        acl.Identity("eve", "pw", "root")
    with pytest.raises(MeshDMPError, match="exactly one planner"):
        acl.write_deployment(tmp_path, [acl.Identity("admin", "pw", "admin")])
    kept = acl.default_identities(passwords={"admin": "secret"})
    assert kept[0].password == "secret" and len(kept[1].password) >= 20  # random otherwise


def test_sessions_without_valid_credentials_get_nothing(routed):
    dep, ep, admin = routed
    (dep / "eve.json5").write_text(
        (dep / "operator.json5").read_text().replace('"operator"', '"eve"'))
    (dep / "wrong.json5").write_text(
        (dep / "operator.json5").read_text().replace("change-me-operator", "guess"))
    for who in (None, "eve", "wrong"):
        t0 = time.monotonic()
        with _client(dep, who, ep) as c:  # peer mode: the session opens, nothing gets through
            with pytest.raises(NoServerError, match=REFUSED):
                c.meshes()
            assert c.servers() == []
        assert time.monotonic() - t0 < 10.0
        # client mode: the router refuses the link itself, and the error says what to check
        with pytest.raises(MeshDMPError, match="user and password"):
            _client(dep, who, ep, mode="client")
    assert [m["name"] for m in admin.meshes()] == [MESH]  # while the admin is served


def test_only_the_admin_may_query_the_admin_keys(routed, skill):
    dep, ep, admin = routed
    from meshdmp import surfaces

    vertices = surfaces.builtin(MESH).vertices
    centre = vertices[len(vertices) // 2]
    with _client(dep, "operator", ep) as op, _client(dep, "robot1", ep) as bridge:
        assert skill in [s["id"] for s in op.skills()]  # the operator is served ...
        for c in (op, bridge):
            t0 = time.monotonic()
            with pytest.raises(NoServerError, match=REFUSED):  # ... but not on admin keys
                c.warmup(MESH, [centre])
            with pytest.raises(NoServerError, match=REFUSED):
                c.delete_skill(skill)
            assert time.monotonic() - t0 < 5.0  # refused at once, not after a timeout
        with pytest.raises(NoServerError, match=REFUSED):  # bridges only follow streams
            bridge.meshes()
        assert skill in [s["id"] for s in op.skills()]  # nothing was deleted
    assert admin.warmup(MESH, [centre])[0]["type"] == "result"
    extra = admin.fit(MESH, name="to delete")["skill"]["id"]
    assert admin.delete_skill(extra)["deleted"]["id"] == extra
    assert extra not in [s["id"] for s in admin.skills()]


def _forged_chunk() -> bytes:
    n = 5
    return sp.encode_chunk(sp.setpoint_records(
        0, np.arange(n) * 1_000_000, np.full((n, 3), 0.05), np.tile([1.0, 0, 0, 0], (n, 1)),
        np.tile([0, 0, 1.0], (n, 1)), np.zeros((n, 3)), last=True))


def test_only_the_planner_publishes_setpoints(routed, skill):
    dep, ep, admin = routed
    forged = _forged_chunk()
    forged_header = sp.StreamHeader("robot1", 1000.0, 5, 5, time.time_ns(), MESH, skill).encode()
    with _client(dep, "robot1", ep) as bridge, _client(dep, "operator", ep) as op:
        seen: list[bytes] = []
        raw = bridge.session.declare_subscriber(keys.setpoints_key("robot1"),
                                                lambda s: seen.append(s.payload.to_bytes()))
        with bridge.open_stream("robot1") as rx:
            time.sleep(0.3)
            for attacker in (op, admin):  # authenticated, but not the planner
                attacker.session.put(keys.setpoints_key("robot1"), forged)
                attacker.session.put(keys.control_key("robot1"), forged_header)
            fake = op.session.liveliness().declare_token(keys.server_token("fake-server"))
            time.sleep(0.5)
            assert seen == []  # nothing forged reached the bridge
            assert "fake-server" not in admin.servers()  # nor may anyone pose as a server
            fake.undeclare()
            op.start_stream(MESH, skill, stream_id="robot1", duration=0.3, delay_s=0.05)
            report = rx.run(timeout=10.0)
        raw.undeclare()
    assert report.complete, report.summary()  # the planner's stream, all of it, in order
    assert report.setpoints == 301 and len(seen) == report.chunks
    assert forged not in seen


def test_a_bridge_follows_only_its_own_stream(routed, skill):
    dep, ep, admin = routed
    # the built-in figure-8 on the 4 m plane runs at ~3.7 m/s: loosen the speed limit
    cfg = BridgeConfig(start_timeout=2.0, max_speed=6.0)
    with _client(dep, "operator", ep) as op, _client(dep, "robot1", ep) as own, \
            _client(dep, "robot2", ep) as other:
        results = {}

        def follow(name, client):  # robot2 tries to follow robot1's stream
            results[name] = run_bridge(client.session, "robot1", SimulatedImpedanceRobot(),
                                       config=cfg, ready=ready[name].set, timeout=15.0)

        ready = {"own": threading.Event(), "other": threading.Event()}
        threads = [threading.Thread(target=follow, args=(n, c))
                   for n, c in (("own", own), ("other", other))]
        for th in threads:
            th.start()
        assert all(e.wait(10) for e in ready.values())
        time.sleep(0.3)
        op.start_stream(MESH, skill, stream_id="robot1", duration=0.5, delay_s=0.05)
        for th in threads:
            th.join(30)
        # robot2 may neither stop robot1's stream nor start one
        with pytest.raises(NoServerError, match=REFUSED):
            other.stop_stream("robot1")
        with pytest.raises(NoServerError, match=REFUSED):
            other.start_stream(MESH, skill, stream_id="robot2", duration=0.1)
        with pytest.raises(MeshDMPError, match="not_found"):  # robot1 may stop its own
            own.stop_stream("robot1")  # (already over: the server says so)
    assert results["own"].outcome == "completed", results["own"].message
    assert results["own"].received == 501 and results["own"].rejected_total == 0
    other_report = results["other"]
    assert other_report.outcome == "no_stream" and other_report.received == 0
    assert "access control" in other_report.message  # says it may be refused, not just empty


def test_a_standalone_server_enforces_the_same_rules(tmp_path):
    """No router: the listening server authenticates and filters; its streamer (a client
    session with the same file) publishes as the planner."""
    dep = _deployment(tmp_path)
    ep = f"tcp/127.0.0.1:{free_port()}"
    with open(tmp_path / "server.log", "w") as log:
        server = start_server_process(ep, tmp_path / "skills.sqlite", "acl-solo", [MESH],
                                      log=log, extra=["--zenoh-config",
                                                      str(dep / "server-standalone.json5")])
    try:
        with _client(dep, "admin", ep) as admin, _client(dep, "operator", ep) as op, \
                _client(dep, "robot1", ep) as bridge, _client(dep, None, ep) as anon:
            wait_for_server(admin, "acl-solo", server, timeout=60)
            sid = op.fit(MESH, amplitude=0.2)["skill"]["id"]  # 0.9 m/s: within the limits
            with bridge.open_stream("robot1") as rx:
                time.sleep(0.3)
                op.start_stream(MESH, sid, stream_id="robot1", duration=0.3, delay_s=0.05)
                report = rx.run(timeout=10.0)
            assert report.complete, report.summary()
            with pytest.raises(NoServerError, match=REFUSED):
                op.delete_skill(sid)
            with pytest.raises(NoServerError, match=REFUSED):
                anon.skills()
            assert admin.delete_skill(sid)["deleted"]["id"] == sid
    finally:
        assert stop_server_process(server) == 0, (tmp_path / "server.log").read_text()
