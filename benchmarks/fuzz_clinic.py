"""The fuzz campaign's clinic inputs (:mod:`benchmarks.fuzz`): dwell files, option values, TG-43
CSVs and baseline scenarios, each run through the commands that read it.

An input is one of

* a mutated ``dwells.json`` (of ``ribbonplan dose`` on implant-fig8's hand-built plan) through
  ``dicom --dwells`` and ``view --dwells``;
* one to three hostile option values (numbers, dates, names) for ``dose``, ``dicom``,
  ``export`` or ``plan``;
* a mutated along-away CSV (text damaged as bytes, or rows with hostile cells) through
  ``tg43``;
* a mutated small built-in scenario through ``baseline`` (``--method`` ribbonplan or garg,
  2 s per ribbon);
* one to three hostile option values (names, ROIs, organ limits, entry disks) for ``import``
  of implant-fig8's DICOM study (``ribbonplan dicom`` of its hand-built plan, 2 mm voxels).
"""

from __future__ import annotations

import contextlib
import io
import json
import random
from pathlib import Path

import yaml

from ribbonplan.cli import main as cli_main
from ribbonplan.io.scenario import resolve_scenario_path
from ribbonplan.testing import mutate_bytes, mutated_file_bytes

#: One run: the command, its argument list and the output it must not leave when it fails.
Run = tuple[str, list[str], Path | None]

#: Numbers a hostile user types: signs, zero, non-finite, huge, tiny, malformed.
NUMBERS = (
    "0",
    "-1",
    "-0",
    "nan",
    "inf",
    "-inf",
    "1e308",
    "1e-300",
    "2e6",
    "1e5",
    "1_0",
    "0x10",
    "abc",
    "",
    " 3",
    "3.5",
    "1e-3",
    "7",
    "40700",
)
#: Dates: impossible, far, malformed.
DATES = ("2026-13-45", "0001-01-01", "9999-12-31", "yesterday", "2026-02-29", "", "2026-06-01")
#: Names and identifiers: non-Latin scripts, DICOM's delimiters, control characters, long.
NAMES = (
    "山田^太郎",
    "Иванов^Иван",
    "a\\b",
    "\x1b[31mred",
    "line\nbreak",
    "nul\x00",
    "x" * 100000,
    "Doe^John",
    "",
    "=^=^=",
    "  ",
)
#: The options each command is given hostile values of, and the values' kind.
OPTIONS = {
    "dose": {
        "--prescription": NUMBERS,
        "--air-kerma": NUMBERS,
        "--step": NUMBERS,
        "--tip-offset": NUMBERS,
        "--min-dwell-time": NUMBERS,
        "--under-weight": NUMBERS,
        "--hot-level": NUMBERS,
        "--modulation": NUMBERS,
        "--min-v100": NUMBERS,
        "--calibration-date": DATES,
        "--treatment-date": DATES,
        "--source": NAMES,
    },
    "dicom": {
        "--voxel": NUMBERS,
        "--material-hu": NUMBERS,
        "--lumen": NUMBERS,
        "--transfer-tube": NUMBERS,
        "--air-kerma": NUMBERS,
        "--patient-name": NAMES,
        "--patient-id": NAMES,
        "--machine": NAMES,
        "--source-date": DATES,
    },
    "export": {
        "--catheter": NUMBERS,
        "--lumen": NUMBERS,
        "--min-wall": NUMBERS,
        "--transfer-tube": NUMBERS,
    },
    "plan": {
        "--starts": NUMBERS,
        "--workers": NUMBERS,
        "--seed": NUMBERS,
        "--time-limit": NUMBERS,
    },
}
#: ``import``'s options and their hostile values (``--implant implant`` is always given).
IMPORT_OPTIONS = {
    "--name": NAMES,
    "--tumour": (*NAMES, "tumour 1", "implant", "ch01 (t2a[0])"),
    "--organ": (*NAMES, *(f"tumour 1:{value}" for value in NUMBERS), "tumour 1:"),
    "--obstacle": (*NAMES, "tumour 1"),
    "--entry": (
        "auto",
        "",
        "disk:0,0,0,0,0,-1,10",
        "disk:1,2",
        "disk:nan,0,0,0,0,-1,5",
        "disk:0,0,0,0,0,0,5",
        "disk:0,0,200,0,0,-1,5",
        "disk:0,0,0,0,0,-1,1e308",
    ),
}
#: The scenarios a baseline input mutates: few enough channels to plan within the time bound.
BASELINE_SCENARIOS = ("no-obstacle", "two-walls", "multi-ribbon", "homotopy")
#: The along-away points of an unmutated TG-43 CSV (cm).
ALONG_AWAY = "z_cm,y_cm\n0,1\n1,1\n-2,0.5\n0,5\n3.5,2\n"
#: Cells written into a mutated CSV row.
CELLS = (*NUMBERS, "1e7", "z_cm", "1,2,3")


def write_clinic_inputs(folder: str) -> None:
    """The dwell file every dwell-file input mutates, ``ribbonplan dose`` of implant-fig8's
    hand-built plan, and the DICOM study every import input reads (written once, into
    ``folder/dose`` and ``folder/study``)."""
    dose, study = Path(folder) / "dose", Path(folder) / "study"
    plan = str(Path(folder) / "implant-fig8.plan.json")
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        if not (dose / "dwells.json").exists():
            cli_main(["dose", "implant-fig8", plan, "--out", str(dose)])
        if not study.exists():
            cli_main(["dicom", "implant-fig8", plan, "--out", str(study), "--voxel", "2"])


def clinic_runs(rng: random.Random, work: Path, folder: str) -> list[Run]:
    """The runs of one clinic input, drawn with ``rng``; its files go in ``work``."""
    kind = rng.choice((_dwell_runs, _option_runs, _tg43_runs, _baseline_runs, _import_runs))
    return kind(rng, work, folder)


def _dwell_runs(rng: random.Random, work: Path, folder: str) -> list[Run]:
    dwells = work / "dwells.json"
    base = json.loads((Path(folder) / "dose" / "dwells.json").read_text())
    dwells.write_bytes(mutated_file_bytes(base, ".json", rng))
    plan, out, html = str(Path(folder) / "implant-fig8.plan.json"), work / "dicom", work / "v.html"
    return [
        ("dicom", ["dicom", "implant-fig8", plan, "--dwells", str(dwells), "--out", str(out)], out),
        (
            "view",
            ["view", "implant-fig8", plan, "--dwells", str(dwells), "--html", str(html)],
            html,
        ),
    ]


def _option_runs(rng: random.Random, work: Path, folder: str) -> list[Run]:
    command = rng.choice(sorted(OPTIONS))
    chosen = rng.sample(sorted(OPTIONS[command]), rng.randint(1, 3))
    values = [item for option in chosen for item in (option, rng.choice(OPTIONS[command][option]))]
    name = "no-obstacle" if command == "plan" else "implant-fig8"
    plan = str(Path(folder) / f"{name}.plan.json")
    out = work / ("planned.json" if command == "plan" else command)
    given = [name] if command == "plan" else [name, plan]
    extra = ["--stage", "rrt", "-q"] if command == "plan" else []
    return [(command, [command, *given, "--out", str(out), *extra, *values], out)]


def _tg43_runs(rng: random.Random, work: Path, folder: str) -> list[Run]:
    points, out = work / "points.csv", work / "rates.csv"
    lines = ALONG_AWAY.splitlines()
    if rng.random() < 0.5:
        points.write_bytes(mutate_bytes(ALONG_AWAY.encode(), rng))
    else:
        row = rng.randrange(len(lines))
        cells = lines[row].split(",")
        cells[rng.randrange(len(cells))] = rng.choice(CELLS)
        lines[row] = ",".join(cells)
        points.write_text("\n".join(lines) + "\n", encoding="utf-8")
    source = rng.choice(("vs2000", "gammamed-plus-hdr", "none"))
    argv = ["tg43", "--source", source, "--along-away", str(points), "--out", str(out)]
    return [("tg43", argv, out)]


def _baseline_runs(rng: random.Random, work: Path, folder: str) -> list[Run]:
    name = rng.choice(BASELINE_SCENARIOS)
    scenario = work / "s.yaml"
    data = yaml.safe_load(resolve_scenario_path(name).read_text())
    scenario.write_bytes(mutated_file_bytes(data, ".yaml", rng))
    out = work / "baseline"
    method = rng.choice(("ribbonplan", "garg"))
    argv = ["baseline", str(scenario), "--out", str(out), "--method", method]
    return [("baseline", [*argv, "--time-limit", "2", "-q"], out)]


def _import_runs(rng: random.Random, work: Path, folder: str) -> list[Run]:
    chosen = rng.sample(sorted(IMPORT_OPTIONS), rng.randint(1, 3))
    values = [item for option in chosen for item in (option, rng.choice(IMPORT_OPTIONS[option]))]
    out = work / "imported"
    study = str(Path(folder) / "study")
    return [("import", ["import", study, "--out", str(out), "--implant", "implant", *values], out)]
