"""Shared test fixtures.

The real meshes live outside the repository, in ``../shared/meshes`` relative to
the project root (see its SOURCES.md); tests that need them take the
``shared_meshes`` fixture and are skipped, with the reason, when it is absent.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

#: project root (the directory holding pyproject.toml)
ROOT = Path(__file__).resolve().parents[1]
#: the shared real-mesh folder: ``../shared/meshes`` from the project root
#: (``MESHDMP_SHARED_MESHES`` overrides it, e.g. to check the skips)
SHARED_MESHES = Path(os.environ.get("MESHDMP_SHARED_MESHES", ROOT.parent / "shared" / "meshes"))


@pytest.fixture(scope="session")
def shared_meshes() -> Path:
    """Path of ``../shared/meshes`` (with ``small/``, ``bench/``, ``broken/``); skips if absent."""
    if not SHARED_MESHES.is_dir():
        pytest.skip(
            f"real meshes not found: {SHARED_MESHES} is absent (tests expect ../shared/meshes "
            "beside the project root; see its SOURCES.md)"
        )
    return SHARED_MESHES
