"""The command benchmark's import floor: what a command imports, from python's report."""

from __future__ import annotations

from benchmarks.commands import imported_modules


def test_help_imports_ribbonplan_s_cli_and_no_numerical_library():
    ours, libraries = imported_modules(["--help"])
    assert "ribbonplan.cli" in ours and all(name.startswith("ribbonplan") for name in ours)
    assert "argparse" in libraries
    assert not {"numpy", "trimesh", "scipy"} & set(libraries)


def test_inspect_s_libraries_are_those_ribbonplan_imports():
    ours, libraries = imported_modules(["inspect", "no-obstacle"])
    assert {"numpy", "trimesh", "coal", "yaml"} <= set(libraries)
    assert not any(name.startswith("ribbonplan") for name in libraries)
    assert "ribbonplan.io.scenario" in ours
    assert "scipy.spatial" not in libraries  # imported by trimesh, not by ribbonplan's modules
