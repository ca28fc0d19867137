"""The import contract: dependencies flow one way, L3 apps -> L2 server | client -> L1 protocol
-> L0 core (README.md, "Layout").

One file over ~600 lines on purpose: the contract is one walker over the tree, its rules, and
the self-tests that show each rule failing on a made-up tree; split, a rule and its self-test
would live apart.

Every module of the package is parsed (no import runs) and every import in it is counted: at
module level, inside functions and under ``if TYPE_CHECKING`` (which never runs, yet says the
module needs the other to be read: two modules that name each other's types are one module in
two files, so those imports count for cycles too). The rules:

- ``layer``: core (``meshdmp/*.py``) imports nothing above it; protocol imports only core;
  server imports neither client nor apps; client imports neither server nor apps;
- ``library``: a heavy library stays in the layers it serves (pyproject says which: zenoh/mcap
  not in the core, matplotlib only in apps, the Foxglove schema checks only in the protocol,
  pybullet and viser only in the client and apps, python-fcl only in the core's clearance check);
- ``cycle``: no import cycle among modules (function-level and ``TYPE_CHECKING`` imports
  included);
- ``private-name``: no ``from m import _x`` from another module, no ``m._x`` on an imported
  module, no ``obj._x`` on an object other than ``self``/``cls`` unless this module defines
  ``_x`` itself (a few library idioms are allowed below, each with its reason);
- ``private-module``: a private module (``_exp_map.py``) is imported only from its own package
  (and the same layer);
- ``all``: ``__all__`` is a literal list or tuple of strings;
- ``one-module``: quaternion and point-triangle routines are defined only in
  ``meshdmp/rotations.py`` and ``meshdmp/_bvh.py``;
- ``app-in-tests``: applications are not libraries: a test imports an application module
  only if it is a test of that application (:data:`APP_TESTS`), and then only names the module
  defines itself; helpers and fixtures come from the core, protocol, server or client layers
  or the tests' own helpers.

The checker runs on the real tree (the test that matters) and on a synthetic package holding
one violation of each rule (so that a checker that sees nothing cannot pass).
"""

from __future__ import annotations

import ast
import re
import tomllib
from collections import defaultdict
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def package_dirs(root: Path = ROOT) -> dict[str, str]:
    """Source folder -> import name, read from pyproject's ``[tool.setuptools.package-dir]``
    (the one place the mapping is written)."""
    with open(root / "pyproject.toml", "rb") as f:
        mapping = tomllib.load(f)["tool"]["setuptools"]["package-dir"]
    return {folder: name for name, folder in mapping.items()}


#: source folder -> import name
PACKAGE_DIRS = package_dirs()

LAYERS = ("core", "protocol", "server", "client", "apps")

#: what each layer may import from the package (besides itself)
MAY_IMPORT = {
    "core": {"core"},
    "protocol": {"core"},
    "server": {"core", "protocol"},
    "client": {"core", "protocol"},
    "apps": set(LAYERS),
}

#: top-level library -> the layers that may import it (libraries not listed: any layer)
LIBRARY_LAYERS = {
    "zenoh": {"protocol", "server", "client", "apps"},
    "mcap": {"protocol", "server", "client", "apps"},
    "matplotlib": {"apps"},
    "mpl_toolkits": {"apps"},
    "pybullet": {"client", "apps"},
    "pybullet_data": {"client", "apps"},
    "viser": {"client", "apps"},
    "google": {"protocol"},    # protobuf: recordings against Foxglove's schema definitions
    "jsonschema": {"protocol"},  # (protocol/recording_check.py)
    "foxglove_schemas_protobuf": {"protocol"},
    "fcl": {"core", "apps"},   # the tool-body clearance check (meshdmp/clearance.py)
    "cryptography": {"protocol", "server", "apps"},  # certificates: made, and checked
    "rosbags": {"protocol"},   # ROS 2 CDR and type hashes (protocol/ros2.py)
    "xxhash": {"protocol"},    # rmw_zenoh's GIDs (protocol/ros2.py)
}

#: ``x._name`` accesses that are a library's public API despite the underscore
ALLOWED_PRIVATE_ATTRIBUTES = {
    "_replace": "namedtuple's documented API (copy with fields replaced)",
    "_asdict": "namedtuple's documented API",
    "_fields": "namedtuple's documented API",
    "_make": "namedtuple's documented API",
    "_exit": "os._exit: leave a forked child without running the parent's atexit handlers",
    # argparse has no public way to list a parser's options (apps/cli.py's
    # negative_values reads them to take `--centre -0.1,2,3` as typed)
    "_actions": "argparse: a parser's actions (no public accessor)",
    "_SubParsersAction": "argparse: the class of add_subparsers()' action (no public name)",
}

#: the one module for each piece of mathematics that must not be written twice
ONE_MODULE = {
    "rotations": ("meshdmp.rotations", re.compile(r"quat|slerp|(^|_)q(mul|rot|conj|inv|exp|log)(_|$)",
                                                  re.IGNORECASE)),
    "closest point": ("meshdmp._bvh", re.compile(r"point_triangle|closest_on_triangle|"
                                                 r"closest_point_on_triangle|triangle_distance",
                                                 re.IGNORECASE)),
}


@dataclass(frozen=True)
class Import:
    """One import statement's effect: ``target`` (a module, or a name in ``target``)."""

    target: str            # the module imported (the most specific known module)
    names: tuple[str, ...]  # names taken from it by ``from target import ...`` (else ())
    line: int
    type_checking: bool    # under ``if TYPE_CHECKING:`` (never runs)


@dataclass
class Module:
    name: str
    path: Path
    rel: str               # the path as reported: relative to the checked root
    layer: str
    tree: ast.Module
    imports: list[Import] = field(default_factory=list)

    def violation(self, line: int, rule: str, message: str) -> "Violation":
        return Violation(self.rel, line, rule, message)


@dataclass(frozen=True, order=True)
class Violation:
    path: str
    line: int
    rule: str
    message: str

    def __str__(self) -> str:
        return f"{self.path}:{self.line}: [{self.rule}] {self.message}"


def layer_of(module: str) -> str:
    """The layer of an import name of the package."""
    parts = module.split(".")
    if len(parts) > 1 and parts[1] in ("apps", "protocol", "server", "client"):
        return parts[1]
    return "core"


def discover(root: Path, package_dirs: dict[str, str] = PACKAGE_DIRS) -> dict[str, Module]:
    """Every ``.py`` file of the package under ``root``, parsed, by import name."""
    found: dict[str, Module] = {}
    for folder, prefix in package_dirs.items():
        base = root / folder
        for path in sorted(base.rglob("*.py")):
            rel = path.relative_to(base).with_suffix("").parts
            if rel[-1] == "__init__":
                rel = rel[:-1]
            name = ".".join((prefix, *rel))
            if layer_of(name) != layer_of(prefix):
                raise AssertionError(f"{path}: {name} would not be installed from this folder "
                                     f"(pyproject's package-dir)")
            if name in found:  # e.g. meshdmp/protocol/x.py would shadow protocol/x.py
                raise AssertionError(f"{path} and {found[name].path} are both {name}")
            found[name] = Module(name, path, str(path.relative_to(root)), layer_of(name),
                                 ast.parse(path.read_text(), filename=str(path)))
    for mod in found.values():
        mod.imports = _imports(mod, found)
    return found


def _is_package(mod: Module) -> bool:
    return mod.path.name == "__init__.py"


def _type_checking_lines(tree: ast.Module) -> set[int]:
    """Line numbers of the statements under ``if TYPE_CHECKING:`` (or ``typing.TYPE_CHECKING``)."""
    lines: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If):
            test = node.test
            name = test.id if isinstance(test, ast.Name) else \
                test.attr if isinstance(test, ast.Attribute) else None
            if name == "TYPE_CHECKING":
                for stmt in node.body:
                    for sub in ast.walk(stmt):
                        if hasattr(sub, "lineno"):
                            lines.add(sub.lineno)
    return lines


def _imports(mod: Module, known: dict[str, Module]) -> list[Import]:
    guarded = _type_checking_lines(mod.tree)
    package = mod.name if _is_package(mod) else mod.name.rpartition(".")[0]
    out: list[Import] = []
    for node in ast.walk(mod.tree):
        tc = getattr(node, "lineno", -1) in guarded
        if isinstance(node, ast.Import):
            for alias in node.names:
                out.append(Import(alias.name, (), node.lineno, tc))
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)] if node.level > 1 else base
                source = ".".join(base + ([node.module] if node.module else []))
            else:
                source = node.module or ""
            plain: list[str] = []
            for alias in node.names:
                sub = f"{source}.{alias.name}"
                if sub in known:  # `from pkg import module`
                    out.append(Import(sub, (), node.lineno, tc))
                else:
                    plain.append(alias.name)
            if plain or source not in known:
                out.append(Import(source, tuple(plain), node.lineno, tc))
    return out


def _internal(name: str) -> bool:
    return name == "meshdmp" or name.startswith("meshdmp.")


# ------------------------------------------------------------------------------------ rules
def check_layers(mod: Module, mods: dict[str, Module]) -> Iterator[Violation]:
    for imp in mod.imports:
        if _internal(imp.target):
            target_layer = layer_of(imp.target)
            if target_layer != mod.layer and target_layer not in MAY_IMPORT[mod.layer]:
                yield mod.violation(imp.line, "layer", f"{mod.layer} module {mod.name} imports "
                                    f"{imp.target} ({target_layer})")
        else:
            top = imp.target.split(".")[0]
            if top in LIBRARY_LAYERS and mod.layer not in LIBRARY_LAYERS[top]:
                yield mod.violation(imp.line, "library", f"{mod.layer} module {mod.name} imports "
                                    f"{imp.target} (allowed in: "
                                    f"{', '.join(sorted(LIBRARY_LAYERS[top]))})")


def find_cycles(mods: dict[str, Module]) -> list[list[str]]:
    """The import graph's strongly connected components with a cycle (Tarjan), each as one
    cycle through its modules, ``[a, b, ..., a]``."""
    graph: dict[str, set[str]] = defaultdict(set)
    for mod in mods.values():
        for imp in mod.imports:
            if imp.target in mods:
                graph[mod.name].add(imp.target)
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    sccs: list[list[str]] = []

    def strongconnect(v: str) -> None:  # recursion depth <= number of modules (~100)
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                strongconnect(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1 or v in graph[v]:
                sccs.append(sorted(comp))

    for v in sorted(mods):
        if v not in index:
            strongconnect(v)
    cycles = []
    for comp in sccs:  # a shortest path back to the first module, inside the component
        start, members = comp[0], set(comp)
        prev: dict[str, str] = {}
        frontier, seen = [start], {start}
        found = None
        while frontier and found is None:
            nxt = []
            for v in frontier:
                for w in sorted(graph[v] & members):
                    if w == start:
                        found = v
                        break
                    if w not in seen:
                        seen.add(w)
                        prev[w] = v
                        nxt.append(w)
                if found is not None:
                    break
            frontier = nxt
        path = [start]
        v = found
        while v is not None and v != start:
            path.insert(1, v)
            v = prev.get(v)
        cycles.append(path + [start])
    return cycles


def check_cycles(mods: dict[str, Module]) -> Iterator[Violation]:
    for cycle in find_cycles(mods):
        steps = []
        for a, b in zip(cycle, cycle[1:]):
            edge = min((i for i in mods[a].imports if i.target == b), key=lambda i: (i.type_checking, i.line))
            only_typing = ", TYPE_CHECKING" if edge.type_checking else ""
            steps.append(f"{a} ({mods[a].rel}:{edge.line}{only_typing}) -> {b}")
        first = mods[cycle[0]]
        line = min(i.line for i in first.imports if i.target == cycle[1])
        yield first.violation(line, "cycle", "; ".join(steps))


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def _own_names(tree: ast.Module) -> set[str]:
    """Names this module defines: functions, classes, assigned names and attributes."""
    own: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            own.add(node.name)
        elif isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
            own.add(node.id)
        elif isinstance(node, ast.Attribute) and isinstance(node.ctx, (ast.Store, ast.Del)):
            own.add(node.attr)
        elif isinstance(node, ast.arg):
            own.add(node.arg)
        elif isinstance(node, ast.keyword) and node.arg:
            own.add(node.arg)  # e.g. namedtuple/dataclass construction by keyword
    return own


def _module_aliases(mod: Module, mods: dict[str, Module]) -> dict[str, str]:
    """Local names bound to imported modules: ``import a.b as m`` -> {m: a.b}, ``import a.b``
    -> {a: a}, ``from pkg import module`` -> {module: pkg.module}."""
    aliases: dict[str, str] = {}
    for node in ast.walk(mod.tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.asname:
                    aliases[alias.asname] = alias.name
                else:
                    top = alias.name.split(".")[0]
                    aliases[top] = top
        elif isinstance(node, ast.ImportFrom):
            for imp in mod.imports:
                if imp.line == node.lineno and not imp.names:
                    for alias in node.names:
                        if imp.target.endswith("." + alias.name):
                            aliases[alias.asname or alias.name] = imp.target
    return aliases


def check_private_names(mod: Module, mods: dict[str, Module]) -> Iterator[Violation]:
    for imp in mod.imports:
        for name in imp.names:
            if _private(name) and imp.target != mod.name:
                yield mod.violation(imp.line, "private-name", f"from {imp.target} import {name}")
    aliases = _module_aliases(mod, mods)
    own = _own_names(mod.tree)
    for node in ast.walk(mod.tree):
        if not (isinstance(node, ast.Attribute) and _private(node.attr)) or \
                node.attr in ALLOWED_PRIVATE_ATTRIBUTES:
            continue
        value = node.value
        if isinstance(value, ast.Name) and value.id in ("self", "cls"):
            continue
        if isinstance(value, ast.Name) and value.id in aliases:
            yield mod.violation(node.lineno, "private-name", f"{ast.unparse(node)}: a private "
                                f"name of module {aliases[value.id]}")
        elif node.attr not in own:
            yield mod.violation(node.lineno, "private-name", f"{ast.unparse(node)}: {node.attr} "
                                f"is not defined in {mod.name} (another module's private "
                                f"attribute)")


def check_private_modules(mod: Module, mods: dict[str, Module]) -> Iterator[Violation]:
    for imp in mod.imports:
        target = imp.target
        if not (_internal(target) and _private(target.rpartition(".")[2])):
            continue
        package = target.rpartition(".")[0]
        inside = mod.name == package or mod.name.startswith(package + ".")
        if not inside or mod.layer != layer_of(target):
            yield mod.violation(imp.line, "private-module", f"{mod.name} imports the private "
                                f"module {target} from outside its package {package}")


def check_all(mod: Module, mods: dict[str, Module]) -> Iterator[Violation]:
    for node in ast.walk(mod.tree):
        targets = node.targets if isinstance(node, ast.Assign) else \
            [node.target] if isinstance(node, (ast.AugAssign, ast.AnnAssign)) else []
        if not any(isinstance(t, ast.Name) and t.id == "__all__" for t in targets):
            continue
        value = node.value
        literal = isinstance(value, (ast.List, ast.Tuple)) and all(
            isinstance(e, ast.Constant) and isinstance(e.value, str) for e in value.elts)
        if not literal or isinstance(node, ast.AugAssign):
            yield mod.violation(node.lineno, "all", f"__all__ must be a literal list of "
                                f"strings, got {ast.unparse(node)[:60]!r}")


def check_one_module(mod: Module, mods: dict[str, Module]) -> Iterator[Violation]:
    for node in ast.walk(mod.tree):
        if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            continue
        for what, (home, pattern) in ONE_MODULE.items():
            if mod.name != home and pattern.search(node.name):
                yield mod.violation(node.lineno, "one-module",
                                    f"{node.name}(): {what} code belongs in {home}")


#: the rules checked module by module (the cycle check looks at the whole graph)
PER_MODULE = (check_layers, check_private_names, check_private_modules, check_all,
              check_one_module)


def violations(root: Path, package_dirs: dict[str, str] = PACKAGE_DIRS) -> list[Violation]:
    mods = discover(root, package_dirs)
    found = [v for mod in mods.values() for check in PER_MODULE for v in check(mod, mods)]
    return sorted(found + list(check_cycles(mods)))


#: the tests of an application: test file (under tests/) -> the application modules (of
#: meshdmp.apps) it tests, the only ones it may import. Any other test takes its helpers and
#: fixtures from a lower layer or the tests' own helpers (tests/integration/_*.py).
APP_TESTS: dict[str, set[str]] = {
    "integration/test_bridge_iiwa.py": {"bridge_cmd", "cli"},  # `meshdmp bridge`'s options
    "integration/test_demo.py": {"demo"},                      # `meshdmp demo`
    "integration/test_listen_without_access_control.py": {"serve"},
    "integration/test_service.py": {"cli", "client_cmds"},     # the client commands
    "integration/test_service_demo.py": {"demo"},
    "unit/test_cell_config.py": {"cli", "serve"},              # `meshdmp serve --cell`
    "unit/test_cli.py": {"cli", "demo"},
    "unit/test_demonstration.py": {"cli"},                     # `meshdmp fit --demo FILE`
    "unit/test_dmp.py": {"cli"},                               # `meshdmp fit`, `rollout`
    "unit/test_dmp_generalisation.py": {"cli"},
    "unit/test_iiwa.py": {"paper_iiwa", "plots"},              # `meshdmp paper`'s iiwa row, figures
    "unit/test_plots.py": {"plots"},
    "unit/test_recording.py": {"cli", "plots"},                # `meshdmp inspect`
}


def _defined_names(tree: ast.Module) -> set[str]:
    """Names a module defines at its top level (functions, classes, assignments), not those it
    imports."""
    names: set[str] = set()
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            names.add(node.name)
        elif isinstance(node, (ast.Assign, ast.AnnAssign)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            names.update(n.id for t in targets for n in ast.walk(t) if isinstance(n, ast.Name))
    return names


def check_tests_import_apps(tests: Path, mods: dict[str, Module],
                            app_tests: dict[str, set[str]] = APP_TESTS) -> list[Violation]:
    """The ``app-in-tests`` rule over every ``.py`` file under ``tests``."""
    found = []
    for path in sorted(tests.rglob("*.py")):
        rel = str(path.relative_to(tests))
        test = Module(rel, path, f"{tests.name}/{rel}", "tests",
                      ast.parse(path.read_text(), filename=str(path)))
        for imp in _imports(test, mods):
            app = mods.get(imp.target)
            if app is None or app.layer != "apps" or app.name == "meshdmp.apps":
                continue
            short = app.name.removeprefix("meshdmp.apps.")
            if short not in app_tests.get(rel, set()):
                found.append(test.violation(imp.line, "app-in-tests", f"{rel} imports the "
                             f"application module {app.name}: only its tests do (APP_TESTS); "
                             "take helpers and fixtures from the core, protocol, server or client "
                             "layers or the tests' own helpers"))
                continue
            foreign = sorted(set(imp.names) - _defined_names(app.tree))
            if foreign:
                found.append(test.violation(imp.line, "app-in-tests", f"{rel} takes "
                             f"{', '.join(foreign)} from {app.name}, which does not define "
                             "it: import it from where it is defined"))
    return sorted(found)


# ------------------------------------------------------------------------------------ tests
def test_the_package_keeps_the_import_contract():
    found = violations(ROOT)
    mods = discover(ROOT)
    assert {m.layer for m in mods.values()} == set(LAYERS)  # every layer was seen
    assert len(mods) > 40 and sum(len(m.imports) for m in mods.values()) > 400
    report = "\n".join(str(v) for v in found)
    assert not found, f"{len(found)} import-contract violations:\n{report}"


def test_no_test_takes_helpers_or_fixtures_from_an_application():
    found = check_tests_import_apps(ROOT / "tests", discover(ROOT))
    assert not found, f"{len(found)} tests import an application:\n" + "\n".join(map(str, found))
    assert all((ROOT / "tests" / rel).is_file() for rel in APP_TESTS), "APP_TESTS names a lost file"


def test_the_checker_reports_tests_taking_helpers_from_an_application(tmp_path):
    files = {
        "meshdmp/__init__.py": "",
        "meshdmp/experiment.py": "def cycles():\n    pass\n",
        "apps/__init__.py": "",
        "apps/paper.py": "from meshdmp.experiment import cycles\nEXPERIMENTS = {}\ndef run():\n    pass\n",
        "apps/demo.py": "def main():\n    pass\n",
        "tests/unit/test_scans.py": "from meshdmp.apps.paper import run\n",  # not a test of paper
        "tests/unit/test_paper.py": ("from meshdmp.apps.paper import EXPERIMENTS, run, cycles\n"
                                     "from meshdmp.apps import demo\n"
                                     "from meshdmp.experiment import cycles\n"
                                     "import meshdmp.apps\n"),
        "tests/integration/_server.py": "import meshdmp.apps.demo\n",  # a fixture from the demo
    }
    for rel, text in files.items():
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(text)
    found = check_tests_import_apps(tmp_path / "tests", discover(tmp_path),
                                    {"unit/test_paper.py": {"paper"}})
    assert [(v.path, v.line) for v in found] == [
        ("tests/integration/_server.py", 1), ("tests/unit/test_paper.py", 1),
        ("tests/unit/test_paper.py", 2), ("tests/unit/test_scans.py", 1)]
    assert "takes cycles from meshdmp.apps.paper, which does not define it" in found[1].message


BAD_TREE = {
    # core reaches up to the protocol and the server (inside a function), and imports zenoh
    "meshdmp/__init__.py": "from .mesh import Mesh\n__all__ = sorted(['Mesh'])\n",
    "meshdmp/mesh.py": (
        "import numpy as np\n"
        "from ._kernels import kernel\n"
        "class Mesh:\n"
        "    def _own(self):\n"
        "        return self._cache\n"
        "    def log(self):\n"
        "        from .dmp import MeshDMP\n"  # mesh -> dmp -> mesh: a cycle
        "        return MeshDMP\n"
    ),
    "meshdmp/dmp.py": (
        "from meshdmp.mesh import Mesh\n"
        "def plan():\n"
        "    import zenoh\n"
        "    from meshdmp.protocol import keys\n"
        "    return keys, zenoh\n"
        "def qmul(a, b):\n"
        "    return a\n"
    ),
    "meshdmp/_kernels.py": "def kernel():\n    pass\ndef _helper():\n    pass\n",
    "meshdmp/rotations.py": "def slerp(a, b, t):\n    return a\n",
    "apps/__init__.py": "",
    "apps/plots.py": "import matplotlib\nfrom meshdmp.client import bridge\n",
    "protocol/__init__.py": "",
    "protocol/keys.py": "from meshdmp.server import service\nimport matplotlib.pyplot\n",
    "server/__init__.py": "",
    "server/service.py": (
        "from meshdmp.client.bridge import Bridge\n"
        "from meshdmp._kernels import kernel\n"
        "from meshdmp._kernels import _helper\n"
        "import meshdmp.mesh as m\n"
        "def f(obj):\n"
        "    return m._cache, obj._secret, obj._replace(a=1)\n"
    ),
    "client/__init__.py": "",
    "client/bridge.py": (
        "import viser\n"
        "import pybullet\n"
        "from meshdmp.apps import plots\n"
        "class Bridge:\n"
        "    pass\n"
        "def _slerp(a, b, t):\n"
        "    return a\n"
        "def point_triangle_distance(p, a, b, c):\n"
        "    return 0.0\n"
    ),
}


@pytest.fixture
def bad_tree(tmp_path):
    for rel, text in BAD_TREE.items():
        p = tmp_path / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)
    return tmp_path


def test_the_checker_reports_each_kind_of_violation(bad_tree):
    found = violations(bad_tree)
    got = {(v.path, v.line, v.rule) for v in found}
    expected = {
        ("meshdmp/dmp.py", 3, "library"),          # zenoh in the core
        ("meshdmp/dmp.py", 4, "layer"),            # core -> protocol, inside a function
        ("protocol/keys.py", 1, "layer"),          # protocol -> server
        ("protocol/keys.py", 2, "library"),        # matplotlib outside apps
        ("server/service.py", 1, "layer"),         # server -> client
        ("client/bridge.py", 3, "layer"),          # client -> apps
        ("server/service.py", 2, "private-module"),  # meshdmp._kernels from the server
        ("server/service.py", 3, "private-module"),
        ("server/service.py", 3, "private-name"),  # from meshdmp._kernels import _helper
        ("server/service.py", 6, "private-name"),  # m._cache and obj._secret
        ("meshdmp/__init__.py", 2, "all"),         # sorted([...])
        ("meshdmp/dmp.py", 6, "one-module"),       # qmul outside rotations
        ("client/bridge.py", 6, "one-module"),     # _slerp outside rotations
        ("client/bridge.py", 8, "one-module"),     # point-triangle outside _bvh
    }
    assert expected <= got, "missed:\n" + "\n".join(map(str, sorted(expected - got)))
    # nothing the synthetic tree does right is reported: the core's own private module, the
    # class's own attribute, namedtuple's _replace, matplotlib in apps, viser/pybullet in the
    # client, slerp inside rotations
    allowed_lines = {("meshdmp/mesh.py", 2), ("meshdmp/mesh.py", 5), ("apps/plots.py", 1),
                     ("client/bridge.py", 1), ("client/bridge.py", 2), ("meshdmp/rotations.py", 1)}
    wrong = [v for v in found if (v.path, v.line) in allowed_lines]
    assert not wrong, "\n".join(map(str, wrong))
    # both private-name accesses on line 6 are reported, and _replace is not
    line6 = [v.message for v in found if (v.path, v.line, v.rule) == ("server/service.py", 6, "private-name")]
    assert len(line6) == 2 and any("m._cache" in s for s in line6) and any("obj._secret" in s for s in line6)
    # the cycles mesh -> dmp -> mesh (through the function-level import) and apps.plots ->
    # client.bridge -> apps.plots, each with the lines of its imports
    cycles = sorted(v.message for v in found if v.rule == "cycle")
    assert cycles == [
        "meshdmp.apps.plots (apps/plots.py:2) -> meshdmp.client.bridge; "
        "meshdmp.client.bridge (client/bridge.py:3) -> meshdmp.apps.plots",
        "meshdmp.dmp (meshdmp/dmp.py:1) -> meshdmp.mesh; "
        "meshdmp.mesh (meshdmp/mesh.py:7) -> meshdmp.dmp",
    ]


def test_type_checking_imports_count_for_layers_and_for_cycles(tmp_path):
    files = {
        "meshdmp/__init__.py": "",
        "meshdmp/io.py": ("from typing import TYPE_CHECKING\n"
                          "if TYPE_CHECKING:\n"
                          "    from .mesh import Mesh\n"
                          "    from meshdmp.client import gui\n"),
        "meshdmp/mesh.py": "from .io import load\n",
        "client/__init__.py": "",
        "client/gui.py": "",
    }
    for rel, text in files.items():
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(text)
    found = violations(tmp_path)
    # io -> mesh only for the type checker, mesh -> io at run time: still a circle (the
    # mesh <-> geodesic one this rule was written for); and the layer rule sees gui
    assert [(v.path, v.line, v.rule) for v in found] == [("meshdmp/io.py", 3, "cycle"),
                                                         ("meshdmp/io.py", 4, "layer")]
    cycle = next(v.message for v in found if v.rule == "cycle")
    assert cycle == ("meshdmp.io (meshdmp/io.py:3, TYPE_CHECKING) -> meshdmp.mesh; "
                     "meshdmp.mesh (meshdmp/mesh.py:1) -> meshdmp.io")
