"""The layout model: file format round trips, named shapes against the authors' mazes, mirroring, BFS."""

from __future__ import annotations

import numpy as np
import pytest

from hidecli.errors import LayoutError
from hidecli.layouts import Layout, bfs_distances, read_layouts, write_layouts
from hidecli.layouts.fileformat import layouts_to_text
from hidecli.layouts.generate import path_blocks
from hidecli.layouts.named import NAMED, named_layout
from hidecli.layouts.resolve import layout_file, load_layout, load_layouts

ALL_NAMED = sorted(NAMED)


# ---------------------------------------------------------------------- round trips
@pytest.mark.parametrize("name", ALL_NAMED)
def test_named_round_trip_json(tmp_path, name):
    layout = named_layout(name)
    path = tmp_path / f"{name}.json"
    write_layouts(path, [layout])
    (back,) = read_layouts(path)
    assert back == layout
    assert back.shape == layout.shape and back.start == layout.start and back.goal == layout.goal
    assert np.array_equal(back.free, layout.free)
    assert back.block_size == layout.block_size and back.max_steps == layout.max_steps
    # writing what was read gives the same bytes (stable, diff-friendly)
    assert layouts_to_text([back], jsonl=False) == path.read_text(encoding="utf-8")


def test_all_named_round_trip_jsonl(tmp_path):
    layouts = [named_layout(n) for n in ALL_NAMED]
    path = tmp_path / "all.jsonl"
    write_layouts(path, layouts)
    text = path.read_text(encoding="utf-8")
    assert len(text.splitlines()) == len(layouts)
    back = read_layouts(path)
    assert back == layouts
    assert layouts_to_text(back, jsonl=True) == text


def test_json_holds_exactly_one_layout(tmp_path):
    with pytest.raises(LayoutError, match="exactly one"):
        write_layouts(tmp_path / "two.json", [named_layout("simple-training")] * 2)


# ---------------------------------------------------------------------- named shapes vs reference facts §1.2
# The authors' structures, row i = 0 first (row 0 = smallest y), 1 wall, 0 free, r start, + goal.
# World position of structure cell (i, j): x = 4 j - offset, y = 4 i - offset.
AUTHORS = {
    "simple": ([[1, 1, 1, 1, 1], [1, "r", 0, 0, 1], [1, 1, 1, 0, 1], [1, "+", 0, 0, 1], [1, 1, 1, 1, 1]], 8),
    "complex": ([[1] * 6, [1, 0, 0, 0, 0, 1], [1, 0, 0, 1, 0, 1], [1, 0, 1, 1, 0, 1], [1, "r", 1, "+", 0, 1],
                 [1] * 6], 10),
}
# facts table: start (x, y), goal (x, y), episode length, shortest path in moves (blocks - 1)
EXPECTED = {
    "simple-training": ((-4, -4), (-4, 4), 500, 6),
    "simple-backward": ((-4, 4), (-4, -4), 500, 6),
    "simple-flipped": ((4, -4), (4, 4), 500, 6),
    "complex-training": ((-6, 6), (2, 6), 800, 10),
    "complex-backward": ((2, 6), (-6, 6), 800, 10),
    "complex-flipped": ((2, -6), (-6, -6), 800, 10),
}


def _world(layout: Layout, cell: tuple[int, int], offset: int) -> tuple[int, int]:
    row, col = cell
    i = layout.shape[0] - 1 - row  # text row 0 is the top, the authors' row 0 the bottom
    return 4 * col - offset, 4 * i - offset


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_named_maze_matches_authors(name):
    layout = named_layout(name)
    start, goal, steps, moves = EXPECTED[name]
    offset = AUTHORS[name.split("-")[0]][1]
    assert _world(layout, layout.start, offset) == start
    assert _world(layout, layout.goal, offset) == goal
    assert layout.max_steps == steps and layout.family == "maze"
    assert layout.block_size == (4.0, 4.0, 4.0)
    assert layout.shortest_path() == moves + 1


@pytest.mark.parametrize("which", ["simple", "complex"])
def test_training_walls_match_authors(which):
    structure, _ = AUTHORS[which]
    layout = named_layout(f"{which}-training")
    walls = np.array([[c == 1 for c in row] for row in structure])[::-1]  # authors' row 0 at the bottom
    assert np.array_equal(~layout.free, walls)


def test_simple_training_cells_text():
    assert named_layout("simple-training").cells == ["#####", "#G..#", "###.#", "#S..#", "#####"]
    assert named_layout("simple-training").start == (3, 1)  # bottom-left, world (-4, -4)


def test_other_named_layouts():
    for name in ("empty-maze", "empty-maze-large"):
        lay = named_layout(name)
        assert lay.family == "maze" and lay.free[1:-1, 1:-1].all() and not lay.free[0].any()
    for name in ("arm-maze", "empty-arm"):
        lay = named_layout(name)
        assert lay.family == "arm" and lay.shape == (9, 9) and lay.block_size == (0.05, 0.05, 0.03)
        assert lay.max_steps == 800
    r = named_layout("reacher-default")
    assert r.family == "reacher" and r.shape == (12, 12, 12) and r.max_steps == 200
    assert r.block_size == pytest.approx((2 * np.pi / 12,) * 3)


def test_unknown_named_layout():
    with pytest.raises(LayoutError, match="not a named layout"):
        named_layout("complex-sideways")


# ---------------------------------------------------------------------- mirroring and swapping
def test_mirror_x_reverses_columns():
    lay = named_layout("complex-training")
    m = lay.mirrored("x")
    assert m.cells == [row[::-1] for row in lay.cells]
    assert m.start == (lay.start[0], lay.shape[1] - 1 - lay.start[1])


def test_mirror_y_reverses_rows():
    lay = named_layout("complex-training")
    m = lay.mirrored("y")
    assert m.cells == lay.cells[::-1]
    assert m.goal == (lay.shape[0] - 1 - lay.goal[0], lay.goal[1])


@pytest.mark.parametrize("name", ["simple-training", "complex-training", "arm-maze", "reacher-default"])
def test_mirror_and_swap_are_involutions_and_keep_path_length(name):
    lay = named_layout(name)
    for t in (lambda l: l.mirrored("x"), lambda l: l.mirrored("y"), lambda l: l.swapped()):
        once = t(lay)
        assert once.shortest_path() == lay.shortest_path()
        assert t(once) == lay
    assert lay.swapped().start == lay.goal and lay.swapped().goal == lay.start


def test_mirror_3d_flips_last_axes_only():
    lay = named_layout("reacher-default")
    m = lay.mirrored("x")
    assert m.start == (lay.start[0], lay.start[1], 11 - lay.start[2])
    assert np.array_equal(m.free, lay.free[:, :, ::-1])


def test_mirror_bad_axis():
    with pytest.raises(LayoutError, match="axis"):
        named_layout("simple-training").mirrored("z")


def test_named_variants_are_derived_from_training():
    assert named_layout("simple-backward") == named_layout("simple-training").swapped("simple-backward")
    assert named_layout("simple-flipped") == named_layout("simple-training").mirrored("x", "simple-flipped")
    assert named_layout("complex-flipped") == (named_layout("complex-training").mirrored("y")
                                               .swapped("complex-flipped"))


# ---------------------------------------------------------------------- shortest paths
def test_bfs_distances_small_grid():
    free = np.array([[1, 1, 1], [0, 0, 1], [1, 1, 1]], dtype=bool)
    d = bfs_distances(free, (0, 0))
    assert d.tolist() == [[0, 1, 2], [-1, -1, 3], [6, 5, 4]]
    assert bfs_distances(free, (1, 0)).max() == -1  # from a wall: nothing reachable


def test_path_blocks_agrees_with_bfs():
    rng = np.random.default_rng(7)
    for shape in [(6, 6), (9, 9), (5, 6, 7)]:
        for _ in range(100):
            free = rng.random(shape) < 0.6
            cells = np.argwhere(free)
            if len(cells) < 2:
                continue
            s, g = (tuple(int(v) for v in cells[k]) for k in rng.choice(len(cells), 2, replace=False))
            d = bfs_distances(free, s)[g]
            assert path_blocks(free, s, g) == (None if d < 0 else d + 1)


# ---------------------------------------------------------------------- resolving names
def test_resolve_named_shipped_and_path(tmp_path):
    assert layout_file("complex-flipped") is None  # a name wins over the shipped file of the same stem
    assert load_layout("complex-flipped") == named_layout("complex-flipped")
    assert layout_file("random-500").name == "random-500.jsonl"
    assert len(load_layouts("random-500")) == 500
    path = tmp_path / "mine.json"
    write_layouts(path, [named_layout("empty-maze")])
    assert load_layout(str(path)) == named_layout("empty-maze")
    with pytest.raises(LayoutError, match="holds 500 layouts"):
        load_layout("random-500")
    with pytest.raises(LayoutError, match="not a named layout"):
        load_layouts(str(tmp_path / "absent.json"))
