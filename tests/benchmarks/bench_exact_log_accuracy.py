"""The exact log map's accuracy table, as ``tests/unit/test_exact_log.py`` measures it.

``tests/unit/test_exact_log.py`` asserts bounds on the log map's error against Kirsanov's exact
MMP (``tvb-gdist``) in ``make test``; its ``table()`` prints the measured errors per mesh (length,
direction, transport against the arrival tangent, flagged queries). This prints that table
through the benchmarks' writer, so that ``MESHDMP_MEASUREMENTS=1`` (``make measurements``) puts
it on docs/measurements.md stamped like every other table. Nothing is measured twice: the
table is the unit test's own function. Needs ``../shared/meshes`` (five of its seven meshes).
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from benchutil import SHARED_MESHES
from measurements import record_table

UNIT = Path(__file__).resolve().parents[1] / "unit" / "test_exact_log.py"


def _exact_log_tests():
    spec = importlib.util.spec_from_file_location("_exact_log_accuracy", UNIT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_exact_log_accuracy_table():
    if not SHARED_MESHES.is_dir():
        pytest.skip(f"real meshes not found: {SHARED_MESHES} is absent")
    table, _, notes = _exact_log_tests().table(SHARED_MESHES).partition("\n\n")
    title = "The exact log map against exact MMP with the points inserted as vertices"
    print(f"\n### {title}\n\n{table}\n\n{notes}\n", flush=True)
    record_table(title, table, [notes] if notes else [])
