"""`meshdmp serve` and `meshdmp router` without access control: they refuse to listen
beyond loopback unless ``--insecure``, before opening anything, and say on loopback that
access control is off (apps/serve.py ``check_access_control``). Without TLS the
server, router, bridge and page refuse plain links off loopback the same way
(meshdmp/protocol/zconfig.py ``check_link_security``).

Nothing here listens on a non-loopback interface: the refused endpoints are checked from
the zenoh configuration alone, and the end-to-end refusals use 192.0.2.1 (TEST-NET-1,
assigned to no interface), which could not be bound even if the check were missing.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from meshdmp.protocol.zconfig import make_config
from meshdmp.errors import ConfigError
from meshdmp.apps.serve import check_access_control
from meshdmp.protocol.zconfig import check_link_security, is_loopback
from meshdmp.server.process import free_port

ROOT = Path(__file__).resolve().parents[2]
STANDALONE = ROOT / "docker" / "zenoh" / "server-standalone.json5"
OFF = "access control is off"


@pytest.mark.parametrize("endpoint, loopback", [
    ("tcp/127.0.0.1:7447", True), ("tcp/127.1.2.3:7447", True), ("tcp/[::1]:7447", True),
    ("tcp/localhost:7447", True), ("udp/127.0.0.1:7447", True),
    ("tcp/127.0.0.1:7447#iface=lo", True), ("unixsock-stream//tmp/meshdmp.sock", True),
    ("tcp/0.0.0.0:7447", False), ("tcp/[::]:7447", False), ("tcp/192.168.1.20:7447", False),
    ("tls/robot-cell.example.com:7447", False), ("quic/10.0.0.1:7447", False),
    ("garbage", False),
])
def test_loopback_endpoints(endpoint, loopback):
    assert is_loopback(endpoint) is loopback


def test_non_loopback_without_access_control_is_refused_and_says_what_to_do():
    conf = make_config(mode="peer", listen=["tcp/127.0.0.1:7447", "tcp/0.0.0.0:7447"])
    for command, file in (("serve", "server-standalone.json5"), ("router", "router.json5")):
        with pytest.raises(ConfigError) as e:
            check_access_control(conf, command, insecure=False)
        text = str(e.value)
        assert "refusing to listen on tcp/0.0.0.0:7447 without access control" in text
        assert "tcp/127.0.0.1" not in text.split(" without")[0]  # names the exposed one only
        assert "python -m meshdmp.server.acl DIR" in text and file in text
        assert "--insecure" in text
    warning = check_access_control(conf, "serve", insecure=True)
    assert OFF in warning and "tcp/0.0.0.0:7447" in warning and "--insecure" in warning


def test_loopback_access_control_on_or_listening_nowhere():
    loopback = check_access_control(make_config(mode="peer", listen=["tcp/127.0.0.1:7447"]),
                                    "serve", insecure=False)
    assert loopback.startswith("meshdmp serve: ") and OFF in loopback
    assert "\n" not in loopback  # one line
    with_acl = make_config(mode="peer", listen=["tcp/0.0.0.0:7447"], config_file=STANDALONE)
    assert check_access_control(with_acl, "serve", insecure=False) is None
    behind_router = make_config(mode="client", listen=[], connect=["tcp/10.0.0.1:7447"])
    assert check_access_control(behind_router, "serve", insecure=False) is None
    assert check_access_control(make_config(mode="peer", listen=[]), "serve",
                                insecure=False) is None


def _run(args: list[str], timeout: float = 60.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "meshdmp.apps.cli", *args], capture_output=True,
                          text=True, timeout=timeout)


def test_plain_links_off_loopback_are_refused_and_say_why():
    plain = "set-points travel unencrypted and unauthenticated"
    for listen, connect in ((["tcp/0.0.0.0:7447"], []), ([], ["tcp/10.0.0.1:7447"]),
                            ([], ["udp/192.168.1.2:7447"])):
        conf = make_config(mode="peer", listen=listen, connect=connect)
        with pytest.raises(ConfigError) as e:
            check_link_security(conf, "bridge", insecure=False)
        text = str(e.value)
        assert (listen + connect)[0] in text and "unencrypted and unauthenticated" in text
        assert "alter" in text and "tls/" in text and "--insecure" in text
        warning = check_link_security(conf, "bridge", insecure=True)
        assert warning.startswith("meshdmp bridge: WARNING") and plain in warning
    for ok in (make_config(mode="peer", listen=["tcp/127.0.0.1:7447"], connect=["tcp/[::1]:1"]),
               make_config(mode="client", listen=[], connect=["tls/10.0.0.1:7447"]),
               make_config(mode="peer", listen=["tls/0.0.0.0:7447", "quic/0.0.0.0:7448"])):
        assert check_link_security(ok, "serve", insecure=False) is None  # loopback as today


def test_serve_router_bridge_and_page_refuse_before_opening_anything(tmp_path):
    port = free_port()
    db = tmp_path / "skills.sqlite"
    serve = _run(["serve", "--mesh", "plane", "--listen", f"tcp/192.0.2.1:{port}", "--db",
                  str(db)])
    assert serve.returncode == 1, serve.stderr
    assert f"refusing plain links off this machine (tcp/192.0.2.1:{port})" in serve.stderr
    assert "starting" not in serve.stderr and not db.exists()  # no server was started
    # TLS but no access control: the access-control refusal
    serve = _run(["serve", "--mesh", "plane", "--listen", f"tls/192.0.2.1:{port}", "--db",
                  str(db)])
    assert serve.returncode == 1, serve.stderr
    assert f"refusing to listen on tls/192.0.2.1:{port} without access control" in serve.stderr
    assert not db.exists()
    for cmd in (["router", "--listen", f"tcp/192.0.2.1:{port}"],
                ["bridge", "robot1", "--connect", f"tcp/192.0.2.1:{port}"],
                ["gui", "--connect", f"tcp/192.0.2.1:{port}", "--port", str(free_port())]):
        out = _run(cmd)
        assert out.returncode == 1, (cmd, out.stderr)
        assert "refusing plain links off this machine" in out.stderr, (cmd, out.stderr)
        assert "ready" not in out.stderr and "waiting" not in out.stdout, cmd


def test_router_on_loopback_says_access_control_is_off(tmp_path):
    ep = f"tcp/127.0.0.1:{free_port()}"
    log_path = tmp_path / "router.log"
    with open(log_path, "w") as log:
        proc = subprocess.Popen([sys.executable, "-m", "meshdmp.apps.cli", "router", "--listen", ep],
                                stderr=log, start_new_session=True)
    try:
        deadline = time.monotonic() + 60.0
        while "ready" not in log_path.read_text() and proc.poll() is None:
            assert time.monotonic() < deadline, "the router did not come up"
            time.sleep(0.05)
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(20)
    lines = log_path.read_text().splitlines()
    assert OFF in lines[0] and lines[0].startswith("meshdmp router: ")
    assert lines[1].startswith(f"meshdmp router: ready on {ep}")
    assert sum(OFF in line for line in lines) == 1
