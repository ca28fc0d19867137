"""Mutual TLS on every link (server/acl.py, server/certificates.py, protocol/tls.py).

One real ``meshdmp serve`` (standalone: it authenticates, filters and streams) listens on
loopback on both a ``tls/`` and a ``tcp/`` endpoint with the configuration and certificates
``python -m meshdmp.server.acl`` writes; a real bridge (identity ``robot1``, zenoh client)
reaches it through :class:`Proxy`, a recording TCP relay on 127.0.0.1 that can also flip one
byte in flight. The same stream over both endpoints shows what TLS changes:

* the capture: over ``tcp/`` it holds the key expressions, the robot's id and the set-point
  records (the oracle: the records decoded from that very capture); over ``tls/`` none of
  them, not one 128-byte record or position triple of the (deterministic) same stream;
* one flipped byte: over ``tcp/`` the bridge commands the altered set-point (it is plausible:
  a few micrometres); over ``tls/`` the record fails its authentication, the link drops, the
  bridge reports the server lost and ramps to a stop on the surface, and every set-point it
  commanded before is one the server sent.

Then the transport refusals (no certificate, another CA's, a valid one with a wrong
password) and the start-up checks of the certificate files (expired, wrong CA, wrong key).
"""

from __future__ import annotations

import datetime as dt
import json
import socket
import struct
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from meshdmp import surfaces
from meshdmp.server.process import free_port, start_server_process, stop_server_process, \
    wait_for_server
from meshdmp.client.bridge import BridgeConfig, run_bridge
from meshdmp.client.client import Client
from meshdmp.client.robot import SimulatedImpedanceRobot
from meshdmp.errors import ConfigError, MeshDMPError, NoServerError
from meshdmp.protocol import keys
from meshdmp.protocol import setpoints
from meshdmp.protocol import tls
from meshdmp.protocol.zconfig import make_config, open_session
from meshdmp.server import acl, certificates

MESH = "plane"
#: the flipped byte: bit 0 of byte 5 of the first record's position x (a 2^-12 relative
#: change: micrometres, well inside every plausibility check of the bridge)
FLIP_OFFSET = setpoints.HEADER_SIZE + 24 + 5


class Proxy:
    """A TCP relay 127.0.0.1:port -> ``target`` recording both directions.

    ``flip="setpoint"``: once armed, XOR one bit of the first set-point chunk (found by its
    magic ``MDSP``) whose first record has ``seq >= min_seq``, at :data:`FLIP_OFFSET`; the
    record before and after is kept in ``flipped``. ``flip="any"``: once armed, flip one
    byte in the middle of the next server-to-bridge read of at least 1000 bytes (over TLS
    the records cannot be found: the set-point chunks are the bulk of that traffic).
    """

    def __init__(self, target_port: int, flip: str | None = None, min_seq: int = 200):
        self.target = ("127.0.0.1", target_port)
        self.flip, self.min_seq = flip, min_seq
        self.armed = threading.Event()
        self.flipped: tuple[int, bytes, bytes] | None = None
        self.flipped_any = False
        self.up, self.down = bytearray(), bytearray()  # bridge->server, server->bridge
        self._lock = threading.Lock()
        self._sock = socket.create_server(("127.0.0.1", 0))
        self.port = self._sock.getsockname()[1]
        self._conns: list[socket.socket] = []
        self._closed = False
        threading.Thread(target=self._accept, daemon=True).start()

    def endpoint(self, proto: str) -> str:
        return f"{proto}/127.0.0.1:{self.port}"

    def _accept(self) -> None:
        while not self._closed:
            try:
                client, _ = self._sock.accept()
            except OSError:
                return
            try:
                server = socket.create_connection(self.target, timeout=5)
            except OSError:
                client.close()
                continue
            server.settimeout(None)
            self._conns += [client, server]
            threading.Thread(target=self._pump, args=(client, server, self.up, False),
                             daemon=True).start()
            threading.Thread(target=self._pump, args=(server, client, self.down, True),
                             daemon=True).start()

    def _tamper(self, buf: bytearray) -> int:
        """Alter ``buf`` in place if due; how many bytes of it may be forwarded now."""
        if self.flip == "any":
            if len(buf) >= 1000 and not self.flipped_any:
                buf[len(buf) // 2] ^= 0x01
                self.flipped_any = True
            return len(buf)
        at = buf.find(b"MDSP")
        while at >= 0:
            if len(buf) < at + setpoints.HEADER_SIZE + setpoints.RECORD_SIZE:
                return at  # keep the incomplete chunk until the rest arrives
            first_seq = struct.unpack_from("<Q", buf, at + 8)[0]
            if first_seq >= self.min_seq:
                rec = slice(at + setpoints.HEADER_SIZE, at + setpoints.HEADER_SIZE + setpoints.RECORD_SIZE)
                before = bytes(buf[rec])
                buf[at + FLIP_OFFSET] ^= 0x01
                self.flipped = (first_seq, before, bytes(buf[rec]))
                return len(buf)
            at = buf.find(b"MDSP", at + 4)
        return max(0, len(buf) - 3)  # a magic may straddle two reads

    def _pump(self, src: socket.socket, dst: socket.socket, capture: bytearray,
              downstream: bool) -> None:
        held = bytearray()
        try:
            while True:
                data = src.recv(65536)
                if not data:
                    break
                with self._lock:
                    capture += data
                held += data
                n = len(held)
                if downstream and self.flip and self.armed.is_set() and not (
                        self.flipped or self.flipped_any):
                    n = self._tamper(held)
                dst.sendall(held[:n])
                del held[:n]
        except OSError:
            pass
        finally:
            for s in (src, dst):
                try:
                    s.shutdown(socket.SHUT_RDWR)
                except OSError:
                    pass

    def capture(self) -> bytes:
        with self._lock:
            return bytes(self.up) + b"\0" * 64 + bytes(self.down)

    def close(self) -> None:
        self._closed = True
        self._sock.close()
        for s in self._conns:
            s.close()


class CommandLog(SimulatedImpedanceRobot):
    """The simulated robot, keeping every pose it is commanded (the oracle of what it did)."""

    def __init__(self) -> None:
        super().__init__()
        self.commanded: list[np.ndarray] = []
        self.times: list[float] = []

    def command(self, t, pose) -> None:
        self.commanded.append(np.array(pose.position, dtype=float))
        self.times.append(float(t))
        super().command(t, pose)


def _off_path(points: np.ndarray, path: np.ndarray) -> np.ndarray:
    """Distance of each point to the polyline ``path`` (the bridge interpolates linearly
    between consecutive set-points, so whatever it plays from them lies on it)."""
    a, b = path[:-1], path[1:]
    ab = b - a
    t = np.einsum("pij,ij->pi", points[:, None, :] - a[None], ab) / np.maximum(
        np.einsum("ij,ij->i", ab, ab), 1e-300)
    nearest = a[None] + np.clip(t, 0.0, 1.0)[..., None] * ab[None]
    return np.linalg.norm(points[:, None, :] - nearest, axis=2).min(axis=1)


def _sent_path(capture: bytes) -> dict[int, np.ndarray]:
    """seq -> position of every set-point decoded from a plain capture."""
    return {int(r["seq"]): np.array(r["position"]) for c in _chunks(capture)
            for r in c.records}


def _path(by_seq: dict[int, np.ndarray]) -> np.ndarray:
    return np.array([by_seq[k] for k in sorted(by_seq)])


@pytest.fixture(scope="module")
def deployment(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("tls")
    dep = tmp / "zenoh"
    acl.write_deployment(dep, acl.default_identities(bridges=["robot1"], example=True),
                         example=True)
    return dep


@pytest.fixture(scope="module")
def server(deployment, tmp_path_factory):
    """One standalone server listening on tls/ and tcp/ (loopback); yields
    ``(tls_port, tcp_port, operator client, skill id, recording dir)``."""
    tmp = tmp_path_factory.mktemp("tls-server")
    tls_port, tcp_port = free_port(), free_port()
    log = open(tmp / "server.log", "w")
    proc = start_server_process(None, tmp / "skills.sqlite", "tls-srv", [MESH], log=log, extra=[
        "--listen", f"tls/127.0.0.1:{tls_port}", "--listen", f"tcp/127.0.0.1:{tcp_port}",
        "--zenoh-config", str(deployment / "server-standalone.json5"),
        "--record-dir", str(tmp / "rec")])
    try:
        with Client([f"tls/127.0.0.1:{tls_port}"], config_file=str(deployment / "operator.json5"),
                    timeout=60.0) as op:
            wait_for_server(op, "tls-srv", proc, timeout=120)
            skill = op.fit(MESH, name="tls", amplitude=0.2)["skill"]["id"]  # 0.9 m/s
            yield tls_port, tcp_port, op, skill, tmp / "rec"
    finally:
        assert stop_server_process(proc) == 0, (tmp / "server.log").read_text()
        log.close()


def _stream_through(proxy: Proxy, proto: str, deployment: Path, op: Client, skill: str,
                    duration: float, arm_after: float | None = None, prebuffer: float = 0.2):
    """A bridge (robot1, zenoh client) through ``proxy``; the operator streams ``duration``
    s to it; the proxy is armed ``arm_after`` s after the start. Returns (report, robot)."""
    conf = make_config(mode="client", connect=[proxy.endpoint(proto)], listen=[],
                       config_file=deployment / "bridge-robot1.json5",
                       extra={"transport/link/tx/lease": 1000})
    robot, ready, out = CommandLog(), threading.Event(), {}
    # the 4 m plane's figure-8; start_timeout: the first plan of a loaded machine
    cfg = BridgeConfig(start_timeout=30.0, max_speed=6.0, prebuffer=prebuffer,
                       realtime_priority=10)  # SCHED_FIFO where granted, as in Docker

    def follow():
        out["report"] = run_bridge(conf, "robot1", robot, config=cfg,
                                   mesh=surfaces.builtin(MESH), ready=ready, timeout=60.0)

    th = threading.Thread(target=follow)
    th.start()
    try:
        assert ready.wait(30), "the bridge did not subscribe"
        time.sleep(0.3)
        op.start_stream(MESH, skill, stream_id="robot1", duration=duration, delay_s=0.05)
        if arm_after is not None:
            time.sleep(arm_after)
            proxy.armed.set()
    finally:
        th.join(90)
    assert not th.is_alive(), "the bridge did not end"
    return out["report"], robot


def _chunks(capture: bytes) -> list[setpoints.SetpointChunk]:
    """Every complete set-point chunk in a plain capture (the TCP run's own oracle)."""
    out, at = [], capture.find(b"MDSP")
    while at >= 0:
        count = struct.unpack_from("<I", capture, at + 16)[0]
        end = at + setpoints.HEADER_SIZE + count * setpoints.RECORD_SIZE
        try:
            out.append(setpoints.decode_chunk(capture[at:end]))
        except Exception:
            pass  # a chunk split by zenoh's framing (fragments): the others suffice
        at = capture.find(b"MDSP", at + 4)
    return out


def test_capture_over_tcp_holds_the_stream_and_over_tls_nothing_of_it(deployment, server):
    tls_port, tcp_port, op, skill, _ = server
    seen = {}
    for proto, port in (("tcp", tcp_port), ("tls", tls_port)):
        proxy = Proxy(port)
        try:
            report, _ = _stream_through(proxy, proto, deployment, op, skill, duration=0.5)
        finally:
            proxy.close()
        # (what the wire carried matters here, not the play-out: the whole stream arrived)
        assert report.received == 501 and report.rejected_total == 0, (proto, report.message)
        seen[proto] = proxy.capture()
    plain, secret = seen["tcp"], seen["tls"]
    chunks = _chunks(plain)
    records = [c.records[i].tobytes() for c in chunks for i in range(len(c.records))]
    # the plain link shows everything: key expressions, the robot's id, the records
    for needle in (keys.setpoints_key("robot1").encode(), b"meshdmp/v1", b"robot1", b"MDSP"):
        assert needle in plain, needle
    assert len(records) >= 400, len(records)  # of the 501 sent (fragments aside)
    # over TLS: none of it (the stream is the same plan: deterministic records)
    assert len(secret) > 501 * setpoints.RECORD_SIZE  # the stream did cross this link
    for needle in (b"meshdmp", b"robot1", b"MDSP", b"setpoints", b"stream"):
        assert needle not in secret, needle
    positions = {r[24:48] for r in records}
    assert not any(r in secret for r in records)
    assert not any(p in secret for p in positions)


def test_one_flipped_byte_over_tcp_is_played_by_the_bridge(deployment, server):
    """The reason for this issue, shown once: a plausible alteration goes through."""
    _, tcp_port, op, skill, _ = server
    proxy = Proxy(tcp_port, flip="setpoint", min_seq=200)
    try:
        report, robot = _stream_through(proxy, "tcp", deployment, op, skill, duration=0.5,
                                        arm_after=0.0)
    finally:
        proxy.close()
    assert proxy.flipped is not None, "no set-point chunk crossed the proxy"
    seq, before, after = proxy.flipped
    original = np.frombuffer(before, setpoints.SETPOINT_DTYPE)[0]["position"]
    altered = np.frombuffer(after, setpoints.SETPOINT_DTYPE)[0]["position"]
    assert 0 < np.linalg.norm(altered - original) < 1e-3  # plausible: micrometres to 1 mm
    assert report.outcome == "completed" and report.rejected_total == 0, report.message
    sent = _sent_path(proxy.capture())  # recorded before the flip: what the server sent
    assert seq in sent and np.array_equal(sent[seq], original)
    assert len(sent) >= 400
    around = range(seq - 5, seq + 6)
    assert all(k in sent for k in around), "the records around the flipped one"
    local_sent = np.array([sent[k] for k in around])
    local_received = np.array([altered if k == seq else sent[k] for k in around])
    commanded = np.array(robot.commanded)
    near = commanded[np.linalg.norm(commanded - original, axis=1) < 2e-3]  # +-2 set-points
    assert len(near) >= 2
    step = np.linalg.norm(altered - original)
    # the poses commanded there lie on the path through the altered set-point, not on the
    # path the server sent
    assert _off_path(near, local_received).max() < 1e-9
    assert _off_path(near, local_sent).max() > 0.3 * step, step


def _recorded_setpoints(rec_dir: Path, before: set[Path]) -> np.ndarray:
    """Positions of the set-points the server sent in its newest stream recording (the
    server's own record: JSON floats, exact)."""
    from meshdmp.protocol.recording import read_recording

    deadline = time.monotonic() + 20
    while True:
        new = sorted(set(rec_dir.glob("stream-robot1-*.mcap")) - before)
        if new or time.monotonic() > deadline:
            break
        time.sleep(0.1)
    assert new, "the server recorded no stream"
    rec = read_recording(new[-1])
    return np.array([[m["pose"]["position"][k] for k in "xyz"]
                     for _, m in rec.decoded("/setpoints")])


def test_one_flipped_byte_over_tls_breaks_the_link_and_the_bridge_stops(deployment, server):
    tls_port, _, op, skill, rec_dir = server
    proxy = Proxy(tls_port, flip="any")
    before = set(rec_dir.glob("stream-robot1-*.mcap"))
    try:
        # 0.2 s of set-points buffered (every run here: this loaded machine's jitter): the
        # link's loss (the server's token gone) is noticed before the buffer could run dry
        # (else the stop says "underrun": as safe, less clear)
        report, robot = _stream_through(proxy, "tls", deployment, op, skill, duration=1.5,
                                        arm_after=0.5)
        op.stop_stream("robot1")  # still streaming to nobody: the bridge's link is gone
    finally:
        proxy.close()
    assert proxy.flipped_any, "nothing was flipped"
    assert report.outcome == "source_lost", (report.outcome, report.message)
    assert "disappeared" in report.message
    assert report.stop_duration is not None and report.stop_duration > 0
    sent = _recorded_setpoints(rec_dir, before)
    assert len(sent) > report.received
    commanded, times = np.array(robot.commanded), np.array(robot.times)
    played = commanded[times < report.fault_at]
    assert len(played) > 100
    # every pose commanded before the fault lies on the path of the set-points sent
    assert _off_path(played, sent).max() < 1e-9
    # the stop: on the surface (the plane z = 0), at rest at its end
    mesh = surfaces.builtin(MESH)
    assert max(mesh.distance_within(p, 1.0) for p in commanded[times >= report.fault_at]) \
        < 1e-6
    assert np.linalg.norm(commanded[-1] - commanded[-2]) < 1e-6


def _tls_only(path: Path, out: Path, **tls_changes) -> Path:
    """A copy of a generated config without user/password, its TLS section changed."""
    conf = json.loads("".join(ln for ln in path.read_text().splitlines(keepends=True)
                              if not ln.startswith("//")))
    t = conf["transport"]["link"]["tls"]
    for k, v in tls_changes.items():
        if v is None:
            t.pop(k, None)
        else:
            t[k] = v
    out.write_text(json.dumps(conf))
    return out


def test_no_certificate_or_another_cas_is_refused_at_the_transport(deployment, server,
                                                                   tmp_path):
    tls_port = server[0]
    ep = f"tls/127.0.0.1:{tls_port}"
    operator = deployment / "operator.json5"
    half = _tls_only(operator, tmp_path / "half.json5", connect_certificate=None,
                     connect_private_key=None)
    no_cert = _tls_only(operator, tmp_path / "no-cert.json5", connect_certificate=None,
                        connect_private_key=None, enable_mtls=False)
    other = tmp_path / "other"
    certificates.write_certificates(other, ["operator"])
    foreign = _tls_only(operator, tmp_path / "foreign.json5",
                        connect_certificate=str(other / "operator.pem"),
                        connect_private_key=str(other / "operator-key.pem"),
                        root_ca_certificate=str(other / "ca.pem"))
    foreign_client = _tls_only(operator, tmp_path / "foreign-client.json5",
                               connect_certificate=str(other / "operator.pem"),
                               connect_private_key=str(other / "operator-key.pem"))
    with pytest.raises(ConfigError, match="enable_mtls .* needs .*connect_certificate"):
        Client([ep], config_file=str(half), mode="client")  # caught before opening
    # client mode: the link never comes up, and the error says which peer refused what
    with pytest.raises(MeshDMPError, match=f"peer at {ep} requires a client certificate"):
        Client([ep], config_file=str(no_cert), mode="client")
    with pytest.raises(MeshDMPError, match=f"peer at {ep} presents a certificate"):
        Client([ep], config_file=str(foreign), mode="client")
    # a certificate of another CA, trusting ours: caught before opening, naming both files
    with pytest.raises(ConfigError, match=r"other/operator\.pem .* is not signed by the CA"):
        Client([ep], config_file=str(foreign_client), mode="client")
    # ... and refused by the server's TLS when a session opens past that check (as a
    # foreign program would): no link, and the diagnosis names the peer and our file
    import zenoh

    conf = make_config(mode="client", connect=[ep], listen=[], config_file=foreign_client)
    with pytest.raises(Exception, match="Unable to connect"):
        zenoh.open(conf)
    (problem,) = tls.diagnose(conf, [ep])
    assert f"peer at {ep} refused this session's certificate {other}/operator.pem" in problem
    # peer mode opens, gets nothing, and the error says why instead of only "no reply"
    with Client([ep], config_file=str(no_cert), timeout=2.0) as c:
        with pytest.raises(NoServerError, match="requires a client certificate"):
            c.meshes()


def test_valid_certificate_wrong_password_is_refused_as_before(deployment, server, tmp_path):
    ep = f"tls/127.0.0.1:{server[0]}"
    wrong = tmp_path / "wrong.json5"
    wrong.write_text((deployment / "operator.json5").read_text()
                     .replace("change-me-operator", "guess"))
    with pytest.raises(MeshDMPError, match="user and password"):
        Client([ep], config_file=str(wrong), mode="client")
    with Client([ep], config_file=str(wrong), timeout=2.0) as c:  # a peer: nothing through
        with pytest.raises(NoServerError, match="access control refuses this session"):
            c.meshes()


# -- start-up checks of the files (no session needed) -------------------------------------

def _conf(listen=(), connect=(), **t):
    return make_config(mode="peer", listen=list(listen), connect=list(connect),
                       extra={f"transport/link/tls/{k}": v for k, v in t.items()})


def _files(tmp: Path, name="operator", **cert_kw):
    d = tmp / "tls"
    d.mkdir(exist_ok=True)
    if not (d / "ca.pem").exists():
        ca, ca_key = certificates.make_ca()
        (d / "ca.pem").write_bytes(ca)
        (d / "ca-key.pem").write_bytes(ca_key)
    cert, key = certificates.make_certificate(name, (d / "ca.pem").read_bytes(),
                                              (d / "ca-key.pem").read_bytes(), **cert_kw)
    (d / f"{name}.pem").write_bytes(cert)
    (d / f"{name}-key.pem").write_bytes(key)
    return {"root_ca_certificate": str(d / "ca.pem"), "enable_mtls": True,
            "connect_certificate": str(d / f"{name}.pem"),
            "connect_private_key": str(d / f"{name}-key.pem")}


def test_certificate_files_are_checked_before_a_session_opens(tmp_path):
    ep = ["tls/127.0.0.1:7447"]
    good = _files(tmp_path)
    assert tls.check_tls_files(_conf(connect=ep, **good)) == []
    assert tls.check_tls_files(_conf(connect=["tcp/127.0.0.1:7447"], **{})) == []  # no TLS
    old = dt.datetime.now(dt.timezone.utc) - dt.timedelta(days=30)
    expired = _files(tmp_path, "old", not_before=old, days=2)
    with pytest.raises(ConfigError, match=r"old\.pem .*connect_certificate, CN=old\) expired "
                                          r"on .*renew-certificates"):
        open_session(_conf(connect=ep, **expired))
    soon = _files(tmp_path, "soon", days=3)
    warnings = tls.check_tls_files(_conf(connect=ep, **soon))
    assert len(warnings) == 1 and "soon.pem" in warnings[0] and "expires on" in warnings[0]
    other = tmp_path / "other"
    certificates.write_certificates(other, ["operator"])
    with pytest.raises(ConfigError, match=r"other/operator\.pem .* is not signed by the CA "
                                          rf"{tmp_path}/tls/ca\.pem"):
        tls.check_tls_files(_conf(connect=ep, **{**good,
                                                 "connect_certificate": str(other / "operator.pem"),
                                                 "connect_private_key": str(other / "operator-key.pem")}))
    with pytest.raises(ConfigError, match=r"private key .*other/operator-key\.pem .* does not "
                                          r"belong to the certificate"):
        tls.check_tls_files(_conf(connect=ep, **{**good, "connect_private_key":
                                                 str(other / "operator-key.pem")}))
    with pytest.raises(ConfigError, match=r"cannot read the TLS file .*missing\.pem "
                                          r"\(transport/link/tls/root_ca_certificate\)"):
        tls.check_tls_files(_conf(connect=ep, **{**good, "root_ca_certificate":
                                                 str(tmp_path / "missing.pem")}))
    with pytest.raises(ConfigError, match="listen_certificate"):
        tls.check_tls_files(_conf(listen=ep, **good))


def test_a_peer_with_an_expired_certificate_is_named(tmp_path):
    """A listener whose certificate has expired (opened past our check, as a foreign peer
    would be): the client's error names the peer and says the certificate expired."""
    import zenoh

    d = tmp_path / "tls"
    certificates.write_certificates(d, ["operator"], listeners=["router"])
    old = dt.datetime.now(dt.timezone.utc) - dt.timedelta(days=30)
    cert, key = certificates.make_certificate(
        "router", (d / "ca.pem").read_bytes(), (d / "ca-key.pem").read_bytes(),
        hosts=certificates.LOOPBACK_NAMES, not_before=old, days=2)
    (d / "router.pem").write_bytes(cert)
    (d / "router-key.pem").write_bytes(key)
    ep = f"tls/127.0.0.1:{free_port()}"
    listener = zenoh.open(make_config(mode="router", listen=[ep], extra={
        "transport/link/tls/root_ca_certificate": str(d / "ca.pem"),
        "transport/link/tls/listen_certificate": str(d / "router.pem"),
        "transport/link/tls/listen_private_key": str(d / "router-key.pem"),
        "transport/link/tls/enable_mtls": True}))
    try:
        t = _files(tmp_path)  # the operator's, of the same CA
        with pytest.raises(MeshDMPError, match=rf"peer at {ep} presents a certificate .*"
                                               "expired"):
            open_session(make_config(mode="client", connect=[ep], listen=[], extra={
                f"transport/link/tls/{k}": v for k, v in t.items()}))
    finally:
        listener.close()


def test_the_generator_writes_a_ca_and_one_certificate_per_identity(tmp_path):
    from cryptography import x509

    assert acl.main([str(tmp_path), "--bridge", "robot1", "--bridge", "robot2",
                     "--host", "cell-pc.local"]) == 0
    d = tmp_path / "tls"
    names = ["router", "server", "admin", "operator", "planner", "robot1", "robot2"]
    assert sorted(p.name for p in d.iterdir()) == sorted(
        ["ca.pem", "ca-key.pem", *(f"{n}.pem" for n in names), *(f"{n}-key.pem" for n in names)])
    for p in d.iterdir():  # private keys: their owner only; certificates are public
        assert p.stat().st_mode & 0o777 == (0o600 if p.name.endswith("-key.pem") else 0o644), p
    ca = x509.load_pem_x509_certificate((d / "ca.pem").read_bytes())
    for n in names:
        cert = x509.load_pem_x509_certificate((d / f"{n}.pem").read_bytes())
        cert.verify_directly_issued_by(ca)  # raises if not
        san = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
        dns = set(san.get_values_for_type(x509.DNSName))
        ips = {str(a) for a in san.get_values_for_type(x509.IPAddress)}
        if n in ("router", "server"):  # listeners: the names clients connect by
            assert {n, "localhost", "cell-pc.local"} <= dns and {"127.0.0.1", "::1"} <= ips
        else:
            assert dns == {n} and not ips
    # every config names its own identity's files, and they pass the start-up check
    for cfg, ident, listener in (("router", "router", "router"), ("server", "planner", None),
                                 ("server-standalone", "planner", "server"),
                                 ("operator", "operator", None), ("bridge-robot2", "robot2", None)):
        conf = make_config(config_file=tmp_path / f"{cfg}.json5", mode="peer",
                           listen=["tls/127.0.0.1:1"] if listener else [],
                           connect=["tls/127.0.0.1:2"])
        t = tls.tls_settings(conf)
        assert t["connect_certificate"] == f"{d}/{ident}.pem" and t["enable_mtls"] is True
        assert t["verify_name_on_connect"] is True and t["root_ca_certificate"] == f"{d}/ca.pem"
        assert t.get("listen_certificate") == (f"{d}/{listener}.pem" if listener else None)
        assert tls.check_tls_files(conf) == []
        assert json.loads(conf.get_json("transport/auth/usrpwd/user")) in (ident, None)
    # a second run keeps the CA and the certificates; --renew-certificates re-issues them
    before = {p.name: p.read_bytes() for p in d.iterdir()}
    acl.main([str(tmp_path), "--keep-passwords", "--bridge", "robot1", "--bridge", "robot2"])
    assert {p.name: p.read_bytes() for p in d.iterdir()} == before
    acl.main([str(tmp_path), "--keep-passwords", "--renew-certificates", "--bridge", "robot1"])
    assert (d / "ca.pem").read_bytes() == before["ca.pem"]
    assert (d / "robot1.pem").read_bytes() != before["robot1.pem"]
