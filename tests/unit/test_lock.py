"""requirements.lock against pyproject.toml: every runtime and dev dependency pinned exactly.

`make` installs the lock with `pip --no-deps` (nothing resolved), so a dependency added to
pyproject.toml but not to the lock would be missing from a fresh install; `pip check` catches a
missing runtime dependency at install time, this test also the dev extra's, and a pin outside
pyproject's compatible range.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version

ROOT = Path(__file__).resolve().parents[2]


def _pins() -> dict[str, Version]:
    pins: dict[str, Version] = {}
    for line in (ROOT / "requirements.lock").read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        name, sep, version = line.partition("==")
        assert sep, f"requirements.lock: {line!r} is not an exact pin (name==version)"
        pins[canonicalize_name(name)] = Version(version)
    return pins


def _requirements() -> list[Requirement]:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    specs = list(project["project"]["dependencies"])
    specs += project["project"]["optional-dependencies"]["dev"]
    specs += project["build-system"]["requires"]
    return [Requirement(s) for s in specs]


def test_every_dependency_is_pinned_within_its_range() -> None:
    pins = _pins()
    problems = []
    for req in _requirements():
        pin = pins.get(canonicalize_name(req.name))
        if pin is None:
            problems.append(f"{req.name}: not in requirements.lock")
        elif not req.specifier.contains(pin, prereleases=True):
            problems.append(f"{req.name}: locked {pin}, pyproject asks {req.specifier}")
    assert not problems, "run `make lock` (or add the pins):\n" + "\n".join(problems)


def test_the_lock_pins_the_installer_itself() -> None:
    pins = _pins()
    for tool in ("pip", "setuptools", "wheel"):
        assert tool in pins, f"requirements.lock must pin {tool} (the install uses it)"
