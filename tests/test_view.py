"""The viewer: the ``view`` command's outputs, and view.html rendered by a real headless Chromium.

The browser test needs Debian's ``chromium`` and ``chromium-driver`` (``.ci/run`` installs
them). It is skipped where they are missing, except in CI (``CI`` set), where it fails.
"""

from __future__ import annotations

import os
import re
import shutil
import tempfile
from pathlib import Path

import matplotlib.image
import numpy as np
import pytest

from ribbonplan.channels import plan_channels
from ribbonplan.cli import main
from ribbonplan.dose.grid import DoseGrid, grid_axes
from ribbonplan.errors import OutputError
from ribbonplan.exporters.view import (
    ISODOSE_LEVELS,
    PLOT_ID,
    RIBBON_PALETTE,
    SCENE_COLOURS,
    IsodoseView,
    build_figure,
    colour_rgb,
    isodose_traces,
    ribbon_colours,
    ribbon_views,
    write_html,
)
from ribbonplan.io.files import write_atomically
from ribbonplan.io.plan import write_plan
from ribbonplan.io.scenario import load_scenario
from ribbonplan.plans import Plan
from ribbonplan.testing import (
    implant_fig8_plan,
    plan_of,
    ribbon_plan,
    steps_to_entry,
    straight_steps,
)

CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--enable-unsafe-swiftshader",  # WebGL in software, where there is no GPU
    "--window-size=1200,900",
)


@pytest.fixture(scope="module")
def multi_ribbon_plan(tmp_path_factory) -> Path:
    problem = load_scenario("multi-ribbon")
    plan = plan_of(problem, [steps_to_entry(problem, spec) for spec in problem.ribbons])
    return write_plan(plan, tmp_path_factory.mktemp("view") / "multi.plan.json")


def distinct_colours(path: Path) -> np.ndarray:
    """(n, 3) the distinct RGB colours (0-255) of a PNG file."""
    pixels = matplotlib.image.imread(path)[..., :3]
    return np.unique((pixels.reshape(-1, 3) * 255).round().astype(int), axis=0)


def test_view_command_writes_page_and_picture(multi_ribbon_plan, tmp_path, capsys):
    html, png = tmp_path / "v.html", tmp_path / "v.png"
    args = ["view", "multi-ribbon", str(multi_ribbon_plan), "--html", str(html), "--png", str(png)]
    assert main(args) == 0
    assert str(html) in capsys.readouterr().out
    text = html.read_text(encoding="utf-8")
    # Self-contained: plotly.js is inlined, no script or style is loaded from elsewhere.
    # (Plain booleans: pytest's diff of a 5 MB string would take minutes.)
    inlined = "window.Plotly = Plotly" in text and len(text) > 3_000_000
    external = re.findall(r"<(?:script|link)\b[^>]*\b(?:src|href)=", text)
    assert inlined and external == []
    missing = [
        f for f in ("r1: 3 channels", "total curvature", "total torsion", PLOT_ID) if f not in text
    ]
    assert missing == []
    assert len(distinct_colours(png)) > 100
    assert [p.name for p in tmp_path.iterdir()] == sorted(["v.html", "v.png"])


def test_view_command_defaults_to_a_page_beside_the_plan(multi_ribbon_plan):
    assert main(["view", "multi-ribbon", str(multi_ribbon_plan)]) == 0
    page = multi_ribbon_plan.with_suffix(".html")
    assert page.is_file()
    assert "window.Plotly = Plotly" in page.read_text(encoding="utf-8")


def test_view_command_missing_plan_is_one_line(tmp_path, capsys):
    assert main(["view", "multi-ribbon", str(tmp_path / "none.json")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "none.json" in err[0]


@pytest.fixture(scope="module")
def fig8_figure():
    problem = load_scenario("implant-fig8")
    plan = implant_fig8_plan(problem)
    return problem, plan, build_figure(problem, plan)


def test_picture_names_the_ribbons_only_while_the_legend_fits(fig8_figure, monkeypatch):
    from matplotlib.figure import Figure

    from ribbonplan.exporters import picture

    problem, plan, _ = fig8_figure
    legends = []
    for most in (len(plan.ribbons), len(plan.ribbons) - 1):
        monkeypatch.setattr(picture, "PNG_LEGEND_MAX", most)
        axes = Figure().add_subplot(projection="3d")
        picture.draw_plan(axes, problem, plan)
        legend = axes.get_legend()
        legends.append(None if legend is None else [t.get_text() for t in legend.get_texts()])
    assert legends == [[r.name for r in plan.ribbons], None]


def traces_named(figure) -> dict[str, dict]:
    return {trace["name"]: trace for trace in figure["data"]}


def xyz(trace: dict) -> np.ndarray:
    """(n, 3) a trace's points (mm)."""
    return np.stack([trace["x"], trace["y"], trace["z"]], axis=1)


def test_figure_has_every_part(fig8_figure):
    problem, _, figure = fig8_figure
    names = [trace["name"] for trace in figure["data"]]
    assert names[:4] == ["implant", "tumour 1", "tumour 2", "tumour 3"]
    assert "entry" in names
    for spec in problem.ribbons:
        assert spec.name in names and f"{spec.name} dwell points" in names
        assert f"{spec.name} channel numbers" in names
    implant = figure["data"][0]
    assert implant["type"] == "mesh3d" and implant["opacity"] == pytest.approx(0.15)
    ribbon = figure["data"][names.index("t2a")]
    assert "t2a: 6 channels" in ribbon["hovertext"] and "rad" in ribbon["hovertext"]
    assert ribbon["color"] == ribbon_colours([s.name for s in problem.ribbons])["t2a"]
    assert ribbon["legendgroup"] == "t2a"
    # The mesh: its vertices and faces, as the ribbon's solid has them.
    view = next(v for v in ribbon_views(problem, fig8_figure[1]) if v.name == "t2a")
    np.testing.assert_allclose(xyz(ribbon), view.solid.vertices)
    faces = np.stack([ribbon["i"], ribbon["j"], ribbon["k"]], axis=1)
    np.testing.assert_array_equal(faces, view.solid.faces)
    layout = figure["layout"]
    title = layout["title"]["text"]
    assert "6/6 ribbons solved" in title and "36 channels (lengths 32.2-86.4 mm)" in title
    assert layout["scene"]["xaxis"]["title"]["text"] == "x mm"
    assert layout["template"]["layout"]["scene"]  # plotly's default template, as go.Figure's


def test_figure_is_plotly_s_own(tmp_path):
    """The figure is the data plotly's graph objects make of it: every attribute valid (they
    raise on any other), and the same once written (arrays as typed arrays)."""
    import plotly.graph_objects as go
    from _plotly_utils.utils import convert_to_base64

    problem = load_scenario("implant-fig8")
    plan = implant_fig8_plan(problem)
    figure = build_figure(problem, plan, isodose=IsodoseView(blob_dose((0.0, 0.0, 30.0)), 5.0))
    validated = go.Figure(figure).to_dict()
    convert_to_base64(figure)
    assert validated == figure


def test_ribbon_colours_never_are_scene_colours():
    """Ribbons take one palette, the implant, obstacles and tumours colours outside it: no
    ribbon, however many, has a scene colour or one close to it."""
    assert not set(RIBBON_PALETTE) & set(SCENE_COLOURS)
    names = [f"r{i}" for i in range(200)]
    colours = list(ribbon_colours(names).values())
    assert not set(colours) & set(SCENE_COLOURS)
    assert len(set(colours[:35])) == 35  # the palette and four shades of it
    rgb = np.array([colour_rgb(c) for c in colours])
    scene = np.array([colour_rgb(c) for c in SCENE_COLOURS])
    closest = np.linalg.norm(rgb[:, None] - scene[None], axis=2).min()
    assert closest > 0.15, f"a ribbon colour lies {closest:.3f} from a scene colour"


def test_figure_colours_are_disjoint(fig8_figure):
    """Tumours (implant-fig8) and obstacles (two-walls) against the ribbons of the figures."""
    problem, _, figure = fig8_figure
    two_walls = load_scenario("two-walls")
    walls = build_figure(
        two_walls,
        plan_of(two_walls, [steps_to_entry(two_walls, spec) for spec in two_walls.ribbons]),
    )
    for scenario, fig in ((problem, figure), (two_walls, walls)):
        traces = traces_named(fig)
        ribbons = {traces[spec.name]["color"] for spec in scenario.ribbons}
        shapes = {
            t["color"]
            for name, t in traces.items()
            if name.split()[0] in ("implant", "tumour", "obstacle")
        }
        assert shapes and ribbons and not ribbons & shapes
    assert traces_named(walls)["obstacle 1"]["color"] != traces_named(figure)["tumour 1"]["color"]


def test_hovers_name_the_channels(fig8_figure):
    problem, plan, figure = fig8_figure
    traces = traces_named(figure)
    channels = plan_channels(problem, plan, 1.0)  # as channels.csv has them
    for spec in problem.ribbons:
        mine = [c for c in channels if c.ribbon == spec.name]
        # The ribbon: each channel's number, label and length (the one definition).
        hover = traces[spec.name]["hovertext"]
        for channel in mine:
            assert f"ch{channel.number:02d} ({channel.label}): {channel.length:.1f} mm" in hover
        assert "from the entry face to the tip" in hover
        # The numbers at the entry face, one text marker per channel.
        numbers = traces[f"{spec.name} channel numbers"]
        assert "text" in numbers["mode"] and numbers["text"] == [str(c.number) for c in mine]
        entries = xyz(numbers)
        np.testing.assert_allclose(entries, [c.entry for c in mine], atol=1e-9)
        np.testing.assert_allclose(problem.entry.plane_offset(entries), 0, atol=1e-9)
        assert all(
            f"length {c.length:.1f} mm" in h
            for c, h in zip(mine, numbers["hovertext"], strict=True)
        )
        # Dwell points: ribbon, channel number and dwell index.
        dwell = traces[f"{spec.name} dwell points"]["hovertext"]
        expected = [
            f"ribbon {spec.name}, ch{c.number:02d} ({c.label}), dwell point {j + 1} of {count}"
            for c in mine
            for count in [len(c.dwell_points)]
            for j in range(count)
        ]
        assert len(dwell) == len(expected)
        assert all(h.startswith(e) for h, e in zip(dwell, expected, strict=True))
    assert "ch36 (t3b[5])" in traces["t3b"]["hovertext"]


def test_view_of_a_plan_that_cannot_be_exported():
    """The viewer shows any plan: a ribbon turned back up into the implant has no channel
    lengths (its hover says why), and the other ribbons keep the exporters' numbers."""
    problem = load_scenario("multi-ribbon")
    steps = [steps_to_entry(problem, spec) for spec in problem.ribbons]
    turn = straight_steps(np.pi / 0.09, problem.limits.max_step)
    turn[:, 1] = 0.09 * turn[:, 0]  # half a turn at curvature 0.09/mm: heading back up
    plan = plan_of(problem, steps)
    plan = Plan(
        plan.scenario, plan.delta, (ribbon_plan(problem.ribbons[0], turn), *plan.ribbons[1:])
    )
    views = ribbon_views(problem, plan)
    assert views[0].channels == () and "unavailable" in views[0].hover
    assert [c.number for c in views[1].channels] == [4, 5, 6]
    traces = traces_named(build_figure(problem, plan, views))
    assert traces["r2 channel numbers"]["text"] == ["4", "5", "6"]
    assert len(traces["r1 dwell points"]["x"]) == len(views[0].dwell_points) > 0


def test_failed_write_leaves_no_file(tmp_path):
    target = tmp_path / "page.html"
    target.write_text("old")

    def broken(path: Path) -> None:
        path.write_text("half")
        raise OSError("disk full")

    with pytest.raises(OutputError, match="disk full"):  # one line naming the file
        write_atomically(target, broken)
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["page.html"]


def blob_dose(centre, peak: float = 10.0, width: float = 50.0) -> DoseGrid:
    """A Gaussian dose (Gy) ``peak * exp(-r^2 / width)`` around ``centre`` on a 1 mm grid."""
    axes = grid_axes(np.array([np.subtract(centre, 12), np.add(centre, 12)]), 1.0)
    x, y, z = np.meshgrid(*[a - c for a, c in zip(axes, centre, strict=True)], indexing="ij")
    return DoseGrid(axes, 1.0, peak * np.exp(-(x**2 + y**2 + z**2) / width))


def test_isodose_traces_lie_at_the_levels_of_the_dose():
    centre = (1.0, -2.0, 30.0)
    grid = blob_dose(centre)
    traces = isodose_traces(IsodoseView(grid, 5.0))
    assert [(t["isomin"], t["isomax"]) for t in traces] == [(5.0, 5.0), (7.5, 7.5)]
    assert [t["name"] for t in traces] == ["100% isodose (5 Gy)", "150% isodose (7.5 Gy)"]
    assert ISODOSE_LEVELS == (1.0, 1.5) and all(t["showlegend"] for t in traces)
    assert {t["type"] for t in traces} == {"isosurface"}
    trace = traces[0]
    points = xyz(trace)
    r2 = np.sum((points - centre) ** 2, axis=1)
    np.testing.assert_allclose(trace["value"], 10.0 * np.exp(-r2 / 50.0), rtol=1e-5)
    # Cropped to the hot part, with every point at or above the level kept and a margin.
    assert len(points) < grid.dose.size
    assert np.sqrt(r2).max() > np.sqrt(50 * np.log(2)) + 1.5
    assert isodose_traces(IsodoseView(grid, 50.0)) == []  # nothing reaches the level


def _browser_or_skip() -> tuple[str, str]:
    chromium, driver = shutil.which("chromium"), shutil.which("chromedriver")
    if chromium and driver:
        return chromium, driver
    message = "headless Chromium needs Debian's chromium and chromium-driver packages"
    if os.environ.get("CI"):
        pytest.fail(f"{message}; .ci/run should have installed them")
    pytest.skip(message)


def test_view_renders_in_headless_chromium(tmp_path):
    chromium, driver_path = _browser_or_skip()
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import WebDriverWait

    problem = load_scenario("implant-fig8")
    plan = implant_fig8_plan(problem)
    isodose = IsodoseView(blob_dose((0.0, 0.0, 30.0)), 5.0)
    page = write_html(problem, plan, tmp_path / "view.html", isodose=isodose)
    options = webdriver.ChromeOptions()
    options.binary_location = chromium
    for flag in (*CHROMIUM_FLAGS, f"--user-data-dir={tempfile.mkdtemp(dir=tmp_path)}"):
        options.add_argument(flag)
    browser = webdriver.Chrome(service=Service(driver_path), options=options)
    try:
        browser.get(page.as_uri())
        script = f"const d = document.getElementById('{PLOT_ID}'); return d && d._fullData"
        traces = WebDriverWait(browser, 60).until(lambda b: b.execute_script(script + ".length"))
        isosurfaces = browser.execute_script(
            script + ".filter(t => t.type === 'isosurface' && t.visible === true).length"
        )
        WebDriverWait(browser, 60).until(
            lambda b: b.find_elements(By.CSS_SELECTOR, f"#{PLOT_ID} .gl-container canvas")
        )
        webgl = browser.execute_script(
            "const c = document.querySelector('.gl-container canvas');"
            "return !!(c.getContext('webgl') || c.getContext('webgl2'));"
        )
        shot = tmp_path / "shot.png"
        browser.save_screenshot(str(shot))
    finally:
        browser.quit()
    assert traces == len(build_figure(problem, plan, isodose=isodose)["data"])
    assert isosurfaces == 2
    assert webgl
    colours = distinct_colours(shot)
    assert len(colours) > 500, "the screenshot is (nearly) blank"
    # The ribbons are drawn: some pixels carry each of the first ribbons' hues.
    for name in ("t2a", "t2b"):
        hex_colour = ribbon_colours([s.name for s in problem.ribbons])[name]
        rgb = np.array([int(hex_colour[i : i + 2], 16) for i in (1, 3, 5)])
        hue = rgb / np.linalg.norm(rgb)
        lit = colours[np.linalg.norm(colours, axis=1) > 60]
        cosine = lit @ hue / np.linalg.norm(lit, axis=1)
        assert (cosine > 0.995).sum() > 20, f"no pixels of ribbon {name}'s colour"
