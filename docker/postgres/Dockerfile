# PostgreSQL for the compose stack's shared skill store (docker/compose.yaml, service
# "postgres"), on the same base as the meshdmp image (ARG BASE_IMAGE: python:3.11-slim, or
# docker/base.sh's Debian bookworm): Debian's postgresql-15 from the base's own apt sources.
# The cluster is made at the first start by docker/postgres/start.sh (mounted, not built in),
# in the volume at /var/lib/postgresql/data; the role's password is a mounted file.
#   docker build -f docker/postgres/Dockerfile -t meshdmp-postgres:latest docker/postgres
ARG BASE_IMAGE=python:3.11-slim
FROM ${BASE_IMAGE}
RUN apt-get update -qq \
    && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
       postgresql-15 openssl >/dev/null \
    && rm -rf /var/lib/apt/lists/* \
    && mkdir -p /var/lib/postgresql/data && chown -R postgres:postgres /var/lib/postgresql \
    && chmod 700 /var/lib/postgresql/data
USER postgres
EXPOSE 5432
VOLUME ["/var/lib/postgresql/data"]
CMD ["sh", "/usr/local/lib/meshdmp/start.sh"]
