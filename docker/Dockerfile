# MeshDMP planning server (also runs `meshdmp router` and `meshdmp bridge`: one image).
# Build from the repository root:   docker build -f docker/Dockerfile -t meshdmp .
# Offline (robot cells often are), from a wheelhouse made on a machine with the registry:
#   pip wheel . 'setuptools>=77' wheel -w docker/wheelhouse
#   docker build -f docker/Dockerfile --build-arg OFFLINE=1 -t meshdmp .
# Another base (same Debian + Python 3.11, `python` on PATH; docker/base.sh makes one):
#   docker build -f docker/Dockerfile --build-arg BASE_IMAGE=meshdmp-base:bookworm-py3.11 ...
# Run alone (no access control):    docker run --rm -p 127.0.0.1:7447:7447 meshdmp
# With router + bridge + access control: docker compose -f docker/compose.yaml up (docker/README.md)
ARG BASE_IMAGE=python:3.11-slim

# -- build: the project and its dependencies into a venv (binary wheels on x86_64: no
# compiler needed); the wheelhouse stays in this stage, not in the image
FROM ${BASE_IMAGE} AS build
ARG OFFLINE=0
ENV PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1
WORKDIR /src
COPY docker/wheelhouse/ /wheelhouse/
COPY pyproject.toml README.md ./
COPY meshdmp/ meshdmp/
COPY protocol/ protocol/
COPY server/ server/
COPY client/ client/
COPY apps/ apps/
# OFFLINE=1: only the wheelhouse (pip fails naming what is missing); else the index too
RUN if [ "$OFFLINE" = 1 ]; then set -- --no-index; fi \
    && python -m venv /opt/meshdmp \
    && /opt/meshdmp/bin/pip install "$@" --find-links /wheelhouse .

# -- the image: the base and the venv
FROM ${BASE_IMAGE}
ENV PATH=/opt/meshdmp/bin:$PATH \
    PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    NUMBA_CACHE_DIR=/var/cache/meshdmp/numba \
    MPLCONFIGDIR=/tmp/matplotlib
COPY --from=build /opt/meshdmp /opt/meshdmp
RUN useradd --system --create-home --uid 10001 meshdmp \
    && mkdir -p /var/lib/meshdmp /var/cache/meshdmp/numba /etc/meshdmp/zenoh \
    && chown -R meshdmp:meshdmp /var/lib/meshdmp /var/cache/meshdmp

USER 10001:10001
WORKDIR /var/lib/meshdmp
# compile the numba kernels once at build time (cached in NUMBA_CACHE_DIR), so the first
# request, and a bridge's start, do not wait for the JIT (recompiled only if the CPU differs
# from the builder's)
RUN python -c "from meshdmp import MeshDMP, surfaces; m = surfaces.builtin('plane'); t, X = surfaces.figure8_demo(m, period=1.0, dt=0.01); MeshDMP(n_basis=5).fit(m, t, X).rollout(m, duration=0.05)" \
    && python -c "from meshdmp import surfaces; from meshdmp.client.bridge import Bridge; from meshdmp.client.robot import SimulatedImpedanceRobot; Bridge(None, 'warm-up', SimulatedImpedanceRobot(), mesh=surfaces.builtin('plane')).close()"

# zenoh: clients (or a router) connect here; skills (SQLite) and recordings in the volume
EXPOSE 7447
VOLUME ["/var/lib/meshdmp"]
ENTRYPOINT ["meshdmp"]
CMD ["serve", "--listen", "tcp/0.0.0.0:7447", "--db", "/var/lib/meshdmp/skills.sqlite"]
