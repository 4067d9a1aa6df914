"""The house rules of the tree (issue 15), checked on the sources so they stay:

- no Python function over 100 lines in the package (a function reads as its steps);
- no function-local import of the project's own modules (they hide import cycles), but
  for the documented few below;
- no private name (`_x`) imported from another of our modules (the extension module
  `fabsim._core` is the one name that starts with an underscore by design);
- no test loads a module by a file path or edits sys.path.

Layers, Qt confinement and cycles are import-linter's contracts (pyproject.toml), run by
`make test` beside ruff.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE_DIRS = {"sim": "fabsim.sim", "app": "fabsim.app", "devices": "fabsim.devices",
                "resources": "fabsim.resources", "packaging/fabsim": "fabsim"}
MAX_FUNCTION_LINES = 100

# (module, imported module): the optional heavy dependency behind it, why it waits
LOCAL_IMPORTS_ALLOWED = {
    ("fabsim.app.gui.main", "fabsim.app.gui.window"):
        "Qt: `fabsim` runs headless without PySide6; the window (and Qt) load when `fabsim gui` runs",
}


def _modules():
    for folder, package in PACKAGE_DIRS.items():
        for path in sorted((ROOT / folder).rglob("*.py")):
            rel = path.relative_to(ROOT / folder).with_suffix("")
            parts = [p for p in rel.parts if p != "__init__"]
            yield ".".join([package, *parts]), path, path.name == "__init__.py"


def _absolute(module: str, is_package: bool, node: ast.ImportFrom) -> str:
    if not node.level:
        return node.module or ""
    base = module.split(".") if is_package else module.split(".")[:-1]
    base = base[:len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _functions(tree):
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            yield node


MODULES = list(_modules())


def test_no_function_is_longer_than_100_lines():
    long = [f"{path.relative_to(ROOT)}:{fn.lineno} {fn.name} ({fn.end_lineno - fn.lineno + 1} lines)"
            for _, path, _ in MODULES for fn in _functions(ast.parse(path.read_text()))
            if fn.end_lineno - fn.lineno + 1 > MAX_FUNCTION_LINES]
    assert not long, "functions over 100 lines:\n" + "\n".join(long)


def test_no_function_local_import_of_our_own_modules():
    found = []
    for module, path, is_package in MODULES:
        for fn in _functions(ast.parse(path.read_text())):
            for node in ast.walk(fn):
                if isinstance(node, ast.ImportFrom):
                    target = _absolute(module, is_package, node)
                elif isinstance(node, ast.Import):
                    target = next((a.name for a in node.names if a.name.startswith("fabsim")), "")
                else:
                    continue
                if target.startswith("fabsim") and (module, target) not in LOCAL_IMPORTS_ALLOWED:
                    found.append(f"{path.relative_to(ROOT)}:{node.lineno} imports {target} inside {fn.name}")
    assert not found, "\n".join(found)


def test_no_private_name_is_imported_across_modules():
    found = []
    for module, path, is_package in MODULES:
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and (node.level or (node.module or "").startswith("fabsim")):
                source = _absolute(module, is_package, node)
                for alias in node.names:
                    private = alias.name.startswith("_") and not alias.name.startswith("__")
                    if private and f"{source}.{alias.name}" != "fabsim._core":
                        found.append(f"{path.relative_to(ROOT)}:{node.lineno} imports {source}.{alias.name}")
    assert not found, "\n".join(found)


@pytest.mark.parametrize("path", sorted((ROOT / "tests").rglob("*.py")), ids=lambda p: str(p.relative_to(ROOT)))
def test_tests_import_modules_by_name_only(path):
    if path == Path(__file__).resolve():
        return
    tree = ast.parse(path.read_text())
    calls = {ast.unparse(n.func) for n in ast.walk(tree) if isinstance(n, ast.Call)}
    assert not calls & {"importlib.util.spec_from_file_location", "sys.path.insert", "sys.path.append"}, \
        "a test loads a module by its file path: import it by name (tests/ is a package)"


def test_the_checks_see_the_whole_package():
    """A layout change that hid the sources from these checks would make them pass vacuously."""
    names = {m for m, _, _ in MODULES}
    assert {"fabsim.sim.thermoforming.pipeline", "fabsim.sim.hydrographics.pipeline",
            "fabsim.sim.droplets.simulation", "fabsim.app.cli.main", "fabsim.app.gui.window",
            "fabsim.devices.grbl"} <= names
    assert len(MODULES) > 80
