#!/bin/sh
# Make a local base image for docker/Dockerfile when the registry's python:3.11-slim cannot
# be pulled (an offline robot cell, a mirror-only network): Debian bookworm (debootstrap, from
# the Debian mirror the host's apt uses, or DEBIAN_MIRROR=URL) and a Python 3.11 venv on PATH,
# so `python` and `pip` work as in python:3.11-slim. Needs root, debootstrap and a Docker
# engine.
#
#   docker/base.sh [IMAGE]      # default meshdmp-base:bookworm-py3.11
#
# The rootfs tarball is kept in docker/.cache/ (ignored by git and by the build context):
# a second run only imports it again, and does nothing if the image is already there.
set -eu
IMAGE=${1:-meshdmp-base:bookworm-py3.11}
HERE=$(cd "$(dirname "$0")" && pwd)
CACHE=${MESHDMP_DOCKER_CACHE:-$HERE/.cache}
TARBALL=$CACHE/base-bookworm-py3.11.tar
# the Debian mirror: DEBIAN_MIRROR, else the one the host's apt uses (docker/debian-mirror.sh
# reads /etc/apt/sources.list and sources.list.d/, one-line and deb822); no address of our own
MIRROR=${DEBIAN_MIRROR:-$("$HERE/debian-mirror.sh" || true)}

if docker image inspect "$IMAGE" >/dev/null 2>&1; then
    echo "base.sh: $IMAGE is already there"
    exit 0
fi
mkdir -p "$CACHE"
if [ ! -s "$TARBALL" ]; then
    if [ -z "$MIRROR" ]; then
        echo "base.sh: the host's apt sources name no Debian mirror (not a Debian host?): set" \
            "DEBIAN_MIRROR=URL of a Debian mirror (the one your network allows)" >&2
        exit 1
    fi
    command -v debootstrap >/dev/null 2>&1 || {
        echo "base.sh: debootstrap is missing: apt-get install debootstrap (make docker-check" \
            "installs it when run as root)" >&2
        exit 1
    }
    ROOT=$(mktemp -d "$CACHE/rootfs.XXXXXX")
    trap 'rm -rf "$ROOT"' EXIT
    echo "base.sh: debootstrap bookworm from $MIRROR (a few minutes)"
    # passwd: useradd for the image's user; python3-venv: the venv and its pip
    debootstrap --variant=minbase --include=python3,python3-venv,passwd,ca-certificates \
        bookworm "$ROOT" "$MIRROR" >"$CACHE/debootstrap.log" 2>&1 \
        || { tail -n 20 "$CACHE/debootstrap.log" >&2; exit 1; }
    chroot "$ROOT" /usr/bin/python3 -m venv /opt/python
    chroot "$ROOT" /opt/python/bin/python -c "import sys; assert sys.version_info[:2] == (3, 11), sys.version"
    # what a container does not need: apt's lists and package cache, docs
    rm -rf "$ROOT"/var/lib/apt/lists/* "$ROOT"/var/cache/apt/*.bin "$ROOT"/var/cache/apt/archives/*.deb \
        "$ROOT"/usr/share/doc/* "$ROOT"/usr/share/man/*
    tar -C "$ROOT" --numeric-owner -cf "$TARBALL.part" .
    mv "$TARBALL.part" "$TARBALL"
fi
docker import \
    --change 'ENV PATH=/opt/python/bin:/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin' \
    --change 'ENV LANG=C.UTF-8' \
    --change 'CMD ["python3"]' \
    "$TARBALL" "$IMAGE" >/dev/null
echo "base.sh: made $IMAGE ($(docker run --rm "$IMAGE" python --version 2>&1))"
