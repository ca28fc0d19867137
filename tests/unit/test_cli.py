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

import numpy as np
import pytest

from meshdmp.apps.cli import COMMANDS, command_parser, main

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


# -------------------------------------------------------------------- values with a leading minus
#: a centre with a negative coordinate, as a user types it (the issue's)
NEG = "-0.002,1.797,0.907"


def _one_value_options():
    """(command, option, value typed, value parsed) for every option of every command that takes
    one value: a number typed with a leading minus for numbers, a coordinate list otherwise."""
    for name in COMMANDS:
        sub = command_parser(name)._subparsers._group_actions[0].choices[name]
        for a in sub._actions:
            if not a.option_strings or a.nargs is not None or a.choices:
                continue
            if a.type is float:
                yield name, a, "-1e-3", -1e-3
            elif a.type is int:
                yield name, a, "-3", -3
            else:
                typed = "fender=" + NEG if a.metavar == "MESH=X,Y,Z" else NEG
                yield name, a, typed, typed


ONE_VALUE = list(_one_value_options())


def _parsed_through_main(monkeypatch, argv: list[str]) -> argparse.Namespace:
    """``main(argv)`` as the console script runs it, up to the command's function, which is
    replaced by one that keeps the parsed arguments (plan, stream, serve, bridge ... need a
    server, a stream or a robot to run)."""
    from meshdmp.apps import cli

    seen: list[argparse.Namespace] = []
    real = cli.command_parser

    def keeping(name: str) -> argparse.ArgumentParser:
        parser = real(name)
        parser._subparsers._group_actions[0].choices[name].set_defaults(
            func=lambda args: seen.append(args) or 0)
        return parser

    monkeypatch.setattr(cli, "command_parser", keeping)
    assert main(argv) == 0
    return seen[0]


def _fill_required(name: str, skip: argparse.Action) -> list[str]:
    sub = command_parser(name)._subparsers._group_actions[0].choices[name]
    argv = []
    for a in sub._actions:
        if a is skip:
            continue
        if not a.option_strings and a.dest != "help":
            argv.append(sorted(a.choices)[0] if a.choices else "s")
        elif a.required:
            argv += [a.option_strings[0], "x"]
    return argv


def test_every_coordinate_option_is_among_the_one_value_options():
    # (each is then typed with a leading minus below, as is every other one-value option)
    coords = {(n, a.option_strings[-1]) for n, a, _, _ in ONE_VALUE if "X,Y,Z" in str(a.metavar)}
    assert coords >= {("fit", "--centre"), ("rollout", "--start"), ("rollout", "--centre"),
                      ("plan", "--start"), ("plan", "--centre"), ("stream", "--start"),
                      ("stream", "--centre"), ("warmup", "--centre"), ("serve", "--warm"),
                      ("bridge", "--part-pose")}


@pytest.mark.parametrize("name, action, typed, want", ONE_VALUE,
                         ids=[f"{n}{a.option_strings[-1]}" for n, a, _, _ in ONE_VALUE])
def test_a_leading_minus_is_taken_as_typed(monkeypatch, name, action, typed, want):
    opt = action.option_strings[-1]
    args = _parsed_through_main(monkeypatch, [name, *_fill_required(name, action), opt, typed])
    got = getattr(args, action.dest)
    assert (got[-1] if action.__class__.__name__ == "_AppendAction" else got) == want


def test_leading_minus_spellings(monkeypatch):
    base = ["plan", "--mesh", "m", "--skill", "s"]
    for argv in (["--centre", NEG], ["--centre=" + NEG], ["--cen", NEG], ["--centre", "-.5,-1e-3,+2"]):
        args = _parsed_through_main(monkeypatch, base + argv)
        assert args.centre == argv[-1].split("=")[-1]
    # an option is still an option: a value is missing, said as argparse says it
    with pytest.raises(SystemExit):
        main(base + ["--centre", "--start", NEG])
    # `--` ends the options: what follows is left alone
    from meshdmp.apps.cli import negative_values

    parser = command_parser("bridge")
    assert negative_values(parser, ["bridge", "--", "--part-pose", NEG]) == \
        ["bridge", "--", "--part-pose", NEG]


def test_fit_and_rollout_take_negative_coordinates_as_typed(tmp_path, capsys):
    """The issue's spelling, run for real: a fit centred and a rollout started at points with
    negative coordinates on the built-in plane (z = 0)."""
    from meshdmp import MeshDMP

    skill = tmp_path / "s.json"
    assert main(["fit", "--mesh", "plane", "--demo", "figure8", "--amplitude", "0.02",
                 "--centre", "-0.3,-0.2,0", "--out", str(skill)]) == 0, capsys.readouterr().err
    np.testing.assert_allclose(MeshDMP.load(skill).centre_, [-0.3, -0.2, 0.0], atol=1e-12)
    out = tmp_path / "r.csv"
    assert main(["rollout", "--skill", str(skill), "--mesh", "plane", "--centre", "-0.5,0.1,0",
                 "--start", "-0.52,0.1,0", "--duration", "0.2", "--out", str(out)]) == 0
    first = np.loadtxt(out, delimiter=",", skiprows=1, max_rows=1)
    np.testing.assert_allclose(first[1:4], [-0.52, 0.1, 0.0], atol=1e-9)


def test_demo_help_says_what_the_demo_runs(capsys):
    """`meshdmp demo --help` names the part, the pattern and the gains the demo uses (it once
    said the 0.4 m panel and the figure-8 after the demo had moved to the fender)."""
    from meshdmp import surfaces
    from meshdmp.apps import demo

    with pytest.raises(SystemExit):
        main(["demo", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    el = surfaces.FENDER_ELLIPSE
    assert f"built-in {demo.MESH}" in text and "ellipse" in text
    assert f"ratio {el['ratio']:g}" in text and f"{el['period']:g} s period" in text
    assert f"alpha {demo.DEMO_ALPHA:g}, N {demo.DEMO_N_BASIS}" in text
    assert "panel" not in text.split("--local")[0]
