"""Access control with zenoh's own security: user/password authentication and an ACL with
``default_permission: "deny"`` (server/acl.py; shipped as docker/zenoh/).

Real processes on 127.0.0.1 with multicast scouting off, every link mutual TLS (``tls/``
endpoints, the certificates the generator writes): a `meshdmp router` holding the ACL,
a `meshdmp serve` behind it (identity ``planner``, its streamer too), and sessions here for
each identity; then a standalone server enforcing the same rules itself. The passwords and
rules hold on top of TLS: ``anonymous`` presents a valid certificate of the deployment but
no user/password (a session without any certificate is refused by TLS itself:
tests/integration/test_tls.py).

The probe matrix (``test_matrix_*``): every identity (:data:`IDENTITIES`) tries every key
class (:data:`EXPECTED`) through one router and one server, and each cell is judged by its
effect, not only by the reply: a refused delete leaves the skill, a refused warm-up builds no
geodesic structure, a refused fit stores no skill and a refused plan records none, a refused
stream start or stop changes no stream, a refused publisher reaches no subscriber of the
bridge's identity, a refused subscriber receives nothing. Every unauthorised cell is refused
(and the client says "no server, or access control refuses this session" instead of
returning nothing); every authorised one works.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np
import pytest

from meshdmp.client.bridge import BridgeConfig, run_bridge
from meshdmp.client.client import Client
from meshdmp.protocol.zconfig import make_config, open_session
from meshdmp.errors import MeshDMPError, NoServerError
from meshdmp.protocol import keys
from meshdmp.protocol import setpoints
from meshdmp.client.robot import SimulatedImpedanceRobot
from meshdmp.server import acl
from meshdmp.server.process import free_port, start_server_process, stop_server_process, \
    wait_for_server

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = ROOT / "docker" / "zenoh"
BRIDGES = ["robot1", "robot2"]
MESH = "plane"
REFUSED = "access control refuses this session"
#: every identity of the probe matrix: the deployment's five, a session with a valid
#: certificate but no user/password, and the operator's user (and certificate) with a wrong
#: password
IDENTITIES = ("anonymous", "wrong_password", "operator", "planner", "admin", "robot1",
              "robot2")
#: key class -> the identities allowed it (protocol/README.md, docker/README.md)
EXPECTED_ALLOWED = {
    "meshes": {"operator", "admin"},
    "fit": {"operator", "admin"},
    "plan": {"operator", "admin"},
    "status": {"operator", "admin"},
    "stream_start": {"operator", "admin"},
    "stream_stop": {"operator", "admin", "robot1"},  # robot1's stream
    "admin_warmup": {"admin"},
    "admin_delete": {"admin"},
    "publish": {"planner"},  # set-points and control on robot1's stream
    "subscribe": {"operator", "admin", "robot1"},  # to robot1's stream
    "server_token": {"planner"},
}
#: a generous bound on any one refused request (refusal is immediate: ~0.3 s here)
HANG_S = 15.0


def _deployment(tmp: Path) -> Path:
    """The shipped configuration (example passwords), with users.txt at a local path."""
    out = tmp / "zenoh"
    acl.write_deployment(out, acl.default_identities(bridges=BRIDGES, example=True),
                         example=True)
    return out


def _read_json5(path: Path) -> dict:
    """A config the generator wrote (JSON with ``//`` comment lines)."""
    return json.loads("".join(line for line in path.read_text().splitlines(keepends=True)
                              if not line.startswith("//")))


def _config_file(dep: Path, who: str) -> str | None:
    """The zenoh config file of an identity of :data:`IDENTITIES`."""
    if who == "anonymous":  # the operator's certificate, no user/password
        path = dep / "anonymous.json5"
        if not path.exists():
            conf = _read_json5(dep / "operator.json5")
            del conf["transport"]["auth"]
            path.write_text(json.dumps(conf))
        return str(path)
    if who == "wrong_password":
        path = dep / "wrong_password.json5"
        if not path.exists():
            path.write_text((dep / "operator.json5").read_text()
                            .replace("change-me-operator", "guess"))
        return str(path)
    name = {"planner": "server"}.get(who, f"bridge-{who}" if who in BRIDGES else who)
    return str(dep / f"{name}.json5")


def _client(dep: Path, who: str, endpoint: str, **kw) -> Client:
    """A client session of identity ``who`` (see :data:`IDENTITIES`).

    An identity that may watch the servers first waits (up to 10 s) until it sees a server
    token: a fresh session learns of the queryables a moment after it opens, and a query
    sent before would find none (the same empty answer as a refusal).
    """
    c = Client([endpoint], config_file=_config_file(dep, who), timeout=30.0, **kw)
    deadline = time.monotonic() + 10.0
    while who in (*BRIDGES, "admin", "operator") and not c.servers(timeout=0.5):
        if time.monotonic() > deadline:
            break  # the test's own assertions say what is wrong
        time.sleep(0.05)
    return c


@pytest.fixture(scope="module")
def routed(tmp_path_factory):
    """router (ACL) + server behind it (recording to ``rec/``); yields (deployment dir,
    router endpoint, admin client, recording dir)."""
    tmp = tmp_path_factory.mktemp("acl")
    dep = _deployment(tmp)
    ep = f"tls/127.0.0.1:{free_port()}"
    log = open(tmp / "cluster.log", "w")
    router = subprocess.Popen([sys.executable, "-m", "meshdmp.apps.cli", "router", "--listen", ep,
                               "--zenoh-config", str(dep / "router.json5")], stdout=log,
                              stderr=log, start_new_session=True)
    server = start_server_process(None, tmp / "skills.sqlite", "acl-srv", [MESH], log=log,
                                  extra=["--mode", "client", "--listen", "none", "--connect",
                                         ep, "--zenoh-config", str(dep / "server.json5"),
                                         "--record-dir", str(tmp / "rec")])
    try:
        with _client(dep, "admin", ep) as admin:
            wait_for_server(admin, "acl-srv", server, timeout=60)
            yield dep, ep, admin, tmp / "rec"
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
    return routed[2].fit(MESH, name="acl", amplitude=0.2)["skill"]["id"]  # 0.9 m/s: in limits


@pytest.fixture(scope="module")
def sessions(routed):
    """One client per identity, reused by every cell of the matrix. The planner's is a
    zenoh client like the server's streamer; the others are peers (a peer without valid
    credentials opens, and gets nothing through the router)."""
    dep, ep, admin, _ = routed
    out = {}
    try:
        for who in IDENTITIES:
            out[who] = admin if who == "admin" else _client(
                dep, who, ep, mode="client" if who == "planner" else "peer")
        yield out
    finally:
        for who, c in out.items():
            if who != "admin":
                c.close()


def test_shipped_configuration_is_what_the_generator_writes(tmp_path):
    acl.main([str(tmp_path), "--example", "--bridge", "robot1", "--bridge", "robot2",
              "--dictionary-path", "/etc/meshdmp/zenoh/users.txt",
              "--tls-path", "/etc/meshdmp/zenoh/tls", "--no-certificates"])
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


def _probe(fn: Callable[[], object]) -> str:
    """``"ok"`` when ``fn()`` returns (it asserts the request's effect), ``"refused"`` when
    the client says access control may refuse the session; never longer than HANG_S."""
    t0 = time.monotonic()
    try:
        fn()
        out = "ok"
    except NoServerError as exc:
        assert REFUSED in str(exc)
        out = "refused"
    assert time.monotonic() - t0 < HANG_S, "a request hung"
    return out


def _expected(cell: str, who: Iterable[str] = IDENTITIES) -> dict[str, str]:
    return {w: "ok" if w in EXPECTED_ALLOWED[cell] else "refused" for w in who}


def _wait_until(cond: Callable[[], bool], timeout: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.02)
    return True


def test_generated_rules_give_admin_keys_to_the_admin_only():
    """Read from the generator's own output: which identity may send a query (ingress at
    the accepting node) that intersects ``meshdmp/v1/admin/**``. The planner may declare
    the admin queryables and answer them, nothing more."""
    import zenoh

    ac = acl.access_control(acl.default_identities(bridges=BRIDGES, example=True))
    rules = {r["id"]: r for r in ac["rules"]}
    users = {s["id"]: s["usernames"] for s in ac["subjects"]}
    admin_keys = zenoh.KeyExpr(f"{keys.ADMIN}/**")
    may_query = set()
    for policy in ac["policies"]:
        for rid in policy["rules"]:
            r = rules[rid]
            if "query" in r["messages"] and "ingress" in r["flows"] and any(
                    admin_keys.intersects(zenoh.KeyExpr(k)) for k in r["key_exprs"]):
                may_query.update(u for s in policy["subjects"] for u in users[s])
    assert may_query == {"admin"}
    planner = [rules[rid] for p in ac["policies"] if p["id"] == "planner"
               for rid in p["rules"]]
    ingress = {m for r in planner if "ingress" in r["flows"] for m in r["messages"]}
    assert ingress == {"declare_queryable", "reply", "liveliness_token", "put",
                       "declare_subscriber"}  # no query
    # it subscribes to the bridges' states (their announced limits) and nothing else
    subscribes = {k for r in planner if "ingress" in r["flows"]
                  and "declare_subscriber" in r["messages"] for k in r["key_exprs"]}
    assert subscribes == {keys.BRIDGE_STATE_ALL}


def test_client_mode_without_valid_credentials_cannot_open(routed):
    dep, ep = routed[0], routed[1]
    (dep / "eve.json5").write_text(
        (dep / "operator.json5").read_text().replace('"operator"', '"eve"'))
    for cfg in (_config_file(dep, "anonymous"), dep / "eve.json5",
                _config_file(dep, "wrong_password")):
        # valid certificates: the router refuses the link itself, and the error says what
        # to check
        with pytest.raises(MeshDMPError, match="user and password"):
            Client([ep], config_file=cfg and str(cfg), mode="client")


def test_matrix_meshes_status_and_plan(routed, sessions, skill):
    rec = routed[3]

    def meshes(c):
        assert [m["name"] for m in c.meshes()] == [MESH]

    def status(c):
        assert [s["server"] for s in c.status()] == ["acl-srv"]

    def plan(c):
        assert len(c.plan(MESH, skill, duration=0.2)) > 100

    before = len(list(rec.glob("plan-*.mcap")))
    rows = {cell: {w: _probe(lambda: fn(sessions[w])) for w in IDENTITIES}
            for cell, fn in (("meshes", meshes), ("status", status), ("plan", plan))}
    assert rows == {cell: _expected(cell) for cell in rows}
    # a refused plan was not computed: only the two authorised ones are recorded (the
    # worker finishes its file just after the reply)
    def plans() -> int:
        return len(list(rec.glob("plan-*.mcap"))) - before

    assert _wait_until(lambda: plans() >= 2, 10.0)
    time.sleep(0.5)
    assert plans() == 2


def test_matrix_fit(routed, sessions):
    admin = routed[2]

    def fit(who):
        sid = sessions[who].fit(MESH, name=f"acl-fit-{who}")["skill"]["id"]
        assert sid in [s["id"] for s in admin.skills()]

    row = {w: _probe(lambda: fit(w)) for w in IDENTITIES}
    assert row == _expected("fit")
    stored = {s["name"] for s in admin.skills() if s["name"].startswith("acl-fit-")}
    assert stored == {"acl-fit-operator", "acl-fit-admin"}  # refused fits stored nothing


def test_matrix_admin_warmup(routed, sessions):
    from meshdmp import surfaces

    admin = routed[2]
    vertices = surfaces.builtin(MESH).vertices
    known = vertices[len(vertices) // 2]

    def builds() -> int:  # warming a centre already cached builds nothing
        return admin.warmup(MESH, [known])[0]["stats"]["builds"]

    def warm(who):  # a centre not cached yet, one per identity
        centre = vertices[(IDENTITIES.index(who) + 1) * len(vertices) // 9]
        assert sessions[who].warmup(MESH, [centre])[0]["type"] == "result"

    builds()
    before = builds()
    row = {w: _probe(lambda: warm(w)) for w in IDENTITIES if w != "admin"}
    assert builds() == before  # refused warm-ups built nothing
    row["admin"] = _probe(lambda: warm("admin"))
    assert builds() == before + 1
    assert row == _expected("admin_warmup")


def test_matrix_admin_delete(routed, sessions):
    admin = routed[2]
    victim = admin.fit(MESH, name="acl-victim")["skill"]["id"]

    def delete(who):
        assert sessions[who].delete_skill(victim)["deleted"]["id"] == victim

    row = {w: _probe(lambda: delete(w)) for w in IDENTITIES if w != "admin"}
    assert victim in [s["id"] for s in admin.skills()]  # still there after every refusal
    row["admin"] = _probe(lambda: delete("admin"))
    assert victim not in [s["id"] for s in admin.skills()]
    assert row == _expected("admin_delete")


def _forged(who: str, skill: str) -> tuple[bytes, bytes]:
    """A set-point chunk (first seq 1000 i) and a header (n_setpoints i) naming identity i."""
    i = IDENTITIES.index(who) + 1
    n = 5
    chunk = setpoints.encode_chunk(setpoints.setpoint_records(
        1000 * i, np.arange(n) * 1_000_000, np.full((n, 3), 0.05),
        np.tile([1.0, 0, 0, 0], (n, 1)), np.tile([0, 0, 1.0], (n, 1)), np.zeros((n, 3)),
        last=True))
    header = setpoints.StreamHeader(stream_id="robot1", rate_hz=1000.0, chunk_size=n, n_setpoints=i,
                             start_time_ns=time.time_ns(), mesh=MESH, skill=skill)
    return chunk, header.encode()


def test_matrix_publish_on_robot1s_stream(routed, sessions, skill):
    """Every identity publishes a forged chunk and header on robot1's keys; what reaches a
    subscriber holding robot1's credentials (the bridge's view, a session of its own: a
    session's own publications reach its own subscribers locally) is only the planner's."""
    dep, ep = routed[0], routed[1]
    chunks, headers = [], []
    bridge = _client(dep, "robot1", ep)
    subs = [bridge.session.declare_subscriber(keys.setpoints_key("robot1"),
                                              lambda s: chunks.append(s.payload.to_bytes())),
            bridge.session.declare_subscriber(keys.control_key("robot1"),
                                              lambda s: headers.append(s.payload.to_bytes()))]
    try:
        time.sleep(0.3)

        def publish(who):
            chunk, header = _forged(who, skill)
            sessions[who].session.put(keys.setpoints_key("robot1"), chunk)
            sessions[who].session.put(keys.control_key("robot1"), header)

        # the planner first and last: its samples show the subscription is in place
        publish("planner")
        assert _wait_until(lambda: len(chunks) >= 1 and len(headers) >= 1, 5.0)
        for who in IDENTITIES:
            if who != "planner":
                publish(who)
        publish("planner")
        assert _wait_until(lambda: len(chunks) >= 2 and len(headers) >= 2, 5.0)
        time.sleep(0.3)
    finally:
        for s in subs:
            s.undeclare()
        bridge.close()
    by_chunk = {IDENTITIES[setpoints.decode_chunk(c).first_seq // 1000 - 1] for c in chunks}
    by_header = {IDENTITIES[setpoints.decode_control(h).n_setpoints - 1] for h in headers}
    assert by_chunk == by_header == EXPECTED_ALLOWED["publish"]
    assert len(chunks) == len(headers) == 2  # the planner's two of each, nothing else


def test_matrix_bridge_state_of_robot1(routed, sessions):
    """Every identity publishes a bridge state on robot1's state key (its index in ``t``)
    from a zenoh client session, as ``meshdmp bridge`` does (a router does not forward a
    peer's publications to other peers), and every identity subscribes to it: only robot1's
    own state goes through, and it reaches the operator, the admin and the planner (whose
    server reads the bridges' limits), not robot2 nor a session without valid credentials
    (which cannot open a client session at all: they publish from their peer sessions)."""
    dep, ep = routed[0], routed[1]
    got = {w: set() for w in IDENTITIES}

    def on_state(who):
        def cb(s):
            got[who].add(IDENTITIES[int(setpoints.decode_bridge_state(s.payload.to_bytes()).t)])
        return cb

    publishers = {w: _client(dep, w, ep, mode="client") if w not in ("anonymous", "wrong_password")
                  else sessions[w] for w in IDENTITIES}
    subs = [sessions[w].session.declare_subscriber(keys.bridge_state_key("robot1"), on_state(w))
            for w in IDENTITIES]
    try:
        time.sleep(0.5)
        for _ in range(2):  # twice: the first puts may race the subscriptions' routing
            for i, who in enumerate(IDENTITIES):
                publishers[who].session.put(keys.bridge_state_key("robot1"), setpoints.BridgeState(
                    "robot1", "wait", t=float(i)).encode())
            time.sleep(0.3)
        assert _wait_until(lambda: "robot1" in got["operator"], 5.0), repr(got)
        time.sleep(0.3)
    finally:
        for s in subs:
            s.undeclare()
        for w, c in publishers.items():
            if c is not sessions[w]:
                c.close()
    # (a session's own subscriber sees its own publications locally, whatever the ACL)
    senders = {s for w in IDENTITIES for s in got[w] if s != w}
    assert senders == {"robot1"}, repr(got)
    receivers = {w for w in IDENTITIES if "robot1" in got[w]}
    assert receivers == {"operator", "admin", "planner"}, repr(got)


def test_matrix_streams_start_stop_and_subscribe(routed, sessions, skill):
    """Stream start and stop of robot1's stream by every identity, with every identity
    subscribed to robot1's keys; a real bridge follows the operator's stream as robot1, and
    another as robot2 (refused its subscription: it ends ``no_stream``)."""
    admin = routed[2]
    seen = {w: 0 for w in IDENTITIES}  # samples received on robot1's keys

    def count(who):
        def on_sample(_s):
            seen[who] += 1
        return on_sample

    subs = [sessions[w].session.declare_subscriber(k, count(w)) for w in IDENTITIES
            for k in (keys.setpoints_key("robot1"), keys.control_key("robot1"))]

    def status():
        return admin.status()[0]

    def start(who, duration=10.0):
        rep = sessions[who].start_stream(MESH, skill, stream_id="robot1", duration=duration,
                                         delay_s=0.05)
        assert rep["stream_id"] == "robot1"
        assert _wait_until(lambda: "robot1" in status()["streams"])

    def stop(who):
        stopped = sessions[who].stop_stream("robot1")
        assert [s["stream_id"] for s in stopped] == ["robot1"]
        assert _wait_until(lambda: status()["streams"] == [])
        assert status()["finished"][-1]["reason"] == "stopped"

    try:
        time.sleep(0.3)
        n_finished = len(status()["finished"])
        starts = {w: _probe(lambda: start(w)) for w in IDENTITIES
                  if w not in EXPECTED_ALLOWED["stream_start"]}
        time.sleep(0.3)
        assert status()["streams"] == [] and len(status()["finished"]) == n_finished
        assert set(seen.values()) == {0}  # refused starts started nothing

        starts["admin"] = _probe(lambda: start("admin"))
        stops = {w: _probe(lambda: stop(w)) for w in IDENTITIES
                 if w not in EXPECTED_ALLOWED["stream_stop"]}
        assert status()["streams"] == ["robot1"]  # refused stops stopped nothing
        at = seen["robot1"]
        assert _wait_until(lambda: seen["robot1"] > at, 2.0)  # it is still streaming
        stops["operator"] = _probe(lambda: stop("operator"))
        time.sleep(0.3)
        subscribed = {w: "ok" if seen[w] else "refused" for w in IDENTITIES}

        # the operator's stream, followed by real bridges: robot1's completes, robot2's
        # subscription to it is refused
        cfg = BridgeConfig(start_timeout=2.0, max_speed=6.0)  # the 4 m plane's figure-8
        reports, ready = {}, {w: threading.Event() for w in BRIDGES}

        def follow(who):
            reports[who] = run_bridge(sessions[who].session, "robot1",
                                      SimulatedImpedanceRobot(), config=cfg,
                                      ready=ready[who].set, timeout=15.0)

        threads = [threading.Thread(target=follow, args=(w,)) for w in BRIDGES]
        for th in threads:
            th.start()
        assert all(e.wait(10) for e in ready.values())
        time.sleep(0.3)
        starts["operator"] = _probe(lambda: start("operator", duration=0.5))
        for th in threads:
            th.join(30)
        assert reports["robot1"].outcome == "completed", reports["robot1"].message
        assert reports["robot1"].received == 501 and reports["robot1"].rejected_total == 0
        assert reports["robot2"].outcome == "no_stream" and reports["robot2"].received == 0
        assert "access control" in reports["robot2"].message
        assert _wait_until(lambda: status()["streams"] == [])

        for starter, stopper in (("admin", "robot1"), ("admin", "admin")):
            start(starter)
            stops[stopper] = _probe(lambda: stop(stopper))
    finally:
        for s in subs:
            s.undeclare()
    assert starts == _expected("stream_start")
    assert stops == _expected("stream_stop")
    assert subscribed == _expected("subscribe")


def test_matrix_server_token(routed, sessions):
    """Only the planner may announce a server: a token from any other identity is not seen
    (by a separate admin session, which sees no token of its own)."""
    dep, ep = routed[0], routed[1]
    tokens = [sessions[w].session.liveliness().declare_token(keys.server_token(f"fake-{w}"))
              for w in IDENTITIES]
    try:
        with _client(dep, "admin", ep) as observer:
            assert _wait_until(lambda: "fake-planner" in observer.servers(timeout=1.0), 5.0)
            time.sleep(0.3)
            visible = observer.servers(timeout=1.0)
    finally:
        for t in tokens:
            t.undeclare()
    row = {w: "ok" if f"fake-{w}" in visible else "refused" for w in IDENTITIES}
    assert row == _expected("server_token")

def test_a_standalone_server_enforces_the_same_rules(tmp_path):
    """No router: the listening server authenticates and filters; its streamer (a client
    session with the same file) publishes as the planner."""
    dep = _deployment(tmp_path)
    ep = f"tls/127.0.0.1:{free_port()}"
    with open(tmp_path / "server.log", "w") as log:
        server = start_server_process(ep, tmp_path / "skills.sqlite", "acl-solo", [MESH],
                                      log=log, extra=["--zenoh-config",
                                                      str(dep / "server-standalone.json5")])
    try:
        with _client(dep, "admin", ep) as admin, _client(dep, "operator", ep) as op, \
                _client(dep, "robot1", ep) as bridge, _client(dep, "anonymous", ep) as anon:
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
