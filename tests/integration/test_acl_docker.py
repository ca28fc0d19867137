"""docker/: the compose files and the Dockerfile, checked without a Docker engine: their
structure, and the compose services' own commands run here as local processes (hostnames
and container paths mapped to 127.0.0.1 and a temporary folder), with the shipped
access-control files, end to end: operator fits and streams, the bridge follows its stream
and records it, the operator is refused the admin keys.  The same in real containers is
`make docker-check` (docker/check.sh; needs an engine, not part of `make test`).
"""

from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from meshdmp.client.client import Client
from meshdmp.errors import NoServerError
from meshdmp.protocol.recording import read_recording
from meshdmp.server.process import free_port, stop_server_process, wait_for_server
from meshdmp.protocol.recording_check import foxglove_errors

yaml = pytest.importorskip("yaml", reason="PyYAML (a dev dependency) reads compose.yaml")

ROOT = Path(__file__).resolve().parents[2]
DOCKER = ROOT / "docker"
ZENOH_IN_CONTAINER = "/etc/meshdmp/zenoh/"
DATA_IN_CONTAINER = "/var/lib/meshdmp"
#: where compose takes the deployment from (docker/check.sh points it at a fresh one)
ZDIR = "${MESHDMP_ZENOH_DIR:-./zenoh}"


@pytest.fixture(scope="module")
def compose() -> dict:
    return yaml.safe_load((DOCKER / "compose.yaml").read_text())


def _mounts(service: dict) -> dict[str, str]:
    """container path -> host path (relative to docker/) of a service's bind mounts."""
    out = {}
    for v in service.get("volumes", []):  # SRC:DST[:ro]; SRC may hold ${VAR:-default}
        src, dst = re.fullmatch(r"(.+?):(/[^:]*)(?::ro|:rw)?", v).groups()
        out[dst] = src
    return out


def _argv(service: dict) -> list[str]:
    """The command line a service runs (entrypoint + command, as the image's would)."""
    entry = service.get("entrypoint", ["meshdmp"])
    cmd = service["command"]
    if entry == ["sh", "-c"]:
        return shlex.split(cmd[0].replace("$$", "$"))
    return [*entry, *cmd]


def test_compose_services_network_and_credentials(compose):
    services = compose["services"]
    assert sorted(services) == ["bridge", "gui", "postgres", "router", "server", "server2"]
    for name, s in services.items():
        for dst, src in _mounts(s).items():  # every mounted file is shipped
            if src.startswith("./"):
                assert (DOCKER / src).is_file(), (name, src)
    pg = services["postgres"]  # the skill store's own image, on the same base
    services = {n: s for n, s in services.items() if n != "postgres"}
    assert pg["build"] == {"context": "./postgres", "dockerfile": "Dockerfile"}
    assert pg["image"] == "meshdmp-postgres:latest" and pg["networks"] == ["meshdmp"]
    assert "ports" not in pg and "healthcheck" in pg
    for name, s in services.items():
        assert s["build"] == {"context": "..", "dockerfile": "docker/Dockerfile"}
        assert s["image"] == "meshdmp:latest" and s["restart"] == "unless-stopped"
        assert "ulimits" not in s, name  # they are in compose.rt.yaml: hosts may refuse them
        for dst, src in _mounts(s).items():  # every mounted file is shipped (certificates:
            if src.startswith(ZDIR) and "/tls/" not in src:  # written per deployment)
                assert (DOCKER / src.replace(ZDIR, "zenoh")).is_file(), (name, src)
    # server and bridge only on the internal network (no route out); the router and the
    # page also on "edge", the only ones reachable from the host, and only on its loopback
    assert compose["networks"]["meshdmp"] == {"internal": True} and "edge" in compose["networks"]
    assert services["server"]["networks"] == services["bridge"]["networks"] == ["meshdmp"]
    assert services["server2"]["networks"] == ["meshdmp"]
    assert services["router"]["networks"] == services["gui"]["networks"] == ["meshdmp", "edge"]
    assert services["router"]["ports"] == ["127.0.0.1:${MESHDMP_PORT:-7447}:7447"]
    assert services["gui"]["ports"] == ["127.0.0.1:${MESHDMP_GUI_PORT:-8080}:8080"]  # the page
    assert not any("ports" in services[n] for n in ("server", "server2", "bridge"))
    # each container holds only its own credentials; the dictionary only the router
    zenoh_files = {n: sorted(src for dst, src in _mounts(s).items()
                             if dst.startswith(ZENOH_IN_CONTAINER))
                   for n, s in services.items()}
    def own(config: str, identity: str, *more: str) -> list[str]:  # + CA, certificate, key
        return sorted(f"{ZDIR}/{f}" for f in (config, *more, "tls/ca.pem", f"tls/{identity}.pem",
                                              f"tls/{identity}-key.pem"))

    assert zenoh_files == {"router": own("router.json5", "router", "users.txt"),
                           "server": own("server.json5", "planner"),
                           "server2": own("server.json5", "planner"),
                           "bridge": own("bridge-robot1.json5", "robot1"),
                           "gui": own("operator.json5", "operator")}
    # every link is TLS: the router listens on tls/ only, everyone connects over tls/
    for name, s in services.items():
        argv = " ".join(_argv(s))
        assert "tcp/" not in argv and "--insecure" not in argv, name
    assert "tls/0.0.0.0:7447" in _argv(services["router"])
    server, bridge = _argv(services["server"]), _argv(services["bridge"])
    assert server[:2] == ["meshdmp", "serve"] and "tls/router:7447" in server
    assert server[server.index("--zenoh-config") + 1] == ZENOH_IN_CONTAINER + "server.json5"
    assert bridge[:3] == ["exec", "meshdmp", "bridge"] and bridge[3] == "robot1"
    assert _argv(services["router"])[:2] == ["meshdmp", "router"]
    gui = _argv(services["gui"])
    assert gui[:2] == ["meshdmp", "gui"] and "tls/router:7447" in gui
    assert gui[gui.index("--zenoh-config") + 1] == ZENOH_IN_CONTAINER + "operator.json5"


def test_compose_servers_share_one_postgresql_store(compose):
    """Both servers read docker/planner.toml: the PostgreSQL container, the password from a
    mounted file (never in the command or the config), TLS required."""
    import tomllib

    conf = tomllib.loads((DOCKER / "planner.toml").read_text())
    assert conf["server"]["skills_db"] == "postgresql://meshdmp@postgres/meshdmp"
    assert conf["database"]["sslmode"] == "require"
    services = compose["services"]
    for name in ("server", "server2"):
        argv, mounts = _argv(services[name]), _mounts(services[name])
        assert argv[argv.index("--config") + 1] == "/etc/meshdmp/planner.toml"
        assert "--db" not in argv
        assert mounts["/etc/meshdmp/planner.toml"] == "./planner.toml"
        assert mounts[conf["database"]["password_file"]] == "./postgres/password"
        assert services[name]["depends_on"]["postgres"] == {"condition": "service_healthy"}
    pg = _mounts(services["postgres"])
    assert pg["/run/meshdmp/db-password"] == "./postgres/password"
    assert pg["/usr/local/lib/meshdmp/start.sh"] == "./postgres/start.sh"
    lines = [ln.strip() for ln in (DOCKER / "postgres" / "Dockerfile").read_text().splitlines()
             if ln.strip() and not ln.startswith("#")]
    main = (DOCKER / "Dockerfile").read_text().splitlines()
    assert lines[0] in main and lines[0].startswith("ARG BASE_IMAGE=")  # the same base
    assert lines[1] == "FROM ${BASE_IMAGE}" and "postgresql-15" in " ".join(lines)
    assert lines[-1] == 'CMD ["sh", "/usr/local/lib/meshdmp/start.sh"]'
    assert "USER postgres" in lines


def test_compose_rt_override(compose):
    """The real-time limits: an override for server and bridge, which ask for SCHED_FIFO."""
    rt = yaml.safe_load((DOCKER / "compose.rt.yaml").read_text())
    assert rt == {"services": {"server": {"ulimits": {"rtprio": 95}},
                               "bridge": {"ulimits": {"rtprio": 95}}}}
    bridge = _argv(compose["services"]["bridge"])
    assert int(bridge[bridge.index("--realtime-priority") + 1]) > 0
    # the server's streamer asks by default (ServerConfig.realtime_priority)
    assert "--realtime-priority" not in _argv(compose["services"]["server"])


def test_dockerfile():
    text = (DOCKER / "Dockerfile").read_text()
    lines = [ln.strip() for ln in text.splitlines() if ln.strip() and not ln.startswith("#")]
    assert lines[0] == "ARG BASE_IMAGE=python:3.11-slim"
    assert [ln for ln in lines if ln.startswith("FROM ")] == ["FROM ${BASE_IMAGE} AS build",
                                                              "FROM ${BASE_IMAGE}"]
    # offline: only the wheelhouse; the venv is built in the first stage, copied to the image
    assert "ARG OFFLINE=0" in lines and "--no-index" in text
    assert "pip install \"$@\" --find-links /wheelhouse ." in text
    assert "COPY --from=build /opt/meshdmp /opt/meshdmp" in lines
    for ln in lines:
        if ln.startswith("COPY ") and "--from=" not in ln:
            for src in ln.split()[1:-1]:
                assert (ROOT / src).exists(), src
    assert 'ENTRYPOINT ["meshdmp"]' in lines and lines[-1].startswith('CMD ["serve"')
    user = [ln for ln in lines if ln.startswith("USER ")]
    assert user and not user[-1].endswith(" root") and not user[-1].endswith(" 0")
    # no credentials baked into the image: compose mounts each container's own; the
    # build context (.dockerignore: all but what is let in) holds neither docker/zenoh nor
    # docker/base.sh's cache
    assert [ln for ln in lines if ln.startswith(("COPY", "ADD")) and "docker" in ln] == \
        ["COPY docker/wheelhouse/ /wheelhouse/"]
    ignore = [ln.strip() for ln in (ROOT / ".dockerignore").read_text().splitlines()
              if ln.strip() and not ln.startswith("#")]
    assert ignore[0] == "*"
    assert [ln for ln in ignore if ln.startswith("!docker")] == ["!docker/wheelhouse/"]


def test_compose_commands_run_here(compose, tmp_path, postgres):
    """The three services' commands, with ``router`` -> 127.0.0.1:PORT and the container
    paths -> tmp_path, using the shipped docker/zenoh files (container paths mapped) and
    certificates written for them, over mutual TLS, and the skill store of docker/planner.toml
    pointed at the test's PostgreSQL."""
    from meshdmp.server import acl, certificates

    port = free_port()
    etc, data = tmp_path / "etc", tmp_path / "data"
    etc.mkdir()
    for f in (DOCKER / "zenoh").iterdir():
        if f.is_file():
            shutil.copy(f, etc / f.name)
            f_local = etc / f.name
            f_local.write_text(f_local.read_text().replace(ZENOH_IN_CONTAINER, f"{etc}/"))
    users = acl.read_dictionary(etc / "users.txt")
    certificates.write_certificates(etc / "tls", sorted(users))
    # the skill store of docker/planner.toml: the test's PostgreSQL (password file, TLS)
    planner = (DOCKER / "planner.toml").read_text()
    planner = planner.replace("postgresql://meshdmp@postgres/meshdmp",
                              postgres.url(postgres.create_database("compose")))
    (etc / "planner.toml").write_text(planner.replace("/etc/meshdmp/db-password",
                                                      str(postgres.password_file)))

    def local(arg: str) -> str:
        arg = arg.replace("tls/router:7447", f"tls/127.0.0.1:{port}")
        arg = arg.replace("tls/0.0.0.0:7447", f"tls/127.0.0.1:{port}")
        arg = arg.replace("/etc/meshdmp/planner.toml", str(etc / "planner.toml"))
        return arg.replace(ZENOH_IN_CONTAINER, f"{etc}/").replace(DATA_IN_CONTAINER, str(data))

    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}"
                                 f"{os.environ.get('PATH', '')}"}
    log = open(tmp_path / "compose.log", "w")
    procs = {}

    def start(name: str) -> subprocess.Popen:
        service = compose["services"][name]
        if service.get("entrypoint") == ["sh", "-c"]:  # the bridge: a shell line ($$ is $)
            argv = ["sh", "-c", local(service["command"][0].replace("$$", "$"))]
        else:
            argv = [local(a) for a in _argv(service)]
        procs[name] = subprocess.Popen(argv, stdout=log, stderr=log, env=env,
                                       start_new_session=True)
        return procs[name]

    ep = f"tls/127.0.0.1:{port}"
    try:
        start("router")
        server = start("server")
        with Client([ep], config_file=str(etc / "admin.json5"), timeout=60) as admin, \
                Client([ep], config_file=str(etc / "operator.json5"), timeout=60) as op:
            for c in (admin, op):  # each session has seen the server's declarations
                wait_for_server(c, "planner-1", server, timeout=90)
            assert sorted(m["name"] for m in op.meshes()) == ["panel", "plane"]
            skill = op.fit("plane", amplitude=0.2)["skill"]["id"]  # <= 1 m/s: bridge defaults
            bridge = start("bridge")
            deadline = time.monotonic() + 60
            while "bridge: waiting" not in (tmp_path / "compose.log").read_text():
                assert time.monotonic() < deadline and bridge.poll() is None
                time.sleep(0.1)
            time.sleep(1.0)  # it subscribes right after saying so
            # router, server, bridge and pytest share 2 cores here: a 0.3 s lead is the
            # bridge's jitter buffer (max(prebuffer, lead)), so a scheduling hiccup of the kind
            # CI once met (780 of 1001 set-points in before an underrun at the default 50 ms)
            # is not what this test is about
            rep = op.start_stream("plane", skill, stream_id="robot1", duration=1.0,
                                  lead_s=0.3)
            assert rep["stream_id"] == "robot1"
            assert bridge.wait(60) == 0, (tmp_path / "compose.log").read_text()[-3000:]
            with pytest.raises(NoServerError, match="access control"):
                op.delete_skill(skill)
            assert admin.delete_skill(skill)["deleted"]["id"] == skill
    finally:
        for name in ("bridge", "server", "router"):
            if name in procs:
                stop_server_process(procs[name])
        log.close()
    recordings = sorted((data / "recordings").glob("*.mcap"))
    names = [r.name for r in recordings]
    assert any(re.fullmatch(r"robot1-\d{8}T\d{6}Z\.mcap", n) for n in names), names
    assert any(n.startswith("stream-robot1-") for n in names), names  # the server's copy
    for r in recordings:
        rec = read_recording(r)
        assert rec.complete and foxglove_errors(rec) == [], r
