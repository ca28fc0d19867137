"""The paper's experiments (`meshdmp paper`), their tables printed as benchmark tables.

Runs ``meshdmp paper --out TMP`` (``MESHDMP_BENCH_PAPER_QUICK=1`` adds ``--quick``: dt = 2 ms,
short fender runs, no 24k torus; ``MESHDMP_BENCH_PAPER_ONLY="paper_surface fig2"`` picks
experiments) as a user runs it, reads the ``results.json`` it writes, and prints each
experiment's rows and notes through :func:`benchutil.print_table`, so that
``MESHDMP_MEASUREMENTS=1`` (``make measurements``) puts them on docs/measurements.md. The
paper's own figures are in each experiment's notes. Experiments whose meshes are absent
(``../shared/meshes``) are printed as skipped, as the command prints them.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from benchutil import print_table


def _cell(v) -> str:
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.3g}"
    if isinstance(v, (list, tuple)):
        return ", ".join(_cell(x) for x in v)
    return str(v)


def test_paper_experiments(tmp_path: Path) -> None:
    cmd = [str(Path(sys.executable).with_name("meshdmp")), "paper", "--out", str(tmp_path)]
    if os.environ.get("MESHDMP_BENCH_PAPER_QUICK") == "1":
        cmd.append("--quick")
    only = os.environ.get("MESHDMP_BENCH_PAPER_ONLY", "").split()
    if only:
        cmd += ["--only", *only]
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    for r in json.loads((tmp_path / "results.json").read_text()):
        headers: list[str] = []
        for row in r["rows"]:
            headers += [k for k in row if k not in headers]
        notes = [f"note: {n}" for n in r["notes"]]
        if r.get("skipped"):
            notes.insert(0, f"SKIPPED: {r['skipped']}")
        notes.append(f"`{' '.join(['meshdmp', *cmd[1:2], *cmd[4:]])}`: {r['name']} took {r['seconds']:.1f} s")
        print_table(f"{r['name']}: {r['title']}", headers or ["(no rows)"],
                    [[_cell(row.get(h, "")) for h in headers] for row in r["rows"]], notes)
