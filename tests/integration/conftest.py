"""Fixtures of the integration tests: a real PostgreSQL server (``postgres``), started once
per test session by the tests themselves (tests/integration/_postgres.py)."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from _postgres import HOW_TO_GET, Cluster, find_bin


@pytest.fixture(scope="session")
def postgres() -> Iterator[Cluster]:
    """A running PostgreSQL cluster on a free loopback port (password + TLS), stopped and
    removed after the session; skips, saying how to install it, when it is absent."""
    bindir = find_bin()
    if bindir is None:
        pytest.skip(HOW_TO_GET)
    cluster = Cluster(bindir)
    try:
        seconds = cluster.start()
        print(f"PostgreSQL ({bindir}) started on 127.0.0.1:{cluster.port} in {seconds:.1f} s")
        yield cluster
    finally:
        cluster.close()
