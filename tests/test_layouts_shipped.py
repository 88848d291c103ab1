"""The files shipped in layouts/: the named layouts agree with the code, the random sets with their seeds."""

from __future__ import annotations

import pytest

from hidecli.layouts import read_layouts
from hidecli.layouts.fileformat import layouts_to_text
from hidecli.layouts.generate import random_arm_layouts, random_mazes, random_reacher_layouts
from hidecli.layouts.named import NAMED, named_layout
from hidecli.paths import LAYOUTS_DIR


@pytest.mark.parametrize("name", sorted(NAMED))
def test_named_layout_file_equals_code(name):
    path = LAYOUTS_DIR / f"{name}.json"
    assert path.is_file(), f"{path} missing: regenerate as layouts/README.md says"
    (layout,) = read_layouts(path)
    assert layout == named_layout(name)
    assert path.read_text(encoding="utf-8") == layouts_to_text([named_layout(name)], jsonl=False)


def test_no_stray_json_files():
    shipped = {p.stem for p in LAYOUTS_DIR.glob("*.json")}
    assert shipped == set(NAMED)


@pytest.mark.parametrize("stem, make, family", [
    ("random-500", random_mazes, "maze"),
    ("arm-random-500", random_arm_layouts, "arm"),
    ("reacher-random-500", random_reacher_layouts, "reacher"),
])
def test_random_set_regenerates_from_its_recorded_seed(stem, make, family):
    path = LAYOUTS_DIR / f"{stem}.jsonl"
    layouts = read_layouts(path)
    assert len(layouts) == 500 and all(lay.family == family for lay in layouts)
    src = layouts[0].source
    assert [lay.source["index"] for lay in layouts] == list(range(500))
    params = {k: v for k, v in src.items() if k not in ("generator", "seed", "index")}
    again = make(500, seed=src["seed"], **params)
    assert layouts_to_text(again, jsonl=True) == path.read_text(encoding="utf-8")
