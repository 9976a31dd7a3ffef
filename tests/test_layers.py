"""The package's import layers, read from the sources (``ast``, nothing is imported).

Every import of every module counts: at module level, under ``if TYPE_CHECKING:`` and inside
functions (the lazy ones, which the CLI and the experiment use to start fast). A module may
import from its own layer or one below it, never from one above; and no chain of imports may
lead back to where it started. ``estimation`` is a package of its own below all of them: it
imports nothing of ``mpcattack``. The scripts in ``studies/`` and ``benchmarks/`` import the
package, never each other nor a test (no import, import_module or ``sys.path`` entry into
``tests/``).

A package's ``__init__`` that a submodule import runs implicitly is not an edge here (every
package that re-exports its submodules would be a cycle); what the ``__init__`` itself
imports is.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# Lowest first. A module belongs to the layer of the longest name here that is it or a package
# holding it; a new module must be placed here before it can be imported.
LAYERS: list[tuple[str, ...]] = [
    # what every part shares: errors, geometry, the protocols and the registry, scenarios
    ("mpcattack", "mpcattack.errors", "mpcattack.files", "mpcattack.geometry",
     "mpcattack.progress",
     "mpcattack.provenance", "mpcattack.protocols", "mpcattack.registry",
     "mpcattack.scenarios"),
    # the simulated world and its robots
    ("mpcattack.world", "mpcattack.victims"),
    # what is read off the world: the attacker's tracker, a run's metrics
    ("mpcattack.tracking", "mpcattack.metrics"),
    # the learned model f^: features, the SVR, its CasADi surrogate and compiled code, the
    # predictors planners forecast the victim with
    ("mpcattack.model",),
    # Algorithm 1 and J
    ("mpcattack.learning",),
    # the attack planners
    ("mpcattack.planners",),
    # what runs planners and reports on them
    ("mpcattack.rollout", "mpcattack.report", "mpcattack.plotting",
     "mpcattack.refinement", "mpcattack.experiment"),
    # studies: many runs, their store and their statistics
    ("mpcattack.study",),
    # the command line
    ("mpcattack.cli", "mpcattack.__main__"),
]
PACKAGES = ("mpcattack", "estimation")


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def discover() -> dict[str, Path]:
    """Every module of the packages, by dotted name."""
    return {module_name(f): f for pkg in PACKAGES for f in sorted((ROOT / pkg).rglob("*.py"))}


MODULES = discover()


def _is_type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def imports(name: str) -> list[tuple[str, int, str]]:
    """``(imported module, line, kind)`` for each import of a package module in ``name``;
    kind is "top", "type-checking" or "lazy" (inside a function)."""
    path = MODULES[name]
    tree = ast.parse(path.read_text(), filename=str(path))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = []

    def target(module: str, alias: str | None) -> str:
        full = f"{module}.{alias}" if alias else module
        return full if full in MODULES else module

    def visit(node: ast.AST, kind: str) -> None:
        for child in ast.iter_child_nodes(node):
            child_kind = kind
            if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef):
                child_kind = "lazy"
            elif isinstance(child, ast.If) and _is_type_checking(child) and kind == "top":
                child_kind = "type-checking"
            if isinstance(child, ast.Import):
                for a in child.names:
                    if a.name.split(".")[0] in PACKAGES:
                        found.append((target(a.name, None), child.lineno, kind))
            elif isinstance(child, ast.ImportFrom):
                if child.level:  # relative: from the module's package up
                    base = package.split(".")
                    base = base[:len(base) - child.level + 1]
                    module = ".".join(base + ([child.module] if child.module else []))
                else:
                    module = child.module or ""
                if module.split(".")[0] in PACKAGES:
                    for a in child.names:
                        found.append((target(module, a.name), child.lineno, kind))
            visit(child, child_kind)

    visit(tree, "top")
    return sorted(set(found), key=lambda f: (f[1], f[0]))


GRAPH = {name: imports(name) for name in MODULES}


def layer_of(name: str) -> int | None:
    """Index into ``LAYERS`` of ``name``'s layer (None: not placed)."""
    best, where = -1, None
    for i, prefixes in enumerate(LAYERS):
        for p in prefixes:
            if (name == p or name.startswith(p + ".")) and len(p) > best:
                best, where = len(p), i
    return where


def test_the_graph_is_read():
    """The walk finds what is known to be there: top-level, TYPE_CHECKING and lazy imports."""
    assert ("mpcattack.protocols", "top") in {(m, k) for m, _, k in
                                              GRAPH["mpcattack.world.simulator"]}
    cli = {(m, k) for m, _, k in GRAPH["mpcattack.cli"]}
    assert ("mpcattack.progress", "top") in cli  # from mpcattack import progress
    assert ("mpcattack.protocols", "type-checking") in cli
    assert ("mpcattack.experiment", "lazy") in cli
    assert {m for m, _, _ in GRAPH["mpcattack.learning.dataset"]} >= {"estimation",
                                                                       "mpcattack.tracking"}


def test_every_module_has_a_layer():
    unplaced = [m for m in MODULES if m.startswith("mpcattack") and layer_of(m) is None]
    assert not unplaced, f"place these in LAYERS: {unplaced}"


def test_no_import_points_up_a_layer():
    wrong = []
    for name, found in GRAPH.items():
        if not name.startswith("mpcattack"):
            continue
        for target, line, kind in found:
            if target.startswith("estimation"):
                continue  # below every layer
            if layer_of(target) > layer_of(name):
                wrong.append(f"{name}:{line} imports {target} ({kind}): layer "
                             f"{layer_of(name)} -> {layer_of(target)}")
    assert not wrong, "imports from a higher layer:\n" + "\n".join(wrong)


def test_estimation_imports_nothing_of_mpcattack():
    wrong = [f"{name}:{line} imports {target}" for name, found in GRAPH.items()
             if name.startswith("estimation") for target, line, _ in found
             if target.startswith("mpcattack")]
    assert not wrong, "\n".join(wrong)


def test_no_import_cycle():
    """No module reaches itself through imports, lazy ones included (Tarjan's strongly
    connected components of the graph)."""
    edges = {m: sorted({t for t, _, _ in found if t in MODULES and t != m})
             for m, found in GRAPH.items()}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    cycles: list[list[str]] = []

    def connect(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in edges[v]:
            if w not in index:
                connect(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                cycles.append(sorted(component))

    for v in edges:
        if v not in index:
            connect(v)
    assert not cycles, f"import cycles: {cycles}"


SCRIPTS = sorted((ROOT / "studies").glob("*.py")) + sorted((ROOT / "benchmarks").glob("*.py"))
TESTS = sorted((ROOT / "tests").rglob("*.py"))
TEST_STEMS = {p.stem for p in TESTS} | {"tests"}


def reaches_tests(source: str) -> list[str]:
    """What in a script's ``source`` reaches into ``tests/``: an import_module, __import__,
    exec or compile call given a string naming a test module (``test_est_goal``, ``tests.x``,
    ``tests/...``), or a statement changing ``sys.path`` that names a ``tests`` folder."""

    def names_test(text: str) -> bool:
        return text.split(".")[0] in TEST_STEMS or text.startswith("tests/") or "/tests" in text

    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Call):
            func = node.func
            called = func.id if isinstance(func, ast.Name) else getattr(func, "attr", None)
            if called in {"exec", "compile", "import_module", "__import__"}:
                found += [f"{called}({c.value!r})" for arg in node.args for c in ast.walk(arg)
                          if isinstance(c, ast.Constant) and isinstance(c.value, str)
                          and names_test(c.value)]
        if isinstance(node, ast.Assign | ast.AugAssign | ast.Expr):
            parts = list(ast.walk(node))
            on_path = any(isinstance(c, ast.Attribute) and c.attr == "path"
                          and isinstance(c.value, ast.Name) and c.value.id == "sys"
                          for c in parts)
            if on_path and any(isinstance(c, ast.Constant) and isinstance(c.value, str)
                               and (c.value == "tests" or names_test(c.value)) for c in parts):
                found.append(f"sys.path (line {node.lineno})")
    return sorted(set(found))


def test_the_test_walk_finds_the_known_ways_in():
    """The hack studies/estimation_checks.py once had, and its variants."""
    old_study = (
        "ROOT = Path(__file__).resolve().parents[1]\n"
        "sys.path[:0] = [str(ROOT), str(ROOT / 'tests' / 'estimation')]\n"
        "tk = importlib.import_module('test_est_kalman')\n")
    assert reaches_tests(old_study) == ["import_module('test_est_kalman')", "sys.path (line 2)"]
    assert reaches_tests("sys.path.insert(0, 'tests/estimation')\n"
                     "sys.path += [str(ROOT) + '/tests']\n__import__('conftest')\n") == [
        "__import__('conftest')", "sys.path (line 1)", "sys.path (line 2)"]
    assert reaches_tests("sys.path.insert(0, str(Path(__file__).resolve().parents[1]))\n"
                     "importlib.import_module('estimation.synthetic')\n") == []


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_scripts_import_the_package_not_each_other(script):
    """A helper two studies share, or a study and a test, belongs in the package."""
    local = {p.stem for p in SCRIPTS} | TEST_STEMS
    source = script.read_text()
    tree = ast.parse(source, filename=str(script))
    names = [a.name for node in ast.walk(tree) if isinstance(node, ast.Import)
             for a in node.names]
    names += [node.module for node in ast.walk(tree)
              if isinstance(node, ast.ImportFrom) and node.module and not node.level]
    wrong = sorted({n for n in names if n.split(".")[0] in local})
    assert not wrong, f"{script.name} imports {wrong}"
    assert not reaches_tests(source), f"{script.name} reaches into tests/: {reaches_tests(source)}"


# what runs a file's code without importing it as a module of the package
LOADERS = {"spec_from_file_location", "runpy", "run_path", "run_module"}
EXECS = {"exec", "compile", "import_module", "__import__"}


def script_uses(source: str) -> list[str]:
    """What in ``source`` imports, loads or execs a ``studies/`` or ``benchmarks/`` script:
    an import of a script's stem (or of ``studies``, ``benchmarks``); any use of a file loader
    (``importlib.util.spec_from_file_location``, ``runpy``); an exec, compile or import_module
    call given a string naming a script or those folders."""
    stems = {p.stem for p in SCRIPTS} | {"studies", "benchmarks"}

    def names_script(text: str) -> bool:
        return (text.split(".")[0] in stems or "studies/" in text or "benchmarks/" in text
                or text.removesuffix(".py") in stems)

    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found += [f"import {a.name}" for a in node.names
                      if a.name.split(".")[0] in stems or a.name in LOADERS]
        elif isinstance(node, ast.ImportFrom) and not node.level and node.module:
            if node.module.split(".")[0] in stems or node.module in LOADERS:
                found.append(f"from {node.module} import ...")
            found += [f"from {node.module} import {a.name}" for a in node.names
                      if a.name in LOADERS]
        elif isinstance(node, ast.Attribute) and node.attr in LOADERS:
            found.append(f".{node.attr}")
        elif isinstance(node, ast.Name) and node.id in LOADERS:
            found.append(node.id)
        elif isinstance(node, ast.Call):
            func = node.func
            called = func.id if isinstance(func, ast.Name) else getattr(func, "attr", None)
            if called in EXECS:
                found += [f"{called}({c.value!r})" for arg in node.args for c in ast.walk(arg)
                          if isinstance(c, ast.Constant) and isinstance(c.value, str)
                          and names_script(c.value)]
    return sorted(set(found))


def test_the_script_walk_finds_the_known_ways_in():
    """The loader conftest.py once had, and the other ways a test could run a script."""
    old_conftest = (
        "import importlib.util\n"
        "def load_study(name):\n"
        "    spec = importlib.util.spec_from_file_location(name, ROOT / 'studies' / name)\n"
        "    spec.loader.exec_module(importlib.util.module_from_spec(spec))\n")
    assert script_uses(old_conftest) == [".spec_from_file_location"]
    assert script_uses("import attack_trace\nfrom studies.tracker_error import main\n"
                       "from importlib.util import spec_from_file_location\n") == [
        "from importlib.util import spec_from_file_location",
        "from studies.tracker_error import ...", "import attack_trace"]
    assert script_uses("import runpy\nrunpy.run_path('studies/attack_trace.py')\n") == [
        ".run_path", "import runpy", "runpy"]
    assert script_uses("exec(open(ROOT / 'studies' / 'x.py').read())\n"
                       "importlib.import_module('bench_victims')\n") == [
        "exec('studies')", "import_module('bench_victims')"]
    assert script_uses("from mpcattack.study.tracker_error import tracker_errors\n"
                       "import_module('mpcattack.study.trace')\n") == []


@pytest.mark.parametrize("test_file", TESTS, ids=lambda p: str(p.relative_to(ROOT)))
def test_tests_do_not_import_the_scripts(test_file):
    """What a test checks lives in the package; the ``studies/`` and ``benchmarks/`` scripts
    are its command lines, which no test imports, loads from its file or execs."""
    wrong = script_uses(test_file.read_text())
    assert not wrong, f"{test_file.relative_to(ROOT)}: {wrong}"
