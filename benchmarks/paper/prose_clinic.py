"""The report's section on the ``clinic`` experiment: the dose as a physicist judges it (its
words in ``templates/clinic.md``)."""

from __future__ import annotations

from typing import Any

from .text import fill, percent, run_note, table

DOSE_HEADER = (
    "scenario",
    "objective",
    "V100",
    "D90 Gy",
    "V150",
    "normal tissue >= P cm³",
    "COIN",
    "mucosa >= 150 % / >= 200 %",
    "mucosa Dmax Gy",
    "total s",
    "TRAK uGy m²",
    "dwells loaded",
    "channels loaded",
    "longest dwell",
)


def dose_row(case: dict[str, Any]) -> list[str]:
    """One row of the dose table."""
    every, mucosa, loading = case["statistics"]["all"], case["mucosa"], case["loading"]
    share = loading["longest_dwell_share"]
    return [
        case["scenario"],
        case["variant"],
        percent(every["V100"]),
        f"{every['D90']:.2f}",
        percent(every["V150"]),
        f"{case['normal_tissue']['V100_cc']:.1f}",
        f"{case['indices']['COIN']:.3f}",
        f"{percent(mucosa['V150'])} / {percent(mucosa['V200'])}",
        f"{mucosa['Dmax']:.1f}",
        f"{case['total_time']:.0f}",
        f"{case['TRAK']:.0f}",
        f"{loading['dwells_loaded']} of {loading['dwells']}",
        f"{loading['channels_loaded']} of {loading['channels']}",
        "-" if share is None else percent(share),
    ]


def organ_rows(cases: list[dict[str, Any]]) -> list[list[str]]:
    """Per case with organs: each organ's D0.1cc, D1cc, D2cc against its limit."""
    rows = []
    for case in cases:
        for organ in case["organs"]:
            within = {True: "yes", False: "**no**", None: "-"}[organ["within_limit"]]
            rows.append(
                [
                    case["variant"],
                    organ["name"],
                    f"{organ['D0.1cc']:.2f}",
                    f"{organ['D1cc']:.2f}",
                    f"{organ['D2cc']:.2f}",
                    f"{organ['limit_D2cc']:g}",
                    within,
                ]
            )
    return rows


def robustness_rows(case: dict[str, Any]) -> list[list[str]]:
    """The robustness table's rows of one case."""
    rows = []
    for row in case["robustness"]:
        organs = [f"{value:.2f}" for value in row["D2cc"].values()]
        rows.append([row["case"], percent(row["V100"]), f"{row['D90']:.2f}", *organs])
    return rows


def findings(cases: dict[tuple[str, str], dict[str, Any]], tight: dict[str, Any]) -> str:
    """The section's findings, from the numbers."""
    demo, alone = cases["implant-fig8", "defaults"], cases["implant-fig8", "tumour terms alone"]
    free = cases["implant-fig8", "no modulation"]
    oar = cases["implant-oar", "defaults"]
    limits = [
        fill(
            "clinic",
            "organ-limit",
            organ=o["name"],
            d2cc=f"{o['D2cc']:.2f}",
            limit=f"{o['limit_D2cc']:g}",
        )
        for o in oar["organs"]
    ]
    return fill(
        "clinic",
        "findings",
        alone_normal=f"{alone['normal_tissue']['V100_cc']:.0f}",
        alone_mucosa=percent(alone["mucosa"]["V200"]),
        demo_normal=f"{demo['normal_tissue']['V100_cc']:.0f}",
        demo_mucosa=percent(demo["mucosa"]["V200"]),
        demo_v100=percent(demo["statistics"]["all"]["V100"]),
        alone_v100=percent(alone["statistics"]["all"]["V100"]),
        demo_coin=f"{demo['indices']['COIN']:.3f}",
        alone_coin=f"{alone['indices']['COIN']:.3f}",
        demo_time=f"{demo['total_time']:.0f}",
        alone_time=f"{alone['total_time']:.0f}",
        free_longest=percent(free["loading"]["longest_dwell_share"]),
        free_dwells=free["loading"]["dwells_loaded"],
        demo_longest=percent(demo["loading"]["longest_dwell_share"]),
        demo_dwells=demo["loading"]["dwells_loaded"],
        demo_loaded=demo["loading"]["channels_loaded"],
        demo_channels=demo["loading"]["channels"],
        oar_v100=percent(oar["statistics"]["all"]["V100"]),
        limits=", ".join(limits),
        tight_v100=percent(tight["statistics"]["all"]["V100"]),
        binding=", ".join(tight["missed"]) or "none",
    )


def command_rows(raw: dict[str, Any]) -> list[list[str]]:
    """The timing table's rows: each command, its median seconds and largest memory (MiB)."""
    return [
        [
            c["scenario"],
            " ".join(["dose", *c["options"]]),
            f"{c['seconds']:.2f}",
            f"{c['memory_mib']:.0f}",
        ]
        for c in raw["commands"]
    ]


def section_clinic(results: dict[str, dict[str, Any]], out: Any) -> str | None:
    """The section, or None without the ``clinic`` results."""
    raw = results.get("clinic")
    if raw is None:
        return None
    cases = {(c["scenario"], c["variant"]): c for c in raw["cases"]}
    tight = next(c for c in raw["cases"] if c["variant"].startswith("rectum"))
    organ_cases = [c for c in raw["cases"] if c["scenario"] == "implant-oar"]
    robust = cases["implant-oar", "defaults"]
    organ_names = [o["name"] for o in robust["organs"]]
    return fill(
        "clinic",
        "section",
        modulation=f"{raw['settings']['options']['weights']['modulation']:g}",
        dose=table(DOSE_HEADER, [dose_row(c) for c in raw["cases"]]),
        organs=table(
            ("objective", "organ", "D0.1cc", "D1cc", "D2cc", "limit", "within"),
            organ_rows(organ_cases),
        ),
        robustness=table(
            ("case", "V100", "D90 Gy", *(f"{n} D2cc Gy" for n in organ_names)),
            robustness_rows(robust),
        ),
        repeats=raw["settings"]["repeats"],
        commands=table(("scenario", "command", "s", "MiB"), command_rows(raw)),
        findings=findings(cases, tight),
        note=run_note(raw, f"seed {raw['settings']['seed']}"),
    )
