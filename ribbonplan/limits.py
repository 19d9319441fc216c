"""Every limit ribbonplan puts on its inputs and on the work they may start, in one place.

Input files (scenario, plan, dwell file, mesh) are read by :mod:`ribbonplan.reading` within
the *file limits*: their size, their nesting depth, the number of values they expand to (YAML
aliases included) and the magnitude of every number in them. These are fixed: a real input is
far inside them.

The *work limits* bound what an input may ask a command to allocate or compute, estimated
before it is allocated: the verifier's cross-sections (``verify``, ``export``), the grid
points of the tumours' and the organs' grids (``coverage``, ``dose``) and of the dose grid
(``dose --nrrd``, ``dicom``, ``view``), the dwells of a dwell plan (``dose``'s candidates, a
dwell file), the point-dwell pairs of a dose, the entries of the dwell-time LP (``dose``,
``design``), the starts of ``plan --starts`` and the points of a ``tg43`` CSV. Past one, the
command refuses in one line naming the option that changes it (:func:`check_work`);
:func:`set_work_limits` raises or lowers them (the command line's options of the same names).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from ribbonplan.errors import WorkLimitError

#: Largest scenario, plan or dwell file (bytes): 64 MiB, about 300,000 plan steps.
MAX_TEXT_BYTES = 64 * 2**20
#: Largest mesh file (bytes): 256 MiB, about 5 million triangles of binary STL.
MAX_MESH_BYTES = 256 * 2**20
#: Deepest nesting of lists and mappings in a scenario, plan or dwell file (a scenario needs 8).
MAX_NESTING = 32
#: Most values (numbers, strings, lists, mappings) a file may hold once YAML aliases are
#: expanded (a YAML "billion laughs" file expands to 10^9).
MAX_VALUES = 10**7
#: Largest magnitude of any number in an input file, mesh vertices included: 10^6 (1 km in mm;
#: rad, s, Gy and U are as far inside it).
MAX_MAGNITUDE = 1e6
#: Narrowest lumen (and catheter) diameter of a printing profile, mm: ``export``'s booleans
#: run in float32 (about 1e-5 mm at 100 mm from the origin), so much narrower tubes
#: degenerate; no catheter or printer comes near it.
MIN_LUMEN = 0.1
#: Smallest size of a scenario's solids (box sides, cylinder radius and height, sphere radius),
#: of its entry region (disk radius, rectangle sides) and of its channels (pitch, thickness),
#: mm: 0.01 mm, far below any printer or CT and far above the float32 rounding of the booleans
#: (about 1e-5 mm), where a thinner solid degenerates (no volume, no centre).
MIN_SIZE = 0.01
#: The least air-kerma strength S_K (U) of a source on the day of treatment: the shipped
#: sources are HDR afterloader sources of thousands of U; far below 1 U the dwell times the
#: LP needs leave its numerical range and it would return no dose at all.
MIN_AIR_KERMA = 1.0


@dataclass(frozen=True)
class WorkLimits:
    """The work limits (see the module docstring).

    Attributes:
        sweep_samples: most cross-sections the verifier sweeps over all ribbons of a plan
            (10^5, 30 times the demo plan's 3,000; the memory of one is in README.md's table
            of the work limits).
        grid_points: most grid points of the tumours' grid boxes (before the inside test), of
            the organs' grid boxes (all organs together), or of the dose grid (about 50 bytes
            each; 2 x 10^7 is a 0.1 mm grid over a 27 mm cube).
        dwells: most dwells of one dwell plan: the candidate dwells of ``dose`` (``step``;
            every channel together) or the dwells of a dwell file (2 x 10^4, a 2.5 mm step
            along 50 m; implant-oar has 336 at a 1 mm step).
        dose_pairs: most point-dwell pairs of one dose calculation: the structures' points
            times the candidate dwells (``dose``), or a dose grid's points times the dwells
            with a time (``dose --nrrd``, ``dicom``, ``view``), evaluated a block at a time
            (5 x 10^8, 500 loaded dwells on a million grid points; ``dicom`` of implant-oar
            needs 1.7 x 10^7; the time at the limit is in README.md's table).
        lp_entries: most entries of the dwell-time LP, its points times the candidate dwells
            (2 x 10^7; design-oar needs 8 x 10^6, ``dose`` of implant-oar 10^6; the memory of
            one is in README.md's table).
        starts: most starts of ``plan --starts`` (each a whole RRT + SQP pipeline).
        tg43_points: most points (lines after the header) of a ``tg43`` CSV (at the limit of
            10^6, about 5 s and 0.5 GB in all; 16 million lines took 88 s and 5.8 GB).
        mesh_triangles: most triangles of one sphere's or cylinder's mesh, which grow with
            its radius to keep the tessellation tolerance (2 x 10^6: a sphere of up to about
            1.6 m, 1.3 million triangles; ``inspect`` of implant-fig8 with a tumour that big
            took 7 s and 0.85 GB, with one that big in the implant (united with a 900 m
            cylinder) 31 s and 1 GB; a 2 m sphere needs 5.2 million, and as a tumour 20 s
            and 2.7 GB).
    """

    sweep_samples: int = 10**5
    grid_points: int = 2 * 10**7
    dwells: int = 20000
    dose_pairs: int = 5 * 10**8
    lp_entries: int = 2 * 10**7
    starts: int = 1000
    tg43_points: int = 10**6
    mesh_triangles: int = 2 * 10**6


_current = WorkLimits()


def work_limits() -> WorkLimits:
    """The work limits in force."""
    return _current


def set_work_limits(**changes: int | None) -> WorkLimits:
    """Replace the work limits named in ``changes`` (``None`` keeps one); the limits before."""
    global _current
    before = _current
    given = {name: value for name, value in changes.items() if value is not None}
    _current = replace(_current, **given)
    return before


def check_work(name: str, count: float, field: str, what: str, smaller: str) -> None:
    """Refuse work past the limit ``name`` of :class:`WorkLimits`.

    Args:
        name: the limit, e.g. ``"grid_points"``.
        count: the estimated work, in the limit's units (may be a float: estimates can
            overflow any integer).
        field: the field or option the work comes from, e.g. ``coverage.grid``.
        what: what is counted, e.g. ``"grid points in the tumours' bounding boxes"``.
        smaller: how to ask for less work, e.g. ``"a coarser coverage.grid"``.

    Raises:
        WorkLimitError: naming ``field``, the estimate and the limit (by its name).
    """
    limit = getattr(_current, name)
    if count > limit:
        shown, most = _distinct(count, limit)
        raise WorkLimitError(
            field,
            f"needs about {shown} {what}, more than the limit {most}; ask for less "
            f"({smaller}) or raise the work limit {name}",
        )


def _distinct(count: float, limit: float) -> tuple[str, str]:
    """``count`` and ``limit`` to 3 significant digits, or to as many more as make them
    differ (100001 against 100000, not 1e+05 against 1e+05)."""
    for digits in range(3, 18):
        shown, most = f"{count:.{digits}g}", f"{limit:.{digits}g}"
        if shown != most:
            break
    return shown, most
