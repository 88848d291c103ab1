"""The layout commands through the real CLI: bad input gives one line and exit code 2; gen-* and show work."""

from __future__ import annotations

import json
import os
import time

import pytest
from PIL import Image

from hidecli.cli import main
from hidecli.layouts import read_layouts
from hidecli.layouts.named import named_layout

GOOD = {"format": "hide-layout/1", "name": "t", "family": "maze",
        "cells": ["#####", "#S..#", "#.#.#", "#..G#", "#####"],
        "block_size": [4.0, 4.0, 4.0], "max_steps": 500, "source": {"generator": "test"}}


def _error_line(capsys, argv) -> str:
    """Run the CLI, insist on exit code 2 and a single `hide: error:` line on stderr; return it."""
    rc = main(argv)
    err = capsys.readouterr().err
    assert rc == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("hide: error: ")
    assert "Traceback" not in err
    return lines[0]


def _with(**changes):
    d = dict(GOOD)
    d.update(changes)
    return d


# ---------------------------------------------------------------------- malformed layout files
# A start or goal *in a wall* cannot be written in this format: `S` and `G` mark their cells and are free
# by construction (there is no separate start/goal field to disagree with `cells`), so that case of the
# issue has no file to test; the nearest faults, a missing or doubled S/G, are tested below.
BAD_LAYOUTS = [
    ("unknown character", _with(cells=["#####", "#S.x#", "#.#.#", "#..G#", "#####"]),
     ["field 'cells'", "unknown character 'x'", "row 1, column 3"]),
    ("ragged rows", _with(cells=["#####", "#S..#", "#.#.", "#..G#", "#####"]), ["field 'cells'", "ragged"]),
    ("missing S", _with(cells=["#####", "#...#", "#.#.#", "#..G#", "#####"]), ["field 'cells'", "missing start"]),
    ("two S", _with(cells=["#####", "#S.S#", "#.#.#", "#..G#", "#####"]), ["field 'cells'", "duplicated start"]),
    ("missing G", _with(cells=["#####", "#S..#", "#.#.#", "#...#", "#####"]), ["field 'cells'", "missing goal"]),
    ("two G", _with(cells=["#####", "#S..#", "#G#.#", "#..G#", "#####"]), ["field 'cells'", "duplicated goal"]),
    ("format version", _with(format="hide-layout/2"), ["field 'format'", "hide-layout/2"]),
    ("unreachable", _with(cells=["#####", "#S#.#", "###.#", "#..G#", "#####"]), ["field 'cells'", "unreachable"]),
    ("missing field", {k: v for k, v in GOOD.items() if k != "max_steps"}, ["missing field 'max_steps'"]),
    ("family", _with(family="boat"), ["field 'family'"]),
    ("3-D maze", _with(cells=[GOOD["cells"], GOOD["cells"]]), ["field 'cells'"]),
    ("block size", _with(block_size=[4, 4]), ["field 'block_size'"]),
    ("block size NaN", _with(block_size=[float("nan"), 4, 4]), ["field 'block_size'"]),
    ("max steps", _with(max_steps=0), ["field 'max_steps'"]),
    ("not an object", [1, 2], ["JSON object"]),
]


@pytest.mark.parametrize("what, obj, needles", BAD_LAYOUTS, ids=[b[0] for b in BAD_LAYOUTS])
def test_bad_layout_json(tmp_path, capsys, what, obj, needles):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(obj), encoding="utf-8")
    line = _error_line(capsys, ["show", str(path)])
    assert str(path) in line
    for needle in needles:
        assert needle in line


@pytest.mark.parametrize("what, obj, needles", BAD_LAYOUTS, ids=[b[0] for b in BAD_LAYOUTS])
def test_bad_layout_jsonl_names_the_line(tmp_path, capsys, what, obj, needles):
    path = tmp_path / "bad.jsonl"
    lines = [json.dumps(GOOD), json.dumps(GOOD), json.dumps(obj), json.dumps(GOOD)]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    line = _error_line(capsys, ["show", str(path)])
    assert f"{path}:3:" in line
    for needle in needles:
        assert needle in line


def test_bad_json(tmp_path, capsys):
    path = tmp_path / "bad.json"
    path.write_text('{"format": "hide-layout/1", "name": ', encoding="utf-8")
    line = _error_line(capsys, ["show", str(path)])
    assert str(path) in line and "bad JSON" in line


def test_bad_json_line_in_jsonl(tmp_path, capsys):
    path = tmp_path / "set.jsonl"
    path.write_text(json.dumps(GOOD) + "\n" + "{not json\n", encoding="utf-8")
    line = _error_line(capsys, ["show", str(path)])
    assert f"{path}:2:" in line and "bad JSON" in line


def test_ragged_3d_slices(tmp_path, capsys):
    good = named_layout("reacher-default").to_dict()
    good["cells"][4] = good["cells"][4][:-1]
    path = tmp_path / "r.json"
    path.write_text(json.dumps(good), encoding="utf-8")
    line = _error_line(capsys, ["show", str(path)])
    assert "field 'cells[4]'" in line


def test_not_utf8_and_missing_file_and_empty_set(tmp_path, capsys):
    path = tmp_path / "latin.json"
    path.write_bytes(b"\xff\xfe{}")
    assert "cannot read" in _error_line(capsys, ["show", str(path)])
    assert "not a named layout" in _error_line(capsys, ["show", str(tmp_path / "nope.json")])
    empty = tmp_path / "empty.jsonl"
    empty.write_text("\n\n", encoding="utf-8")
    assert "empty layout set" in _error_line(capsys, ["show", str(empty)])


# ---------------------------------------------------------------------- generator options
@pytest.mark.parametrize("cmd", ["gen-mazes", "gen-arm", "gen-reacher"])
@pytest.mark.parametrize("args, needle", [
    (["--n", "0"], "--n"), (["--n", "-4"], "--n"), (["--n", "3", "--p-free", "0"], "--p-free"),
    (["--n", "3", "--p-free", "1.01"], "--p-free"), (["--n", "3", "--min-distance", "-1"], "--min-distance"),
    (["--n", "3", "--seed", "-5"], "--seed"),
])
def test_bad_generator_options(tmp_path, capsys, cmd, args, needle):
    out = tmp_path / "out.jsonl"
    assert needle in _error_line(capsys, [cmd, *args, "--out", str(out)])
    assert not out.exists()


@pytest.mark.parametrize("size", ["-1", "0"])
def test_bad_maze_size(tmp_path, capsys, size):
    assert "--size" in _error_line(capsys, ["gen-mazes", "--n", "3", "--size", size,
                                            "--out", str(tmp_path / "o.jsonl")])


def test_unwritable_out(tmp_path, capsys):
    for out, needle in [(tmp_path / "no" / "such" / "dir.jsonl", "does not exist"),
                        (tmp_path, "folder"),
                        (tmp_path / "x.txt", ".jsonl"),
                        (tmp_path / "set.json", ".jsonl")]:
        line = _error_line(capsys, ["gen-mazes", "--n", "3", "--seed", "1", "--out", str(out)])
        assert str(out) in line and needle in line


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write into read-only folders")
def test_read_only_folder(tmp_path, capsys):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        assert "permission" in _error_line(capsys, ["gen-mazes", "--n", "3", "--out", str(ro / "o.jsonl")])
    finally:
        ro.chmod(0o700)


def test_failed_generation_leaves_existing_file_untouched(tmp_path, capsys):
    out = tmp_path / "keep.jsonl"
    out.write_text("precious\n", encoding="utf-8")
    t0 = time.perf_counter()
    line = _error_line(capsys, ["gen-mazes", "--n", "5", "--p-free", "0.05", "--min-distance", "12",
                                "--out", str(out)])
    assert time.perf_counter() - t0 < 10
    assert "no acceptable layout" in line
    assert out.read_text(encoding="utf-8") == "precious\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.jsonl"]  # no temporary file left


# ---------------------------------------------------------------------- generating through the CLI
@pytest.mark.parametrize("cmd", ["gen-mazes", "gen-arm", "gen-reacher"])
def test_same_seed_same_bytes_through_cli(tmp_path, capsys, cmd):
    a, b, c = (tmp_path / f"{k}.jsonl" for k in "abc")
    assert main([cmd, "--n", "20", "--seed", "7", "--out", str(a)]) == 0
    assert main([cmd, "--n", "20", "--seed", "7", "--out", str(b)]) == 0
    assert main([cmd, "--n", "20", "--seed", "8", "--out", str(c)]) == 0
    assert a.read_bytes() == b.read_bytes() != c.read_bytes()
    assert len(read_layouts(a)) == 20
    assert f"wrote 20 layouts to {a} (seed 7)" in capsys.readouterr().out


def test_existing_file_replaced_by_complete_set(tmp_path):
    out = tmp_path / "set.jsonl"
    out.write_text("old\n", encoding="utf-8")
    assert main(["gen-mazes", "--n", "4", "--seed", "3", "--out", str(out)]) == 0
    assert len(read_layouts(out)) == 4


def test_default_out_and_drawn_seed(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "layouts").mkdir()
    assert main(["gen-mazes", "--n", "3"]) == 0
    out = capsys.readouterr().out
    layouts = read_layouts(tmp_path / "layouts" / "random-3.jsonl")
    seed = layouts[0].source["seed"]
    assert f"pass --seed {seed}" in out
    assert main(["gen-mazes", "--n", "3", "--seed", str(seed), "--out", "again.jsonl"]) == 0
    assert (tmp_path / "again.jsonl").read_bytes() == (tmp_path / "layouts" / "random-3.jsonl").read_bytes()


def test_default_out_without_layouts_folder(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert "does not exist" in _error_line(capsys, ["gen-arm", "--n", "3"])


# ---------------------------------------------------------------------- show
def test_show_named(capsys):
    assert main(["show", "complex-flipped"]) == 0
    out = capsys.readouterr().out
    for needle in ("complex-flipped", "maze", "6 × 6", "800", "11 blocks", '"generator": "named"', "S", "G"):
        assert needle in out


def test_show_set_with_index_and_png(tmp_path, capsys):
    png = tmp_path / "m.png"
    assert main(["show", "random-500", "--index", "7", "--png", str(png)]) == 0
    out = capsys.readouterr().out
    assert "random-0007" in out and "of 500" in out
    with Image.open(png) as img:
        assert img.format == "PNG" and img.size[0] > 100


def test_show_reacher_png_has_a_panel_per_slice(tmp_path, capsys):
    flat, cube = tmp_path / "flat.png", tmp_path / "cube.png"
    assert main(["show", "complex-training", "--png", str(flat)]) == 0
    assert main(["show", "reacher-random-500", "--png", str(cube)]) == 0
    out = capsys.readouterr().out
    assert "slice 11" in out
    with Image.open(cube) as img:
        w, h = img.size
    assert w > 600 and h > 400  # a 4 x 3 grid of 12 panels


def test_show_index_out_of_range(capsys):
    line = _error_line(capsys, ["show", "random-500", "--index", "500"])
    assert "random-500.jsonl" in line and "500 layout" in line
    assert "out of range" in _error_line(capsys, ["show", "simple-training", "--index", "-1"])


def test_show_png_unwritable(tmp_path, capsys):
    assert "does not exist" in _error_line(capsys, ["show", "simple-training", "--png",
                                                    str(tmp_path / "no" / "x.png")])
    assert "folder" in _error_line(capsys, ["show", "simple-training", "--png", str(tmp_path)])


def test_help_is_complete(capsys):
    for cmd in ("gen-mazes", "gen-arm", "gen-reacher", "show"):
        assert main([cmd, "--help"]) == 0
        out = capsys.readouterr().out
        assert "Usage" in out and "Example" in out
        if cmd != "show":
            for opt in ("--n", "--p-free", "--min-distance", "--seed", "--out"):
                assert opt in out
