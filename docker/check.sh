#!/usr/bin/env bash
# `make docker-check`: the Docker path end to end, on a machine with a Docker engine.
#  1. base image: $BASE_IMAGE (python:3.11-slim) if present or pullable, else docker/base.sh
#     makes one (debootstrap bookworm + a Python 3.11 venv; cached in docker/.cache/)
#  2. wheelhouse on the host (docker/wheelhouse, kept), image built from it alone (OFFLINE=1)
#  3. a fresh deployment (python -m meshdmp.server.acl: random passwords, a CA, one
#     certificate per identity) in docker/.cache/zenoh-check, owned by the containers' user;
#     compose stack router + two servers on one PostgreSQL container (its image built on
#     the same base, docker/postgres/) + bridge robot1 (project meshdmp-check) over mutual TLS,
#     with docker/compose.rt.yaml when this host grants `rtprio`, else without it (said so)
#  4. from the host, through the router's port on 127.0.0.1 only (tls/): the operator lists
#     the meshes, fits, streams 10 s to robot1; is refused the admin warm-up and skill
#     delete; a session without a certificate, and plain tcp/, get no link at all
#  5. the bridge's report (its log) and its recording, read from its volume with the
#     project's reader inside the image; then planner-1 is killed and planner-2 plans the
#     skill from the shared store
#  6. everything torn down (containers, network, volumes); the images stay as a cache
# Every wait has a timeout; the script stops at the first failure, saying where.
#
# MESHDMP_CHECK_CPU_SHARES=N (cgroup v1, root): for this run, give docker's cgroup this CPU
# weight (restored after). Under cgroup v1 all containers together weigh as much as one host
# task (1024): on a host whose cores are busy with other work, and without real-time
# priority, the streamer and the bridge's 1 kHz loop are starved and the bridge stops
# safely (underrun/overrun). A robot cell gives the stack real-time priority instead.
set -euo pipefail
ROOT=$(cd "$(dirname "$0")/.." && pwd)
cd "$ROOT"
PY=${MESHDMP_PYTHON:-$ROOT/.venv/bin/python}
PROJECT=meshdmp-check
IMAGE=meshdmp:latest
LOCAL_BASE=meshdmp-base:bookworm-py3.11
BASE=${BASE_IMAGE:-python:3.11-slim}
DURATION=${MESHDMP_CHECK_DURATION:-10}
T0=$(date +%s)
say() { printf '[docker-check %4ds] %s\n' "$(($(date +%s) - T0))" "$*"; }
fail() { say "FAILED: $*"; exit 1; }

if docker compose version >/dev/null 2>&1; then DC=(docker compose); else DC=(docker-compose); fi
timeout 30 docker info >/dev/null 2>&1 \
    || fail "no Docker engine answers (Debian: apt-get install docker.io docker-compose; dockerd &)"
[ -x "$PY" ] || fail "$PY is missing: make setup"
say "engine $(docker version --format '{{.Server.Version}}'), ${DC[*]}"

# -- 1. base image
if docker image inspect "$BASE" >/dev/null 2>&1; then
    say "base $BASE: present"
elif timeout 120 docker pull -q "$BASE" >/dev/null 2>&1; then
    say "base $BASE: pulled"
else
    say "base $BASE: cannot be pulled; using $LOCAL_BASE (docker/base.sh)"
    BASE=$LOCAL_BASE
    timeout 1800 "$ROOT/docker/base.sh" "$BASE" || fail "docker/base.sh"
fi

# -- 2. wheelhouse + offline image build
if [ -n "$(find docker/wheelhouse -name 'meshdmp-*.whl' -newer pyproject.toml 2>/dev/null)" ]; then
    say "wheelhouse: $(ls docker/wheelhouse/*.whl | wc -l) wheels (newer than pyproject.toml)"
else
    say "wheelhouse: pip wheel . setuptools wheel -> docker/wheelhouse"
    timeout 1200 "$PY" -m pip wheel -q . 'setuptools>=77' wheel -w docker/wheelhouse \
        >/dev/null || fail "pip wheel"
fi
say "docker build (BASE_IMAGE=$BASE, OFFLINE=1)"
BUILD_LOG=$(mktemp)
timeout 1800 docker build -f docker/Dockerfile --build-arg BASE_IMAGE="$BASE" \
    --build-arg OFFLINE=1 -t "$IMAGE" . >"$BUILD_LOG" 2>&1 \
    || { tail -n 30 "$BUILD_LOG"; fail "docker build"; }
say "image $IMAGE: $(docker image inspect -f '{{.Size}}' "$IMAGE" | awk '{printf "%.0f MB", $1/1e6}')"
say "docker build docker/postgres (BASE_IMAGE=$BASE: Debian's postgresql-15)"
timeout 1800 docker build -f docker/postgres/Dockerfile --build-arg BASE_IMAGE="$BASE" \
    -t meshdmp-postgres:latest docker/postgres >"$BUILD_LOG" 2>&1 \
    || { tail -n 30 "$BUILD_LOG"; fail "docker build docker/postgres"; }
rm -f "$BUILD_LOG"

# -- 3. the stack
FILES=(-f docker/compose.yaml)
if RT=$(timeout 60 docker run --rm --network none --ulimit rtprio=95 --entrypoint true \
        "$IMAGE" 2>&1); then
    FILES+=(-f docker/compose.rt.yaml)
    say "real-time limits: this host grants rtprio 95: with docker/compose.rt.yaml"
else
    RT=$(printf '%s\n' "$RT" | grep -o 'error setting rlimit type [0-9]*: [a-z ]*' | head -n 1) || true
    say "real-time limits: this host refuses them (${RT:-see docker run --ulimit rtprio=95}):"\
" without docker/compose.rt.yaml"
fi
MESHDMP_PORT=$("$PY" -c "from meshdmp.server.process import free_port; print(free_port())")
export MESHDMP_PORT
# the deployment: fresh passwords and certificates for this run (keys 0600), given to the
# containers' user; the host's operator gets its own copy with host paths
ZDIR=$ROOT/docker/.cache/zenoh-check
HOSTZ=$(mktemp -d)
as_root() { docker run --rm --user 0 --network none -v "$ZDIR:/z" --entrypoint "$1" "$IMAGE" "${@:2}"; }
wipe_zdir() {  # its files belong to the containers' user: as root, or through a container
    [ -e "$ZDIR" ] || return 0
    rm -rf "$ZDIR" 2>/dev/null || { as_root sh -c 'rm -rf /z/*' >/dev/null 2>&1; rm -rf "$ZDIR"; }
}
wipe_zdir
timeout 120 "$PY" -m meshdmp.server.acl "$ZDIR" --bridge robot1 \
    --dictionary-path /etc/meshdmp/zenoh/users.txt --tls-path /etc/meshdmp/zenoh/tls >/dev/null \
    || fail "python -m meshdmp.server.acl"
cp "$ZDIR/tls/ca.pem" "$ZDIR/tls/operator.pem" "$ZDIR/tls/operator-key.pem" "$HOSTZ/"
sed "s#/etc/meshdmp/zenoh/tls#$HOSTZ#g" "$ZDIR/operator.json5" >"$HOSTZ/operator.json5"
as_root chown -R 10001:10001 /z || fail "chown the deployment to the containers' user"
export MESHDMP_ZENOH_DIR=$ZDIR
say "deployment: $(ls "$ZDIR/tls" | grep -c -- '-key.pem') keys (mode $(stat -c %a "$ZDIR/tls/router-key.pem"), uid $(stat -c %u "$ZDIR/tls/router-key.pem")), CA $(openssl x509 -noout -subject -enddate -in "$ZDIR/tls/ca.pem" 2>/dev/null | tr '\n' ' ' || echo ca.pem)"
DCP=("${DC[@]}" -p "$PROJECT" "${FILES[@]}")
SHARES=/sys/fs/cgroup/cpu/docker/cpu.shares
OLD_SHARES=
cleanup() {
    say "tear down"
    timeout 120 "${DCP[@]}" down --volumes --remove-orphans --timeout 5 >/dev/null 2>&1 || true
    rm -rf "$HOSTZ"
    wipe_zdir || true
    if [ -n "$OLD_SHARES" ]; then echo "$OLD_SHARES" >"$SHARES"; fi
}
trap cleanup EXIT
if [ -n "${MESHDMP_CHECK_CPU_SHARES:-}" ]; then
    [ -w "$SHARES" ] || fail "MESHDMP_CHECK_CPU_SHARES: $SHARES is not writable (cgroup v1, root)"
    OLD_SHARES=$(cat "$SHARES")
    echo "$MESHDMP_CHECK_CPU_SHARES" >"$SHARES"
fi
say "load average $(cut -d' ' -f1 /proc/loadavg) on $(nproc) cores; docker's cgroup CPU weight" \
    "$(cat "$SHARES" 2>/dev/null || echo '(not cgroup v1)')${OLD_SHARES:+ (was $OLD_SHARES)}"
timeout 240 "${DCP[@]}" up -d --no-build postgres router server server2 bridge >/dev/null 2>&1 \
    || { "${DCP[@]}" logs --no-color --tail 20 || true; fail "compose up"; }
# only loopback ports published; server and bridge on the internal network alone
PUBLISHED=$(docker ps --filter "label=com.docker.compose.project=$PROJECT" --format '{{.Ports}}' \
    | tr ',' '\n' | grep -- '->' | sed 's/^ *//' || true)
[ "$PUBLISHED" = "127.0.0.1:$MESHDMP_PORT->7447/tcp" ] || fail "published: $PUBLISHED"
[ "$(docker network inspect -f '{{.Internal}}' "${PROJECT}_meshdmp")" = true ] \
    || fail "network ${PROJECT}_meshdmp is not internal"
for s in server server2 postgres bridge; do
    NETS=$(docker inspect -f '{{range $k, $v := .NetworkSettings.Networks}}{{$k}} {{end}}' \
        "$("${DCP[@]}" ps -q "$s")")
    [ "$NETS" = "${PROJECT}_meshdmp " ] || fail "$s is on networks $NETS"
done
say "stack up: published only $PUBLISHED; servers, postgres and bridge on internal ${PROJECT}_meshdmp only"
wait_log() {  # service, text, seconds
    local end=$(($(date +%s) + $3))
    until "${DCP[@]}" logs --no-color "$1" 2>/dev/null | grep -q -- "$2"; do
        [ "$(date +%s)" -lt "$end" ] || { "${DCP[@]}" logs --no-color --tail 30 "$1"; fail "no '$2' from $1 in $3 s"; }
        sleep 1
    done
}
wait_log server "ready on" 300
wait_log server2 "ready on" 300
wait_log bridge "bridge: waiting" 120
"${DCP[@]}" logs --no-color postgres | grep -o 'start.sh: .*' | sed 's/^/  postgres | /' || true
"${DCP[@]}" logs --no-color server | grep -o 'meshdmp serve: .*' | sed 's/^/  server | /'

# -- 4. the operator, from the host
say "operator (tls/, its certificate): meshes, fit, stream ${DURATION} s to robot1; admin keys refused"
timeout 300 "$PY" - "$MESHDMP_PORT" "$DURATION" "$HOSTZ" <<'EOF' || fail "operator"
import json, sys, time
from meshdmp.client import Client
from meshdmp.errors import MeshDMPError, NoServerError

ep, duration, hostz = f"tls/127.0.0.1:{sys.argv[1]}", float(sys.argv[2]), sys.argv[3]
# no certificate, or plain tcp/: no link at all (refused at the transport)
conf = json.loads("".join(l for l in open(f"{hostz}/operator.json5") if not l.startswith("//")))
for k in ("connect_certificate", "connect_private_key"):
    del conf["transport"]["link"]["tls"][k]
conf["transport"]["link"]["tls"]["enable_mtls"] = False
open(f"{hostz}/no-cert.json5", "w").write(json.dumps(conf))
for what, endpoint, cfg in (("no certificate", ep, "no-cert.json5"),
                            ("plain tcp/", f"tcp/127.0.0.1:{sys.argv[1]}", "operator.json5")):
    try:
        Client([endpoint], config_file=f"{hostz}/{cfg}", mode="client").close()
    except MeshDMPError as exc:
        print(f"  operator | {what}: refused ({str(exc)[:110]}...)")
    else:
        sys.exit(f"{what}: the router accepted the session")
with Client([ep], config_file=f"{hostz}/operator.json5", timeout=60) as op:
    deadline = time.monotonic() + 60
    while {"planner-1", "planner-2"} - set(op.servers()) and time.monotonic() < deadline:
        time.sleep(0.5)
    print("  operator | meshes:", ", ".join(sorted(m["name"] for m in op.meshes())))
    fit = op.fit("plane", amplitude=0.2, name="figure-8")
    skill = fit["skill"]["id"]
    print("  operator | fitted skill", skill, "on", fit["server"])
    listed = [s for s in op.skills() if s["id"] == skill]
    assert listed and sorted(listed[0]["servers"]) == ["planner-1", "planner-2"], listed
    stores = {st["server"]: st["store"] for st in op.status()}
    assert all(v["backend"] == "postgresql" and v["available"] for v in stores.values()), stores
    print("  operator | skill store", stores["planner-1"]["url"], "- both servers list the skill")
    rep = op.start_stream("plane", skill, stream_id="robot1", duration=duration)
    print(f"  operator | stream {rep['stream_id']}: {rep['header']['n_setpoints']} set-points")
    for what, call in (("admin warm-up", lambda: op.warmup("plane", [[0.0, 0.0, 0.0]])),
                       ("admin skill delete", lambda: op.delete_skill(skill))):
        try:
            call()
        except NoServerError as exc:
            assert "access control" in str(exc), exc
            print(f"  operator | {what}: refused (no reply)")
        else:
            sys.exit(f"{what} was NOT refused")
    assert skill in [s["id"] for s in op.skills()], "the skill is gone"
    deadline = time.monotonic() + duration + 60
    while time.monotonic() < deadline:
        done = [f for st in op.status() for f in st.get("finished", [])
                if f["stream_id"] == "robot1"]
        if done:
            f = done[-1]
            lat = f.get("lateness_ms") or {}
            print(f"  operator | server: stream {f['reason']}, {f['chunks_sent']} chunks, realtime "
                  f"{f['realtime']}, send lateness p99 {lat.get('p99', float('nan')):.3f} ms, "
                  f"max {lat.get('max') or float('nan'):.3f} ms")
            assert f["reason"] == "completed", f
            break
        time.sleep(1)
    else:
        sys.exit("the stream did not finish in time")
EOF

# -- 5. the bridge: its report and its recording (from its volume). Its first run is the one
# that followed this stream from its start (the container restarts for the next stream)
wait_log bridge "recording: " $((DURATION + 60))
REPORT=$("${DCP[@]}" logs --no-color bridge | grep -E -o '(bridge: [a-z_]+ \(|  set-points|  loop|  stop|  tracking|recording:).*' \
    | sed -n '1,/^recording:/p')
printf '%s\n' "$REPORT" | sed 's/^/  bridge | /'
printf '%s\n' "$REPORT" | head -n 1 | grep -q '^bridge: completed' \
    || fail "the bridge's run did not complete"
VOLUME=${PROJECT}_bridge-data
say "bridge recording, read from volume $VOLUME"
timeout 120 docker run --rm -i --network none -v "$VOLUME:/data:ro" --entrypoint python \
    "$IMAGE" - "$DURATION" <<'EOF' || fail "the bridge's recording"
import sys
from pathlib import Path
from meshdmp.protocol.recording_check import foxglove_errors
from meshdmp.protocol.recording import read_recording

duration = float(sys.argv[1])
paths = sorted(p for p in Path("/data/recordings").glob("robot1-*.mcap")  # time-stamped names
               if read_recording(p).topics().get("/setpoints"))
assert paths, sorted(Path("/data/recordings").iterdir())
rec = read_recording(paths[0])
problems = foxglove_errors(rec)  # the official Foxglove schemas
assert rec.complete and not problems, (rec.error, problems)
topics = rec.topics()
n, span = topics["/setpoints"].count, (topics["/setpoints"].last_ns - topics["/setpoints"].first_ns) / 1e9
logs = [m for _, m in rec.decoded("/log") if "bridge run ended" in m["message"]]
print(f"  volume | {paths[0].name}: complete, valid; {n} commanded set-points over {span:.2f} s;"
      f" {logs[-1]['message'] if logs else 'no end log'}")
assert n >= duration * 1000 and span >= duration, (n, span)
assert logs and logs[-1]["message"].startswith("bridge run ended: completed"), logs
EOF
# -- 6. one server killed: the other plans the skill from the shared PostgreSQL store
timeout 60 "${DCP[@]}" kill server >/dev/null 2>&1 || fail "kill server"
timeout 120 "$PY" - "$MESHDMP_PORT" "$HOSTZ" <<'EOF' || fail "planner-2 after planner-1 was killed"
import sys
from meshdmp.client import Client

with Client([f"tls/127.0.0.1:{sys.argv[1]}"], config_file=f"{sys.argv[2]}/operator.json5",
            timeout=60) as op:
    skill = [s for s in op.skills() if s["name"] == "figure-8"][-1]["id"]
    op.wait = 30.0  # zenoh notices the dead link
    traj = op.plan("plane", skill, duration=0.5)
    assert traj.server == "planner-2" and len(traj) == 501, (traj.server, len(traj))
    print(f"  operator | planner-1 killed: planner-2 planned {skill} ({len(traj)} samples)")
EOF
say "OK: image, stack over mutual TLS, operator, refusals, the bridge's recording and the shared store all check"
