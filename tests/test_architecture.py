"""The layer rules of docs/ARCHITECTURE.md, checked: import contracts, imports at module level, wire numbers
defined once."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

from fcstack.core import wire

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("fcstack", "sitl", "firmware_bridge")
# Optional dependencies may be imported where they are used, so the rest runs without them.
OPTIONAL = ("matplotlib", "mpl_toolkits")


def sources():
    for package in PACKAGES:
        yield from sorted((ROOT / package).rglob("*.py"))


def test_import_contracts_hold():
    """The contracts in pyproject.toml: layers, no cycles, a pure controller, device model and sans-I/O core."""
    run = subprocess.run(
        [sys.executable, "-c", "from importlinter.cli import lint_imports; "
         "raise SystemExit(lint_imports(no_cache=True, no_logo=True))"],
        cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-2000:]
    assert "0 broken" in run.stdout


def test_function_level_imports_are_only_for_optional_dependencies():
    found = []
    for path in sources():
        tree = ast.parse(path.read_text())
        for fn in ast.walk(tree):
            if not isinstance(fn, ast.FunctionDef | ast.AsyncFunctionDef):
                continue
            for node in ast.walk(fn):
                if isinstance(node, ast.Import):
                    names = [a.name for a in node.names]
                elif isinstance(node, ast.ImportFrom):
                    names = [node.module or ""]
                else:
                    continue
                found += [f"{path.relative_to(ROOT)}:{node.lineno} {n}" for n in names
                          if n.split(".")[0] not in OPTIONAL]
    assert found == []


def test_wire_numbers_are_defined_once():
    """No module but fcstack/core/wire.py binds a module-level name that the wire contract defines."""
    names = {n for n in vars(wire) if n.isupper()}
    redefined = []
    for path in sources():
        if path == ROOT / "fcstack" / "core" / "wire.py":
            continue
        for node in ast.parse(path.read_text()).body:
            targets = node.targets if isinstance(node, ast.Assign) else [node.target] if isinstance(
                node, ast.AnnAssign) else []
            redefined += [f"{path.relative_to(ROOT)}: {t.id}" for t in targets
                          if isinstance(t, ast.Name) and t.id.lstrip("_") in names]
    assert redefined == []


def test_the_cli_is_imported_by_nothing_but_itself():
    users = []
    for path in sources():
        if "cli" in path.relative_to(ROOT).parts or path.name == "__main__.py":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("fcstack.cli"):
                users.append(str(path.relative_to(ROOT)))
    assert users == []
