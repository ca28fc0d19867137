"""Every relative link in README.md and docs/*.md points at a file (and heading) that exists.

Links are Markdown's ``[text](target)`` and ``![alt](target)``; web links (``http(s)://``,
``mailto:``) are not followed. A ``#anchor`` into a Markdown file must name one of its
headings, slugged as GitHub does (lower case, punctuation dropped, spaces to hyphens).
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")
FENCE = re.compile(r"^```.*?^```", re.S | re.M)


def slug(heading: str) -> str:
    """GitHub's anchor of a Markdown heading."""
    text = re.sub(r"[`*_]", "", heading.strip().lower())
    return re.sub(r"[^\w\- ]", "", text).replace(" ", "-")


def anchors(page: Path) -> set[str]:
    text = FENCE.sub("", page.read_text(encoding="utf-8"))
    return {slug(m.group(1)) for m in re.finditer(r"^#+\s+(.*)$", text, re.M)}


def links(page: Path) -> list[str]:
    return LINK.findall(FENCE.sub("", page.read_text(encoding="utf-8")))


def test_slug_is_githubs():
    assert slug("Skill store: SQLite or PostgreSQL") == "skill-store-sqlite-or-postgresql"
    assert slug("Reproducing the paper (`meshdmp paper`)") == "reproducing-the-paper-meshdmp-paper"


def test_the_pages_exist():
    names = {p.name for p in PAGES}
    assert {"README.md", "geometry.md", "skills.md", "service.md", "robot.md", "hardening.md",
            "meshes.md", "measurements.md"} <= names


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_relative_links_resolve(page: Path):
    broken = []
    for target in links(page):
        if re.match(r"^(https?:|mailto:)", target):
            continue
        path, _, anchor = target.partition("#")
        file = (page.parent / path).resolve() if path else page
        if not file.exists():
            broken.append(f"{target}: no file {file}")
        elif anchor and file.suffix == ".md" and anchor not in anchors(file):
            broken.append(f"{target}: no heading #{anchor} in {file.name}")
    assert not broken, f"{page.name}: broken links:\n" + "\n".join(broken)
