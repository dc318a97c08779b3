"""The package's layers: the import-linter contracts of pyproject.toml
hold, and no module imports another's private names."""

import ast
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "ahvctl"


def test_import_contracts_hold():
    """Layers, no cycles between sibling modules, blocks know no loop
    (function-level imports included: import-linter reads every import
    statement)."""
    exe = shutil.which("lint-imports")
    if exe is None:
        pytest.skip("import-linter is not installed (pip install -e "
                    "'.[test]')")
    r = subprocess.run([exe, "--config", str(ROOT / "pyproject.toml")],
                       cwd=ROOT, capture_output=True, text=True,
                       env={"PYTHONPATH": str(ROOT), "PATH": str(
                           Path(sys.executable).parent)})
    assert r.returncode == 0, r.stdout + r.stderr
    assert "broken" not in r.stdout.split("Contracts:")[-1].split(",")[0]


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _resolve(current: str, is_pkg: bool, node: ast.ImportFrom) -> str:
    if not node.level:
        return node.module or ""
    base = current.split(".")
    base = base if is_pkg else base[:-1]
    base = base[:len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def test_no_module_imports_another_modules_private_names():
    bad = []
    for path in sorted(PACKAGE.rglob("*.py")):
        name = _module_name(path)
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if not isinstance(node, ast.ImportFrom):
                continue
            source = _resolve(name, path.name == "__init__.py", node)
            if not source.startswith("ahvctl") or source == name:
                continue
            for alias in node.names:
                if alias.name.startswith("_") and not alias.name.startswith(
                        "__"):
                    bad.append(f"{name}: from {source} import {alias.name}")
    assert not bad, "\n".join(bad)
