"""The package's modules import one way: each layer only from itself and the layers below.

The layers, bottom first, are ``LAYERS`` (docs/architecture.md draws them). The test reads
every module's imports with :mod:`ast` (nothing is imported), so it also sees imports
inside functions and under ``TYPE_CHECKING``. Three rules:

1. an import goes down or sideways, never up;
2. no function-local import of the package's own modules, but for ``LAZY_ALLOWED``;
3. no cycle among the modules' run-time imports.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: Package -> folder, as pyproject.toml maps them.
FOLDERS = {"smartbrake": "smartbrake", "smartbrake.controller": "controller", "smartbrake.fmu_src": "fmu_src",
           "smartbrake.master": "master", "smartbrake.hil": "hil", "smartbrake.scenarios": "scenarios"}
#: Bottom first. A module belongs to the first layer with a prefix that names it or its package.
LAYERS: list[tuple[str, tuple[str, ...]]] = [
    ("base", ("smartbrake.errors", "smartbrake.units", "smartbrake.arguments", "smartbrake.tempdirs",
              "smartbrake.logs", "smartbrake.__init__")),
    ("tables", ("smartbrake.fmu_src.__init__", "smartbrake.fmu_src.vartable", "smartbrake.fmu_src.parameter_sets",
                "smartbrake.fmu_src.plant_defaults")),
    ("controller", ("smartbrake.controller",)),
    ("fmu_src", ("smartbrake.fmu_src",)),
    ("master", ("smartbrake.master",)),
    ("hil", ("smartbrake.hil",)),
    ("scenarios", ("smartbrake.scenarios",)),
    ("commands", ("smartbrake.cli", "smartbrake.demo", "smartbrake.__main__")),
]
#: (importer, imported): function-local imports with a reason. The pytest plugin is the
#: ``pytest11`` entry point every pytest run loads; it imports its items (the runner, the
#: master, the rig) only when it collects a scenario file.
#: The runner imports its rig branch only for a rig run: the rig's layer imports python-can, and
#: with it asammdf, pandas and pyarrow (about 1 s and 100 MB), which a simulation never needs.
LAZY_ALLOWED = {("smartbrake.scenarios.pytest_plugin", "smartbrake.scenarios.pytest_items"),
                ("smartbrake.scenarios.runner", "smartbrake.scenarios.rig_run")}


def _modules() -> dict[str, Path]:
    found = {}
    for package, folder in FOLDERS.items():
        for path in sorted((ROOT / folder).glob("*.py")):
            found[f"{package}.{path.stem}"] = path
    return found


MODULES = _modules()


def _layer(module: str) -> int:
    for rank, (_, prefixes) in enumerate(LAYERS):
        if any(module == p or module.startswith(p + ".") for p in prefixes):
            return rank
    raise AssertionError(f"{module} is in no layer of LAYERS")


def _target(name: str) -> str | None:
    """The module of ours that an imported name is, or None for third-party ones."""
    if name in FOLDERS:
        return f"{name}.__init__"
    while name and name not in MODULES:
        name = name.rpartition(".")[0]
        if name in FOLDERS:
            return f"{name}.__init__"
    return name or None


def _imports(module: str) -> list[tuple[str, int, bool, bool]]:
    """(imported module, line, function-local, under TYPE_CHECKING) of one module."""
    tree = ast.parse(MODULES[module].read_text(encoding="utf-8"))
    package = module.rpartition(".")[0]
    found: list[tuple[str, int, bool, bool]] = []

    def visit(node: ast.AST, local: bool, typing_only: bool) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                visit(child, True, typing_only)
                continue
            if isinstance(child, ast.If) and "TYPE_CHECKING" in ast.unparse(child.test):
                visit(child, local, True)
                continue
            names: list[str] = []
            if isinstance(child, ast.Import):
                names = [alias.name for alias in child.names]
            elif isinstance(child, ast.ImportFrom):
                base = child.module or ""
                if child.level:
                    parts = package.split(".")[: len(package.split(".")) - child.level + 1]
                    base = ".".join(parts + ([child.module] if child.module else []))
                names = [f"{base}.{alias.name}" for alias in child.names] or [base]
            for name in names:
                target = _target(name)
                if target is not None and target != module:
                    found.append((target, child.lineno, local, typing_only))
            visit(child, local, typing_only)

    visit(tree, False, False)
    return found


@pytest.mark.parametrize("module", sorted(MODULES))
def test_imports_go_down_the_layers(module: str) -> None:
    rank = _layer(module)
    upward = sorted({f"line {line}: {target} ({LAYERS[_layer(target)][0]})"
                     for target, line, _, _ in _imports(module) if _layer(target) > rank})
    assert not upward, f"{module} ({LAYERS[rank][0]}) imports from a layer above it: {upward}"


@pytest.mark.parametrize("module", sorted(MODULES))
def test_no_function_local_import_of_our_own_modules(module: str) -> None:
    local = sorted({f"line {line}: {target}" for target, line, is_local, _ in _imports(module)
                    if is_local and (module, target) not in LAZY_ALLOWED})
    assert not local, f"{module} imports our own modules inside functions (hoist them): {local}"


def test_no_import_cycle() -> None:
    graph = {m: sorted({t for t, _, _, typing_only in _imports(m) if not typing_only}) for m in MODULES}
    done: set[str] = set()
    path: list[str] = []

    def walk(module: str) -> None:
        if module in path:
            cycle = path[path.index(module):] + [module]
            raise AssertionError("import cycle: " + " -> ".join(cycle))
        if module in done:
            return
        path.append(module)
        for target in graph.get(module, []):
            walk(target)
        path.pop()
        done.add(module)

    for module in graph:
        walk(module)


def test_the_check_sees_an_upward_import(tmp_path: Path) -> None:
    """The rule can fail: an import of the runner from the master is found and placed above it."""
    MODULES["smartbrake.master.probe"] = tmp_path / "probe.py"
    (tmp_path / "probe.py").write_text("def f():\n    from smartbrake.scenarios.runner import Runner\n")
    try:
        [(target, line, local, _)] = _imports("smartbrake.master.probe")
        assert (target, line, local) == ("smartbrake.scenarios.runner", 2, True)
        assert _layer(target) > _layer("smartbrake.master.probe")
    finally:
        del MODULES["smartbrake.master.probe"]
