"""docker/base.sh's Debian mirror: the host's own apt source (docker/debian-mirror.sh), never an
address of the project's; checked on apt source files written here (no Docker engine)."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

DOCKER = Path(__file__).resolve().parents[2] / "docker"


def mirror(*files: Path) -> subprocess.CompletedProcess:
    return subprocess.run(["sh", str(DOCKER / "debian-mirror.sh"), *map(str, files)],
                          capture_output=True, text=True, timeout=30)


def test_deb822_takes_the_first_enabled_debian_archive(tmp_path):
    # before it: a third-party source, a disabled stanza, the security archive, a deb-src one
    (tmp_path / "a.sources").write_text(
        "Types: deb\nURIs: https://deb.nodesource.com/node_20.x\nSuites: nodistro\n"
        "Components: main\n\n"
        "# a comment\nTypes: deb\nURIs: http://off.example/debian\nSuites: bookworm\n"
        "Enabled: no\n\n"
        "Types: deb\nURIs: http://sec.example/debian-security\nSuites: bookworm-security\n\n"
        "Types: deb-src\nURIs: http://src.example/debian\nSuites: bookworm\n\n"
        "Types: deb deb-src\nURIs: http://mirror.example/debian/ http://second.example/debian\n"
        "Suites: trixie trixie-updates\nComponents: main\n")
    r = mirror(tmp_path / "a.sources")
    assert (r.returncode, r.stdout) == (0, "http://mirror.example/debian\n"), r.stderr


def test_one_line_sources_with_options(tmp_path):
    (tmp_path / "sources.list").write_text(
        "# deb http://commented.example/debian bookworm main\n"
        "deb-src http://src.example/debian bookworm main\n"
        "deb http://archive.ubuntu.com/ubuntu jammy main\n"
        "deb [arch=amd64 signed-by=/usr/share/keyrings/x.gpg] https://ftp.example.org/debian/ "
        "bookworm main contrib\n")
    r = mirror(tmp_path / "sources.list")
    assert (r.returncode, r.stdout) == (0, "https://ftp.example.org/debian\n"), r.stderr


@pytest.mark.parametrize("text", ["deb http://archive.ubuntu.com/ubuntu jammy main\n", ""])
def test_no_debian_mirror_prints_nothing_and_fails(tmp_path, text):
    (tmp_path / "sources.list").write_text(text)
    r = mirror(tmp_path / "sources.list", tmp_path / "missing.sources")
    assert (r.returncode, r.stdout) == (1, "")


def test_base_sh_names_no_mirror_of_its_own():
    text = (DOCKER / "base.sh").read_text()
    code = "\n".join(line for line in text.splitlines() if not line.lstrip().startswith("#"))
    assert not re.search(r"\b(https?|ftp)://", code), "base.sh names an address"
    assert "DEBIAN_MIRROR" in code and "debian-mirror.sh" in code
