# MeshDMP planning server (also runs `meshdmp router` and `meshdmp bridge`: one image).
# Build from the repository root:   docker build -f docker/Dockerfile -t meshdmp .
# Run alone (no access control):    docker run --rm -p 127.0.0.1:7447:7447 meshdmp
# With router + bridge + access control: docker compose -f docker/compose.yaml up (docker/README.md)
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    NUMBA_CACHE_DIR=/var/cache/meshdmp/numba \
    MPLCONFIGDIR=/tmp/matplotlib

# the project and its dependencies (all binary wheels on x86_64: no compiler needed)
WORKDIR /src
COPY pyproject.toml README.md ./
COPY meshdmp/ meshdmp/
COPY protocol/ protocol/
COPY server/ server/
COPY client/ client/
RUN pip install --no-cache-dir . \
    && useradd --system --create-home --uid 10001 meshdmp \
    && mkdir -p /var/lib/meshdmp /var/cache/meshdmp/numba /etc/meshdmp/zenoh \
    && chown -R meshdmp:meshdmp /var/lib/meshdmp /var/cache/meshdmp

USER 10001:10001
WORKDIR /var/lib/meshdmp
# compile the numba kernels once at build time (cached in NUMBA_CACHE_DIR), so the first
# request does not wait for the JIT (recompiled only if the CPU differs from the builder's)
RUN python -c "from meshdmp import MeshDMP, surfaces; m = surfaces.builtin('plane'); t, X = surfaces.figure8_demo(m, period=1.0, dt=0.01); MeshDMP(n_basis=5).fit(m, t, X).rollout(m, duration=0.05)"

# zenoh: clients (or a router) connect here; skills (SQLite) and recordings in the volume
EXPOSE 7447
VOLUME ["/var/lib/meshdmp"]
ENTRYPOINT ["meshdmp"]
CMD ["serve", "--listen", "tcp/0.0.0.0:7447", "--db", "/var/lib/meshdmp/skills.sqlite"]
