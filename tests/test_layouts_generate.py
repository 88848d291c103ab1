"""Random layout generators: invariants over hundreds of layouts, the free fraction, determinism."""

from __future__ import annotations

import time

import numpy as np
import pytest

from hidecli.errors import LayoutError
from hidecli.layouts import bfs_distances
from hidecli.layouts.fileformat import layouts_to_text
from hidecli.layouts.generate import random_arm_layouts, random_mazes, random_reacher_layouts


def _adjacent(a, b) -> bool:
    return sum(abs(x - y) for x, y in zip(a, b)) == 1


def _common_invariants(layouts, min_distance):
    for lay in layouts:
        assert lay.free[lay.start] and lay.free[lay.goal]
        assert lay.start != lay.goal and not _adjacent(lay.start, lay.goal)
        d = bfs_distances(lay.free, lay.start)[lay.goal]  # independent of the generator's own BFS
        assert d >= 0, "goal unreachable"
        assert d + 1 >= min_distance
        assert lay.shortest_path() == d + 1


@pytest.fixture(scope="module")
def mazes():
    return random_mazes(600, seed=11)


def test_maze_invariants(mazes):
    assert len(mazes) == 600
    _common_invariants(mazes, 5)
    for k, lay in enumerate(mazes):
        assert lay.shape == (6, 6) and lay.family == "maze"
        assert lay.block_size == (4.0, 4.0, 4.0) and lay.max_steps == 800
        fence = np.ones((6, 6), dtype=bool)
        fence[1:-1, 1:-1] = False
        assert not lay.free[fence].any(), "fence must be walls"
        assert lay.source == {"generator": "hide gen-mazes", "size": 4, "p_free": 0.7, "min_distance": 5,
                              "seed": 11, "index": k}
        assert lay.name == f"random-{k:04d}"
    # the distance range of the authors' RandomMazes_07_5 set is 5-11; ours should look alike
    dists = [lay.shortest_path() for lay in mazes]
    assert min(dists) == 5 and 8 <= max(dists) <= 13


def test_maze_start_and_goal_spread_over_the_interior(mazes):
    starts = {lay.start for lay in mazes}
    goals = {lay.goal for lay in mazes}
    assert len(starts) == 16 and len(goals) == 16  # every interior block gets used


def _conditional_free_fraction(p, size, min_distance, n_grids, seed):
    """Reference value, computed without the generator: E[free fraction | accepted].

    The generator keeps a grid G (i.i.d. blocks) with probability A(G) = (ordered free pairs at distance
    >= need) / (m (m - 1)), since its start/goal pair is uniform. So the accepted mean is
    E[F A] / E[A] over unconditioned grids, estimated here by Monte Carlo with exact A per grid."""
    rng = np.random.default_rng(seed)
    need = max(min_distance, 3)
    num = den = 0.0
    for _ in range(n_grids):
        inner = rng.random((size, size)) < p
        free = np.zeros((size + 2, size + 2), dtype=bool)
        free[1:-1, 1:-1] = inner
        cells = [tuple(c) for c in np.argwhere(free)]
        m = len(cells)
        if m < 2:
            continue
        ok = 0
        for c in cells:
            dist = bfs_distances(free, c)
            ok += int(((dist + 1) >= need).sum())  # walls/unreachable are -1 -> 0 < need
        a = ok / (m * (m - 1))
        num += inner.mean() * a
        den += a
    return num / den


@pytest.mark.parametrize("p", [0.7, 0.5])
def test_maze_free_fraction_matches_conditioned_expectation(p):
    """Accepted mazes are conditioned on a long enough path, so their free fraction is *above* p.
    We compare it to the reference conditional mean. Tolerance: the generator mean over 800 mazes of 16
    blocks has a standard error of about sqrt(p(1-p)/16)/sqrt(800) ~ 0.004, the reference over 2000
    grids (weighted) about 0.004; 0.025 is more than 4 combined standard errors, and far below the gap a
    wrong procedure gives (e.g. rejecting only unreachable pairs, or non-uniform start/goal)."""
    observed = np.mean([lay.free[1:-1, 1:-1].mean() for lay in random_mazes(800, p_free=p, seed=3)])
    expected = _conditional_free_fraction(p, 4, 5, 2000, seed=4)
    assert expected > p  # the bias is real...
    assert observed == pytest.approx(expected, abs=0.025)  # ...and the generator has exactly it


def test_reacher_free_fraction_near_p():
    """In 3-D at p = 0.7 almost every free cell is in one giant component, so acceptance hardly depends
    on the free fraction and the conditioning bias is negligible; 100 layouts x 1728 cells give a
    standard error of ~0.001, so 0.01 is a safe tolerance."""
    layouts = random_reacher_layouts(100, seed=5)
    assert np.mean([lay.free.mean() for lay in layouts]) == pytest.approx(0.7, abs=0.01)


def test_p_one_gives_open_interior():
    for lay in random_mazes(50, p_free=1.0, seed=1):
        assert lay.free[1:-1, 1:-1].all()


def test_min_distance_below_three_still_never_adjacent():
    layouts = random_mazes(400, min_distance=1, seed=2)
    _common_invariants(layouts, 3)
    assert min(lay.shortest_path() for lay in layouts) == 3


def test_larger_maze_and_larger_distance():
    layouts = random_mazes(100, size=12, min_distance=15, seed=8)
    assert all(lay.shape == (14, 14) for lay in layouts)
    _common_invariants(layouts, 15)


def test_arm_invariants():
    layouts = random_arm_layouts(300, seed=12)
    _common_invariants(layouts, 5)
    ring = np.ones((9, 9), dtype=bool)
    ring[1:-1, 1:-1] = False
    for lay in layouts:
        assert lay.shape == (9, 9) and lay.family == "arm" and lay.max_steps == 800
        assert lay.block_size == (0.05, 0.05, 0.03)
        assert lay.free[ring].all(), "the outer ring of the table is free"
        assert lay.source["generator"] == "hide gen-arm"
    assert not all(lay.free.all() for lay in layouts)


def test_reacher_invariants():
    layouts = random_reacher_layouts(200, seed=13)
    _common_invariants(layouts, 5)
    for lay in layouts:
        assert lay.shape == (12, 12, 12) and lay.family == "reacher" and lay.max_steps == 200
        assert lay.block_size == pytest.approx((2 * np.pi / 12,) * 3)
        assert len(lay.cells) == 12 and all(len(s) == 12 for s in lay.cells)


@pytest.mark.parametrize("make", [random_mazes, random_arm_layouts, random_reacher_layouts])
def test_determinism(make):
    a = layouts_to_text(make(30, seed=99), jsonl=True)
    assert a == layouts_to_text(make(30, seed=99), jsonl=True)
    assert a != layouts_to_text(make(30, seed=100), jsonl=True)
    # a short set is the start of a longer one with the same seed
    assert layouts_to_text(make(60, seed=99), jsonl=True).startswith(a)


@pytest.mark.parametrize("kwargs, match", [
    ({"n": 0}, "--n"), ({"n": -3}, "--n"), ({"size": 0}, "--size"), ({"size": -2}, "--size"),
    ({"p_free": 0.0}, "--p-free"), ({"p_free": 1.5}, "--p-free"), ({"p_free": -0.1}, "--p-free"),
    ({"p_free": float("nan")}, "--p-free"), ({"min_distance": 0}, "--min-distance"),
    ({"seed": -1}, "--seed"), ({"min_distance": 17}, "impossible"), ({"size": 1}, "larger --size"),
])
def test_bad_parameters(kwargs, match):
    args = {"n": 5, "seed": 0, **kwargs}
    with pytest.raises(LayoutError, match=match):
        random_mazes(**args)


@pytest.mark.parametrize("make, kwargs", [
    (random_mazes, {"p_free": 0.05, "min_distance": 10}),
    (random_mazes, {"min_distance": 16}),  # 16 interior blocks: only possible with a snake, practically never
    (random_arm_layouts, {"p_free": 0.02, "min_distance": 60}),
    (random_reacher_layouts, {"p_free": 0.95, "min_distance": 1500}),
])
def test_impossible_parameters_end_quickly(make, kwargs):
    t0 = time.perf_counter()
    with pytest.raises(LayoutError, match="no acceptable layout after"):
        make(3, seed=0, **kwargs)
    assert time.perf_counter() - t0 < 10
