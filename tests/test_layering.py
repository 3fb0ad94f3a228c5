"""The one-way layering of docs/DESIGN.md, read from the source's import statements.

Contract modules import only the standard library and numpy. Apart from them:
`bridgead` imports nothing of `worlds`, `controllers` or `campaigns`; `worlds` and
`controllers` import nothing of `bridgead` or `campaigns`; `controllers` nothing of
`worlds`; `campaigns` is the top and may import everything. Imports inside functions
count as much as those at the top of a module.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("bridgead", "worlds", "controllers", "campaigns")
# numpy-only modules any layer may import
CONTRACT_MODULES = ("bridgead.interface", "bridgead.planar", "controllers.interface")
ALLOWED = {  # package -> the other packages it may import (beyond contract modules)
    "bridgead": set(),
    "worlds": set(),
    "controllers": set(),
    "campaigns": {"bridgead", "worlds", "controllers"},
}


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imported_modules(path: Path) -> list[tuple[int, str]]:
    """(line, absolute module name) of every import in the file, relative ones resolved."""
    tree = ast.parse(path.read_text(), filename=str(path))
    package = module_name(path).split(".")
    if path.name != "__init__.py":
        package = package[:-1]
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - node.level + 1]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module or ""
            found.append((node.lineno, name))
            # `from pkg import module` imports a module too
            found += [(node.lineno, f"{name}.{alias.name}") for alias in node.names]
    return found


def is_contract(name: str) -> bool:
    return any(name == c or name.startswith(c + ".") for c in CONTRACT_MODULES)


def source_files(package: str) -> list[Path]:
    return sorted((ROOT / package).rglob("*.py"))


def layering_violations() -> list[str]:
    """One line per offending import statement ("file:line: what it imports")."""
    problems: dict[tuple[str, int], str] = {}
    for package in PACKAGES:
        for path in source_files(package):
            here = module_name(path)
            for line, name in imported_modules(path):
                top = name.split(".")[0]
                where = f"{path.relative_to(ROOT)}:{line}"
                if is_contract(here):
                    if top in PACKAGES or (top not in sys.stdlib_module_names and top != "numpy"):
                        # `from numpy import x` yields "numpy.x": the top name decides
                        problems.setdefault((str(path), line), f"{where}: contract module imports {name}")
                    continue
                foreign = top in PACKAGES and top != package and top not in ALLOWED[package]
                if foreign and not is_contract(name):
                    problems.setdefault((str(path), line), f"{where}: {package} imports {name}")
    return list(problems.values())


def test_imports_between_packages_go_one_way() -> None:
    problems = layering_violations()
    assert not problems, "layering broken:\n" + "\n".join(problems)


def test_contract_modules_exist() -> None:
    for name in CONTRACT_MODULES:
        assert (ROOT / (name.replace(".", "/") + ".py")).is_file(), name


def test_the_checker_sees_a_violation(tmp_path, monkeypatch) -> None:
    """The checker itself: a worlds module importing campaigns is reported."""
    fake_root = tmp_path
    for package in PACKAGES:
        (fake_root / package).mkdir()
        (fake_root / package / "__init__.py").write_text("")
    (fake_root / "worlds" / "bad.py").write_text("def f():\n    from campaigns import runner\n")
    (fake_root / "bridgead" / "interface.py").write_text("import torch\n")
    contract = "import numpy as np\nfrom dataclasses import field\n"
    (fake_root / "controllers" / "interface.py").write_text(contract)
    monkeypatch.setattr(sys.modules[__name__], "ROOT", fake_root)
    problems = layering_violations()
    assert any("worlds/bad.py:2" in p and "campaigns" in p for p in problems), problems
    assert any("bridgead/interface.py" in p and "torch" in p for p in problems), problems
    assert len(problems) == 2, problems


@pytest.mark.parametrize("module", ["worlds", "controllers", "campaigns.schema", "bridgead.interface"])
def test_light_modules_load_no_torch(module: str) -> None:
    code = f"import sys, {module}; print('torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    assert out.stdout.strip() == "False", f"importing {module} loads torch"
