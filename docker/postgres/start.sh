#!/bin/sh
# The compose stack's PostgreSQL (run as `postgres` in the container; docker/postgres/Dockerfile).
# First start: a cluster in the volume, role `meshdmp` with the mounted password
# (/run/meshdmp/db-password), database `meshdmp`, a self-signed TLS certificate for the host
# name `postgres`; connections from the network only with the password over TLS (hostssl,
# SCRAM). Then, and on every later start, the server in the foreground.
set -eu
BIN=/usr/lib/postgresql/15/bin
DATA=/var/lib/postgresql/data
if [ ! -s "$DATA/PG_VERSION" ]; then
    "$BIN/initdb" -D "$DATA" -U meshdmp --pwfile=/run/meshdmp/db-password \
        -A scram-sha-256 --auth-local=trust -E UTF8 >/dev/null
    printf 'local all all trust\nhostssl all all all scram-sha-256\n' >"$DATA/pg_hba.conf"
    echo "CREATE DATABASE meshdmp" | "$BIN/postgres" --single -D "$DATA" postgres >/dev/null
    openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes -days 3650 \
        -subj /CN=postgres -addext subjectAltName=DNS:postgres \
        -keyout "$DATA/server.key" -out "$DATA/server.crt" 2>/dev/null
    chmod 600 "$DATA/server.key"
    echo "start.sh: made the cluster (role meshdmp, database meshdmp, TLS for 'postgres')"
fi
exec "$BIN/postgres" -D "$DATA" -c listen_addresses='*' -c ssl=on \
    -c ssl_cert_file="$DATA/server.crt" -c ssl_key_file="$DATA/server.key"
