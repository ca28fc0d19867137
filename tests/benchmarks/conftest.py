"""Benchmarks: collected from ``bench_*.py`` in this folder (and ``test_*.py``).

They are out of the default test run (``testpaths`` in pyproject.toml names only
``tests/unit`` and ``tests/integration``); run them with ``make bench``, i.e.
``pytest -q -s tests/benchmarks`` (``-s`` shows the printed tables).  Every
benchmark prints its baseline, measured in the same run, beside its figures.

Environment knobs (all optional):

``MESHDMP_BENCH_REPEAT``
    How many times each timed measurement is repeated (default 3; the median is
    reported).  The machine is shared: prefer ratios to absolute figures.

``MESHDMP_MEASUREMENTS``
    ``1``: every table printed through ``benchutil.print_table`` is also written onto
    docs/measurements.md, stamped with the command, commit and machine (a path instead of
    ``1`` writes that file); ``make measurements`` runs the benchmarks that feed the page.
"""

from __future__ import annotations

import pytest


def pytest_collect_file(file_path, parent):
    # pytest only looks at test_*.py; collect bench_*.py too (an explicitly named
    # file is already collected by pytest itself: do not collect it twice)
    if file_path.suffix == ".py" and file_path.name.startswith("bench_") and not parent.session.isinitpath(file_path):
        return pytest.Module.from_parent(parent, path=file_path)
    return None
