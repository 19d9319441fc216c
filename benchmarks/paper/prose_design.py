"""The report's section on the ``design`` experiment: ribbons, single channels and hand-placed
groups, judged by the dose."""

from __future__ import annotations

from typing import Any

from .text import percent, run_note, table

INTRO = (
    "`ribbonplan design` places the dwell groups from the dose (candidates under the implant "
    "surface beside each tumour, chosen one at a time by the dwell-time LP, then routed by "
    "RRT + SQP and dosed), on design-fig8, design-oar and a design version of "
    "implant-crowded (its implant and tumours, 10 mm dwell segments). *ribbons*: the design "
    "block's 1 to 6 channels per group, at most 8 groups; *single channels*: one channel per "
    "group, at most 36 (as many as fit); *hand-placed*: the six groups of six channels of "
    "implant-fig8, implant-oar and implant-crowded, planned by the pipeline. Every dose is "
    "`ribbonplan dose`'s (7 Gy, vs2000 at 40700 U, hard D2cc limits), every plan verified; "
    "*s*: the whole design (or plan and dose) on one core."
)
HEADER = (
    "scenario",
    "method",
    "ribbons (channels)",
    "channels loaded",
    "V100",
    "D90 Gy",
    "normal tissue >= P cm³",
    "mucosa >= 200 %",
    "COIN",
    "organs' D2cc Gy (limit)",
    "total time s",
    "s",
)


def row(case: dict[str, Any]) -> list[str]:
    """One case's row."""
    if "error" in case:
        return [
            case["scenario"],
            case["method"],
            f"refused: {case['error']}",
            *["-"] * 8,
            f"{case['seconds']:.0f}",
        ]
    every, loading = case["statistics"], case["loading"]
    widths = ", ".join(str(n) for n in case["channels_per_ribbon"])
    organs = (
        "; ".join(f"{o['name']} {o['D2cc']:.2f} ({o['limit_D2cc']:g})" for o in case["organs"])
        or "-"
    )
    valid = "" if case["valid"] and case["solved"] == case["ribbons"] else " (not all valid)"
    return [
        case["scenario"],
        case["method"],
        f"{case['ribbons']} ({widths}){valid}",
        f"{loading['channels_loaded']} of {loading['channels']}",
        percent(every["V100"]),
        f"{every['D90']:.2f}",
        f"{case['normal_tissue']['V100_cc']:.1f}",
        percent(case["mucosa"]["V200"]),
        f"{case['indices']['COIN']:.3f}",
        organs,
        f"{case['total_time']:.0f}",
        f"{case['seconds']:.0f}",
    ]


def findings(cases: list[dict[str, Any]]) -> str:
    """What the numbers say, scenario by scenario."""
    lines = []
    by = {(c["scenario"], c["method"]): c for c in cases}
    for design_name, hand_name in (
        ("design-fig8", "implant-fig8"),
        ("design-oar", "implant-oar"),
        ("design-crowded", "implant-crowded"),
    ):
        ribbons, single = by.get((design_name, "ribbons")), by.get((design_name, "single channels"))
        hand = by.get((hand_name, "hand-placed"))
        if not ribbons or not single or not hand or any("error" in c for c in (ribbons, single)):
            continue
        lines.append(
            f"- **{design_name}.** Designed ribbons: V100 {percent(ribbons['statistics']['V100'])}"
            f" with {ribbons['normal_tissue']['V100_cc']:.0f} cm³ of normal tissue at the "
            f"prescription, {ribbons['loading']['channels']} channels printed in "
            f"{ribbons['ribbons']} groups; single channels: "
            f"{percent(single['statistics']['V100'])}, "
            f"{single['normal_tissue']['V100_cc']:.0f} cm³, {single['loading']['channels']} "
            f"channels in {single['ribbons']} groups; hand-placed ({hand_name}): "
            f"{percent(hand['statistics']['V100'])}, {hand['normal_tissue']['V100_cc']:.0f} "
            f"cm³, {hand['loading']['channels']} channels printed, "
            f"{hand['loading']['channels_loaded']} loaded."
        )
    lines.append(verdict(by))
    return "\n".join(line for line in lines if line)


def verdict(by: dict[tuple[str, str], dict[str, Any]]) -> str:
    """The plain answer: where ribbons help, from every scenario with all three cases."""
    pairs = [
        (by.get((d, "ribbons")), by.get((d, "single channels")), by.get((h, "hand-placed")))
        for d, h in (
            ("design-fig8", "implant-fig8"),
            ("design-oar", "implant-oar"),
            ("design-crowded", "implant-crowded"),
        )
    ]
    pairs = [p for p in pairs if all(c and "error" not in c for c in p)]
    if not pairs:
        return ""
    v100 = max(abs(r["statistics"]["V100"] - s["statistics"]["V100"]) for r, s, _ in pairs)
    normal = [r["normal_tissue"]["V100_cc"] - s["normal_tissue"]["V100_cc"] for r, s, _ in pairs]
    saved = [1 - r["normal_tissue"]["V100_cc"] / h["normal_tissue"]["V100_cc"] for r, _, h in pairs]
    groups = [(r["ribbons"], s["ribbons"]) for r, s, _ in pairs]
    speed = [s["seconds"] / r["seconds"] for r, s, _ in pairs]
    fewer = ", ".join(f"{a} against {b}" for a, b in groups)
    return (
        f"- **Where ribbons help.** Placing the groups from the dose matters more than their "
        f"width: every design cuts the normal tissue at the prescription by "
        f"{100 * min(saved):.0f}-{100 * max(saved):.0f} % against the hand-placed groups, at "
        f"an equal or higher V100, printing {min(r['loading']['channels'] for r, _, _ in pairs)}"
        f"-{max(r['loading']['channels'] for r, _, _ in pairs)} channels instead of 36. Between "
        f"the designs, ribbons and single channels reach the same V100 (within "
        f"{100 * v100:.1f} points); the single channels leave {min(normal):.1f}-"
        f"{max(normal):.1f} cm³ less normal tissue at the prescription, their lines a little "
        f"farther apart. The ribbons need fewer groups ({fewer} routes through the implant "
        f"and entries on its face) and design "
        f"{min(speed):.1f}-{max(speed):.1f}x faster. In these scenarios the dose does not ask "
        f"for wide ribbons: the LP loads one or two lines beside each tumour."
    )


def section_design(results: dict[str, dict[str, Any]], out: Any) -> str | None:
    """The section, or None without the ``design`` results."""
    raw = results.get("design")
    if raw is None:
        return None
    return "\n\n".join(
        [
            "## Designing the implant from the dose (`ribbonplan design`)",
            INTRO,
            table(HEADER, [row(c) for c in raw["cases"]]),
            findings(raw["cases"]),
            run_note(raw, f"seed {raw['settings']['seed']}"),
        ]
    )
