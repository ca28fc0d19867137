"""The generated measurements page: ``print_table`` records each table into docs/measurements.md
(here a page in a temporary folder) when ``MESHDMP_MEASUREMENTS`` says so.

Known answers: the page a sequence of writes must produce (each benchmark file one block, in the
order first written; a new run of a file replaces its block, never duplicates it; other blocks
untouched), and the stamp's parts taken from the machine and from git independently.
"""

from __future__ import annotations

import os
import re
import subprocess
import time
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"


@pytest.fixture()
def writer(monkeypatch, tmp_path):
    """``(measurements, benchutil, page)``: the modules as the benchmarks import them, recording to
    ``page``, with no table recorded yet by this "process"."""
    monkeypatch.syspath_prepend(str(BENCH))
    import benchutil
    import measurements

    page = tmp_path / "docs" / "measurements.md"
    monkeypatch.setenv("MESHDMP_MEASUREMENTS", str(page))
    monkeypatch.setattr(measurements, "_started", set())
    return measurements, benchutil, page


def _titles(text: str) -> list[str]:
    return re.findall(r"^### (.*)$", text, re.M)


def test_nothing_is_written_unless_asked(writer, monkeypatch, capsys):
    measurements, benchutil, page = writer
    for value in ("", "0"):
        monkeypatch.setenv("MESHDMP_MEASUREMENTS", value)
        benchutil.print_table("t", ["a"], [[1]])
    monkeypatch.delenv("MESHDMP_MEASUREMENTS")
    benchutil.print_table("t", ["a"], [[1]])
    assert not page.exists()
    assert capsys.readouterr().out.count("### t") == 3  # printed all the same
    monkeypatch.setenv("MESHDMP_MEASUREMENTS", "1")
    assert measurements.page_path() == measurements.ROOT / "docs" / "measurements.md"


def test_a_rerun_replaces_its_tables_and_keeps_the_others(writer, monkeypatch):
    measurements, benchutil, page = writer
    benchutil.print_table("first", ["case", "time"], [["a", "1.0 ms"]], ["note one"])
    benchutil.print_table("second", ["case", "time"], [["b", "2.0 ms"]])
    # another benchmark file's block, written by another process
    other = measurements.section("other table", "| x |\n|---|\n| 7 |", [], "cmd", "stamp")
    measurements.write_section(page, "bench_other.py", other, replace=True)
    text = page.read_text()
    assert _titles(text) == ["first", "second", "other table"]
    assert text.count("# Measurements") == 1 and "note one" in text
    assert text.count("<!-- measurements: begin test_measurements_page.py -->") == 1

    # a new run of this file (a new process): its block is replaced in place, old tables gone
    monkeypatch.setattr(measurements, "_started", set())
    benchutil.print_table("first", ["case", "time"], [["a", "3.0 ms"]])
    text = page.read_text()
    assert _titles(text) == ["first", "other table"]
    assert "3.0 ms" in text and "1.0 ms" not in text and "2.0 ms" not in text
    assert text.count("<!-- measurements: begin test_measurements_page.py -->") == 1
    assert text.count("<!-- measurements: end test_measurements_page.py -->") == 1
    assert "| 7 |" in text  # the other file's block as it was

    # and the other file's re-run replaces only its own block
    again = measurements.section("other table", "| x |\n|---|\n| 8 |", [], "cmd", "stamp")
    measurements.write_section(page, "bench_other.py", again, replace=True)
    text = page.read_text()
    assert _titles(text) == ["first", "other table"] and "| 8 |" in text and "| 7 |" not in text


def test_each_table_is_stamped_with_command_commit_and_machine(writer):
    measurements, benchutil, page = writer
    before = time.gmtime()
    benchutil.print_table("stamped", ["a", "b"], [[1, 2]])
    text = page.read_text()
    block = text[text.index("### stamped"):]
    # the command: this pytest node, as it can be run again
    node = os.environ["PYTEST_CURRENT_TEST"].rsplit(" ", 1)[0]
    assert f"-m pytest -q -s {node}`" in block and "MESHDMP_MEASUREMENTS" not in block
    # the commit, from git itself
    head = subprocess.run(["git", "-C", str(measurements.ROOT), "rev-parse", "--short=10", "HEAD"],
                          capture_output=True, text=True)
    if head.returncode == 0:
        assert f"commit `{head.stdout.strip()}" in block
    # the machine: CPU model and cores as /proc and the scheduler give them, the load average, the date
    cpu = next((ln.split(":", 1)[1].strip() for ln in Path("/proc/cpuinfo").read_text().splitlines()
                if ln.startswith("model name")), None) if Path("/proc/cpuinfo").exists() else None
    if cpu:
        assert cpu in block
    assert f"{len(os.sched_getaffinity(0))} cores" in block
    assert re.search(r"load average \d+\.\d\d / \d+\.\d\d / \d+\.\d\d", block)
    assert time.strftime("%Y-%m-%d", before) in block
    assert "| 1 | 2 |" in block


def test_the_command_outside_pytest_is_the_script_and_its_arguments(writer, monkeypatch):
    measurements, _, _ = writer
    monkeypatch.delenv("PYTEST_CURRENT_TEST")
    monkeypatch.setenv("MESHDMP_BENCH_REPEAT", "1")
    monkeypatch.setattr("sys.argv", [str(BENCH / "bench_x.py"), "--baseline", "/tmp/base dir"])
    assert measurements.command() == (
        "MESHDMP_BENCH_REPEAT=1 .venv/bin/python tests/benchmarks/bench_x.py --baseline '/tmp/base dir'")
