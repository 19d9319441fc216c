"""The architecture as a test: every module of ribbonplan imports only from its own unit or
from units in lower layers (function-level and type-checking imports included)."""

from __future__ import annotations

import ast
import re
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


def imported_modules(path: Path, module_level: bool = False) -> set[str]:
    """Every ribbonplan module ``path`` imports, anywhere in it (relative imports resolved);
    with ``module_level``, only at its top and in its top-level ``if`` blocks (type-checking
    imports), with ``from package import module`` naming the module."""
    package = ".".join(("ribbonplan", *path.relative_to(PACKAGE).parent.parts))
    tree = ast.parse(path.read_text())
    nodes = ast.walk(tree)
    if module_level:
        nodes = [
            n for top in tree.body for n in ([top, *top.body] if isinstance(top, ast.If) else [top])
        ]
    found = set()
    for node in nodes:
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                base = f"{base}.{node.module}" if node.module else base
            else:
                base = node.module or ""
            found.add(base)
            if module_level:
                found |= {f"{base}.{a.name}" for a in node.names if _is_module(f"{base}.{a.name}")}
    return {name for name in found if unit_of(name) is not None}


def _is_module(name: str) -> bool:
    """Whether the dotted ``name`` is a module or package of ribbonplan."""
    path = PACKAGE.joinpath(*name.split(".")[1:])
    return path.with_suffix(".py").is_file() or (path / "__init__.py").is_file()


def _module_name(path: Path) -> str:
    parts = ("ribbonplan", *path.relative_to(PACKAGE).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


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


def test_no_module_level_import_cycle():
    graph = {_module_name(p): imported_modules(p, module_level=True) for p in PACKAGE.rglob("*.py")}
    cycles, state = [], {}

    def visit(module: str, path: list[str]) -> None:
        state[module] = "open"
        for other in sorted(graph.get(module, ())):
            if state.get(other) == "open":
                cycles.append(" -> ".join([*path[path.index(other) :], other]))
            elif other not in state:
                visit(other, [*path, other])
        state[module] = "done"

    for module in sorted(graph):
        if module not in state:
            visit(module, [module])
    assert cycles == []


def test_no_string_outside_the_command_line_names_an_option():
    """The library names its own parameters (``voxel``, ``transfer_tube``); only ``cli/``
    maps them to options. Docstrings, which may show a command line, are not counted."""
    found = []
    for path in sorted(PACKAGE.rglob("*.py")):
        if path.relative_to(PACKAGE).parts[0] == "cli":
            continue
        tree = ast.parse(path.read_text())
        docstrings = {
            id(node.body[0].value)
            for node in ast.walk(tree)
            if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef))
            and node.body
            and isinstance(node.body[0], ast.Expr)
            and isinstance(node.body[0].value, ast.Constant)
        }
        for node in ast.walk(tree):
            if (
                isinstance(node, ast.Constant)
                and isinstance(node.value, str)
                and id(node) not in docstrings
                and re.search(r"(?<![\w-])--[a-z]", node.value)
            ):
                found.append(f"{path.relative_to(PACKAGE)}:{node.lineno}: {node.value[:60]!r}")
    assert found == []
