"""The ``meshdmp`` dispatcher: ``--help`` from its table alone, a command's module imported only
when that command runs (or for ``meshdmp CMD --help``), and every command of the table really
registered by the module the table names."""

from __future__ import annotations

import argparse
import importlib
import os
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import pytest

from meshdmp.apps.cli import COMMANDS, main

#: libraries no command line needs before a command runs
HEAVY = ("zenoh", "matplotlib", "mpl_toolkits", "mcap", "pybullet", "viser", "msgspec", "fcl",
         "trimesh", "gdist")

SCRIPT = Path(sys.executable).with_name("meshdmp")  # the console script `make setup` installs


#: runs the console script and prints, as it exits, the names of every module it imported
_PROBE = """
import atexit, runpy, sys
atexit.register(lambda: print("MODULES " + " ".join(sorted(sys.modules)), file=sys.stderr))
sys.argv = sys.argv[1:]
runpy.run_path(sys.argv[0], run_name="__main__")
"""


def imported_modules(args: list[str]) -> tuple[set[str], subprocess.CompletedProcess]:
    """The modules a ``python`` script (``args[0]``, run with ``args[1:]``) has imported when it
    exits, and the finished process (its stderr without the module list)."""
    proc = subprocess.run([sys.executable, "-c", _PROBE, *args], capture_output=True, text=True,
                          timeout=120)
    head, _, tail = proc.stderr.rpartition("MODULES ")
    proc.stderr = head
    return set(tail.split()), proc


def _third_party(mods: set[str]) -> set[str]:
    return {m for m in mods if m.split(".")[0] in HEAVY}


def table_rows(help_text: str) -> dict[str, str]:
    """``meshdmp --help``'s command list: name -> one-line help (argparse's wrapping undone)."""
    rows: dict[str, str] = {}
    name = None
    for line in help_text.splitlines():
        if line.startswith("    ") and not line.startswith("     "):  # "    name  help"
            name, _, text = line.strip().partition(" ")
            rows[name] = text.strip()
        elif name and line.startswith("      "):  # a wrapped help line
            rows[name] += " " + line.strip()
        else:
            name = None
    return rows


def test_help_lists_every_command_without_importing_any_command_module(tmp_path):
    assert SCRIPT.exists(), f"{SCRIPT}: the console script is not installed (make setup)"
    mods, proc = imported_modules([str(SCRIPT), "--help"])
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert table_rows(proc.stdout) == {name: c.help for name, c in COMMANDS.items()}
    assert "meshdmp.apps.cli" in mods  # the probe did see the dispatcher
    assert not _third_party(mods), _third_party(mods)
    above_core = {m for m in mods if m.startswith(("meshdmp.apps.", "meshdmp.server",
                                                   "meshdmp.client", "meshdmp.protocol"))}
    assert above_core == {"meshdmp.apps.cli"}, above_core
    # beyond what `import meshdmp` (the core package) loads, the dispatcher adds only the
    # standard library (argparse ...) and meshdmp.apps itself
    core_script = tmp_path / "core.py"
    core_script.write_text("import meshdmp\n")
    core, proc = imported_modules([str(core_script)])
    assert proc.returncode == 0 and "meshdmp" in core, proc.stderr[-2000:]
    extra = {m for m in mods - core if m.split(".")[0] not in sys.stdlib_module_names}
    assert extra == {"meshdmp.apps", "meshdmp.apps.cli"}, extra


@pytest.mark.parametrize("module", sorted({c.module for c in COMMANDS.values()}))
def test_a_commands_help_imports_its_module_only(module):
    name = next(n for n, c in COMMANDS.items() if c.module == module)
    mods, proc = imported_modules([str(SCRIPT), name, "--help"])
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert f"usage: meshdmp {name}" in proc.stdout
    apps = {m for m in mods if m.startswith("meshdmp.apps.")}
    assert apps == {"meshdmp.apps.cli", module}, apps
    # the command modules import their heavy libraries inside the commands, not at the top
    assert not _third_party(mods), _third_party(mods)
    assert not {m for m in mods if m.startswith(("meshdmp.server", "meshdmp.client"))}


def test_every_command_in_the_table_is_registered_by_its_module():
    by_module: dict[str, set[str]] = defaultdict(set)
    for name, command in COMMANDS.items():
        by_module[command.module].add(name)
    for module, names in by_module.items():
        sub = argparse.ArgumentParser().add_subparsers()
        importlib.import_module(module).register(sub)
        assert set(sub.choices) == names, module  # none missing, none unlisted
        for name in names:
            assert sub.choices[name].get_default("func") is not None, name


def test_no_command_or_an_unknown_one_prints_the_table(capsys):
    assert main([]) == 2
    assert "paper" in capsys.readouterr().out
    with pytest.raises(SystemExit) as exc:
        main(["nonsense"])
    assert exc.value.code == 2
    assert "invalid choice: 'nonsense'" in capsys.readouterr().err


def test_a_command_runs_through_the_dispatcher_and_its_errors_are_one_line(tmp_path, capsys):
    bad = tmp_path / "demo.csv"
    bad.write_text("t,x,y\n0,0,0\n")
    assert main(["fit", "--mesh", "plane", "--demo", str(bad), "--out", str(tmp_path / "s.json")]) == 1
    err = capsys.readouterr().err
    assert err.startswith("meshdmp fit: error: ") and "header must start with t,x,y,z" in err
