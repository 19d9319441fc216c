"""The report's section on the ``design`` experiment: ribbons, single channels and hand-placed
groups, judged by the dose (its words in ``templates/design.md``)."""

from __future__ import annotations

from typing import Any

from .text import fill, percent, run_note, table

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
            fill(
                "design",
                "scenario",
                design=design_name,
                ribbons_v100=percent(ribbons["statistics"]["V100"]),
                ribbons_normal=f"{ribbons['normal_tissue']['V100_cc']:.0f}",
                ribbons_channels=ribbons["loading"]["channels"],
                ribbons_groups=ribbons["ribbons"],
                single_v100=percent(single["statistics"]["V100"]),
                single_normal=f"{single['normal_tissue']['V100_cc']:.0f}",
                single_channels=single["loading"]["channels"],
                single_groups=single["ribbons"],
                hand=hand_name,
                hand_v100=percent(hand["statistics"]["V100"]),
                hand_normal=f"{hand['normal_tissue']['V100_cc']:.0f}",
                hand_channels=hand["loading"]["channels"],
                hand_loaded=hand["loading"]["channels_loaded"],
            )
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
    channels = [r["loading"]["channels"] for r, _, _ in pairs]
    return fill(
        "design",
        "verdict",
        saved=f"{100 * min(saved):.0f}-{100 * max(saved):.0f}",
        channels=f"{min(channels)}-{max(channels)}",
        v100_gap=f"{100 * v100:.1f}",
        normal_gap=f"{min(normal):.1f}-{max(normal):.1f}",
        groups=", ".join(fill("design", "groups", ribbons=a, single=b) for a, b in groups),
        speed=f"{min(speed):.1f}-{max(speed):.1f}",
    )


def section_design(results: dict[str, dict[str, Any]], out: Any) -> str | None:
    """The section, or None without the ``design`` results."""
    raw = results.get("design")
    if raw is None:
        return None
    return fill(
        "design",
        "section",
        table=table(HEADER, [row(c) for c in raw["cases"]]),
        findings=findings(raw["cases"]),
        note=run_note(raw, f"seed {raw['settings']['seed']}"),
    )
