"""File names made of the names a user gives (a scenario's, a ribbon's): they stay in their
folder, whatever the name."""

from __future__ import annotations

from pathlib import Path

import yaml
from hypothesis import given
from hypothesis import strategies as st

from ribbonplan.design.output import output_names
from ribbonplan.evaluation.baseline import baseline_paths
from ribbonplan.io.files import file_stem
from ribbonplan.io.scenario import build_problem, parse_scenario, resolve_scenario_path

ALLOWED = set("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789._-")


@given(st.text(min_size=1))
def test_a_stem_is_one_visible_entry_of_its_folder(name):
    stem = file_stem(name)
    assert len(stem) == len(name) and set(stem) <= ALLOWED
    assert not stem.startswith(".")
    assert Path("out", stem).parent == Path("out") and Path("out", f"{stem}.yaml").name[0] != "."


def test_safe_names_are_kept():
    assert file_stem("implant-fig8_2.v1") == "implant-fig8_2.v1"
    assert file_stem("../x y/ä") == "_._x_y__"


def test_design_and_baseline_outputs_stay_in_their_folder(tmp_path):
    names = output_names("../../etc/evil")
    assert names[:2] == ("_._.._etc_evil-design.yaml", "_._.._etc_evil-design.plan.json")
    document = yaml.safe_load(resolve_scenario_path("no-obstacle").read_text())
    problem = build_problem(parse_scenario(document | {"name": "../evil"}), None)
    for path in baseline_paths(problem, tmp_path):
        assert path.parent == tmp_path and path.name.startswith("_._evil-single.")
