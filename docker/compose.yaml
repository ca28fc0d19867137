# MeshDMP with zenoh access control: a router (authentication + default-deny ACL), two
# planning servers behind it (identity "planner", also their streamers) sharing one skill
# store in a PostgreSQL container (password file, TLS), one robot-side
# bridge (identity "robot1": may follow stream robot1 only) and the operator's page
# (identity "operator"). Server and bridge are on an internal network only (no route out:
# they reach the router and nothing else); the router and the page also on "edge", whose
# ports are published on the host's loopback only (7447, http://127.0.0.1:8080/; other host
# ports: MESHDMP_PORT, MESHDMP_GUI_PORT). See docker/README.md.
#
#   docker compose -f docker/compose.yaml -p meshdmp up --build
#   # real-time priority for the streamer and the bridge's 1 kHz loop, where the host allows it:
#   docker compose -f docker/compose.yaml -f docker/compose.rt.yaml -p meshdmp up --build
#
# Every link is TLS with mutual authentication (tls/ endpoints): each container presents its
# identity's certificate and checks its peer's against the deployment's CA, under the
# user/password and ACL. The zenoh files come from ${MESHDMP_ZENOH_DIR:-./zenoh}: write a
# deployment (random passwords, a CA, one certificate per identity) and give it to the
# containers' user (uid 10001) first, e.g.
#   python -m meshdmp.server.acl docker/zenoh --dictionary-path /etc/meshdmp/zenoh/users.txt \
#       --tls-path /etc/meshdmp/zenoh/tls --bridge robot1
#   sudo chown -R 10001:10001 docker/zenoh
# (README "Hardening", docker/README.md). Each container mounts only its own credentials:
# its config, the CA certificate, its own certificate and private key.

x-meshdmp: &meshdmp
  image: meshdmp:latest
  build:
    context: ..
    dockerfile: docker/Dockerfile
  networks: [meshdmp]
  restart: unless-stopped

services:
  router:
    <<: *meshdmp
    command: ["router", "--listen", "tls/0.0.0.0:7447",
              "--zenoh-config", "/etc/meshdmp/zenoh/router.json5"]
    volumes:
      - ${MESHDMP_ZENOH_DIR:-./zenoh}/router.json5:/etc/meshdmp/zenoh/router.json5:ro
      - ${MESHDMP_ZENOH_DIR:-./zenoh}/users.txt:/etc/meshdmp/zenoh/users.txt:ro
      - ${MESHDMP_ZENOH_DIR:-./zenoh}/tls/ca.pem:/etc/meshdmp/zenoh/tls/ca.pem:ro
      - ${MESHDMP_ZENOH_DIR:-./zenoh}/tls/router.pem:/etc/meshdmp/zenoh/tls/router.pem:ro
      - ${MESHDMP_ZENOH_DIR:-./zenoh}/tls/router-key.pem:/etc/meshdmp/zenoh/tls/router-key.pem:ro
    networks: [meshdmp, edge]
    ports:
      - "127.0.0.1:${MESHDMP_PORT:-7447}:7447"

  server:
    <<: *meshdmp
    # the skill store: docker/planner.toml (postgresql://meshdmp@postgres/meshdmp, the
    # password from the mounted file, TLS required)
    command: ["serve", "--mode", "client", "--listen", "none", "--connect", "tls/router:7447",
              "--zenoh-config", "/etc/meshdmp/zenoh/server.json5", "--id", "planner-1",
              "--config", "/etc/meshdmp/planner.toml",
              "--mesh", "plane", "--mesh", "panel",
              "--record-dir", "/var/lib/meshdmp/recordings"]
    volumes:
      - ${MESHDMP_ZENOH_DIR:-./zenoh}/server.json5:/etc/meshdmp/zenoh/server.json5:ro
      - ${MESHDMP_ZENOH_DIR:-./zenoh}/tls/ca.pem:/etc/meshdmp/zenoh/tls/ca.pem:ro
      - ${MESHDMP_ZENOH_DIR:-./zenoh}/tls/planner.pem:/etc/meshdmp/zenoh/tls/planner.pem:ro
      - ${MESHDMP_ZENOH_DIR:-./zenoh}/tls/planner-key.pem:/etc/meshdmp/zenoh/tls/planner-key.pem:ro
      - ./planner.toml:/etc/meshdmp/planner.toml:ro
      - ./postgres/password:/etc/meshdmp/db-password:ro
      - planner-data:/var/lib/meshdmp
    depends_on:
      router: {condition: service_started}
      postgres: {condition: service_healthy}
    # SCHED_FIFO for the streamer needs docker/compose.rt.yaml; its log says which it got

  server2:
    <<: *meshdmp
    # a second planning server on the same store: either plans every skill
    command: ["serve", "--mode", "client", "--listen", "none", "--connect", "tls/router:7447",
              "--zenoh-config", "/etc/meshdmp/zenoh/server.json5", "--id", "planner-2",
              "--config", "/etc/meshdmp/planner.toml", "--mesh", "plane"]
    volumes:
      - ${MESHDMP_ZENOH_DIR:-./zenoh}/server.json5:/etc/meshdmp/zenoh/server.json5:ro
      - ${MESHDMP_ZENOH_DIR:-./zenoh}/tls/ca.pem:/etc/meshdmp/zenoh/tls/ca.pem:ro
      - ${MESHDMP_ZENOH_DIR:-./zenoh}/tls/planner.pem:/etc/meshdmp/zenoh/tls/planner.pem:ro
      - ${MESHDMP_ZENOH_DIR:-./zenoh}/tls/planner-key.pem:/etc/meshdmp/zenoh/tls/planner-key.pem:ro
      - ./planner.toml:/etc/meshdmp/planner.toml:ro
      - ./postgres/password:/etc/meshdmp/db-password:ro
    depends_on:
      router: {condition: service_started}
      postgres: {condition: service_healthy}

  postgres:
    # the shared skill store: Debian's PostgreSQL 15 on the same base (docker/postgres/);
    # on the internal network only
    image: meshdmp-postgres:latest
    build:
      context: ./postgres
      dockerfile: Dockerfile
    networks: [meshdmp]
    restart: unless-stopped
    volumes:
      - ./postgres/start.sh:/usr/local/lib/meshdmp/start.sh:ro
      - ./postgres/password:/run/meshdmp/db-password:ro
      - skills-db:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD", "/usr/lib/postgresql/15/bin/pg_isready", "-h", "127.0.0.1", "-U", "meshdmp",
             "-d", "meshdmp"]
      interval: 2s
      timeout: 5s
      retries: 60

  bridge:
    <<: *meshdmp
    # one run per stream; restarted for the next one. Recordings are time-stamped, and a
    # killed run's leftover .mcap.part is salvaged by the next start.
    entrypoint: ["sh", "-c"]
    command: ["exec meshdmp bridge robot1 --connect tls/router:7447 --zenoh-config /etc/meshdmp/zenoh/bridge-robot1.json5 --mesh plane --start-timeout 86400 --realtime-priority 10 --record /var/lib/meshdmp/recordings/robot1-$$(date -u +%Y%m%dT%H%M%SZ).mcap"]
    volumes:
      - ${MESHDMP_ZENOH_DIR:-./zenoh}/bridge-robot1.json5:/etc/meshdmp/zenoh/bridge-robot1.json5:ro
      - ${MESHDMP_ZENOH_DIR:-./zenoh}/tls/ca.pem:/etc/meshdmp/zenoh/tls/ca.pem:ro
      - ${MESHDMP_ZENOH_DIR:-./zenoh}/tls/robot1.pem:/etc/meshdmp/zenoh/tls/robot1.pem:ro
      - ${MESHDMP_ZENOH_DIR:-./zenoh}/tls/robot1-key.pem:/etc/meshdmp/zenoh/tls/robot1-key.pem:ro
      - bridge-data:/var/lib/meshdmp
    depends_on: [router]

  gui:
    <<: *meshdmp
    # the operator's page: a client of the service with the operator's credentials (no
    # admin keys); it listens on all of the container's addresses so the published port
    # reaches it, and the host publishes it on loopback only
    command: ["gui", "--connect", "tls/router:7447",
              "--zenoh-config", "/etc/meshdmp/zenoh/operator.json5",
              "--host", "0.0.0.0", "--port", "8080", "--robot", "robot1"]
    volumes:
      - ${MESHDMP_ZENOH_DIR:-./zenoh}/operator.json5:/etc/meshdmp/zenoh/operator.json5:ro
      - ${MESHDMP_ZENOH_DIR:-./zenoh}/tls/ca.pem:/etc/meshdmp/zenoh/tls/ca.pem:ro
      - ${MESHDMP_ZENOH_DIR:-./zenoh}/tls/operator.pem:/etc/meshdmp/zenoh/tls/operator.pem:ro
      - ${MESHDMP_ZENOH_DIR:-./zenoh}/tls/operator-key.pem:/etc/meshdmp/zenoh/tls/operator-key.pem:ro
    networks: [meshdmp, edge]
    ports:
      - "127.0.0.1:${MESHDMP_GUI_PORT:-8080}:8080"
    depends_on: [router]

networks:
  meshdmp:
    internal: true
  edge: {}

volumes:
  planner-data: {}
  skills-db: {}
  bridge-data: {}
