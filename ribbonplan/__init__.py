"""ribbonplan: plan curvature- and torsion-constrained ribbons of channels in 3D printed implants.

All lengths are millimetres and all angles radians. The package face, in a few lines::

    import ribbonplan

    problem = ribbonplan.load_scenario("implant-fig8")  # a built-in name or a file
    plan = ribbonplan.plan(problem, seed=0)              # RRT + SQP, verified
    print(ribbonplan.verify(problem, plan).valid)
    print(ribbonplan.coverage(problem, plan).fraction(21.0))  # within 21 mm
    print(ribbonplan.plan_dose(problem, plan).statistics["all"]["V100"])  # TG-43, 7 Gy
    ribbonplan.export(problem, plan, "out/implant-fig8")

``load_scenario`` is :func:`ribbonplan.io.scenario.load_scenario`, ``read_plan`` and
``write_plan`` are :mod:`ribbonplan.io.plan`'s; the others are in :mod:`ribbonplan.pipeline`.
They are imported on first use, so that ``import ribbonplan`` (and the command line's start)
stays fast.
"""

from importlib import import_module

#: The package's version, read by the build from here (``pyproject.toml``: dynamic), so that
#: the start needs no package metadata.
__version__ = "0.1.0"

#: The face: each name and the module it comes from.
_FACE = {
    "load_scenario": "ribbonplan.io.scenario",
    "read_plan": "ribbonplan.io.plan",
    "write_plan": "ribbonplan.io.plan",
    "plan": "ribbonplan.pipeline",
    "verify": "ribbonplan.pipeline",
    "coverage": "ribbonplan.pipeline",
    "plan_dose": "ribbonplan.pipeline",
    "export": "ribbonplan.pipeline",
    "export_dicom": "ribbonplan.pipeline",
    "export_dose": "ribbonplan.pipeline",
}

__all__ = ["__version__", *_FACE]


def __getattr__(name: str):
    """Import a face function on first use (PEP 562)."""
    if name in _FACE:
        return getattr(import_module(_FACE[name]), name)
    raise AttributeError(f"module 'ribbonplan' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)
