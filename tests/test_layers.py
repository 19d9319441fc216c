"""The architecture as a test: every module of ribbonplan imports only from its own unit or
from units in lower layers (function-level and type-checking imports included)."""

from __future__ import annotations

import ast
from pathlib import Path

import ribbonplan

PACKAGE = Path(ribbonplan.__file__).parent

#: Units (a top-level module or folder of ribbonplan) from the bottom layer up.
LAYERS = [
    {"errors", "tolerances", "status"},
    {"limits"},
    {"reading", "checks"},
    {"parallel"},
    {"lie", "schema"},
    {"kinematics"},
    {"geometry"},
    {"problem", "printing"},
    {"plans"},
    {"channels"},
    {"verifier", "io", "testing", "dose"},
    {"planning"},
    {"evaluation", "exporters"},
    {"pipeline"},
    {"starts"},
    {"design"},
    {"cli"},
]
LAYER = {unit: i for i, units in enumerate(LAYERS) for unit in units}


def unit_of(module: str) -> str | None:
    """The unit of a dotted module name inside ribbonplan, else None."""
    parts = module.split(".")
    return parts[1] if parts[0] == "ribbonplan" and len(parts) > 1 else None


def imported_modules(path: Path) -> set[str]:
    """Every ribbonplan module ``path`` imports, anywhere in it (relative imports resolved)."""
    package = ".".join(("ribbonplan", *path.relative_to(PACKAGE).parent.parts))
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                found.add(f"{base}.{node.module}" if node.module else base)
            elif node.module:
                found.add(node.module)
    return {name for name in found if unit_of(name) is not None}


def test_every_unit_has_a_layer():
    units = {
        path.stem
        for path in PACKAGE.iterdir()
        if path.suffix == ".py" or (path / "__init__.py").is_file()
    }
    assert units - {"__init__", "scenarios"} == set(LAYER)


def test_imports_run_only_downwards():
    upward = []
    for path in sorted(PACKAGE.rglob("*.py")):
        own = path.relative_to(PACKAGE).parts[0].removesuffix(".py")
        if own == "__init__":
            continue
        for module in imported_modules(path):
            other = unit_of(module)
            if other != own and LAYER[other] >= LAYER[own]:
                upward.append(f"{path.relative_to(PACKAGE)} imports {module}")
    assert upward == []
