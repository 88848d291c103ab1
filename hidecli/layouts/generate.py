"""Random layouts (SPEC §2): navigation mazes, 9 x 9 arm tables and 12 x 12 x 12 reacher joint grids.

Every generator follows one procedure, repeated until a layout is accepted:

1. every *random* block is free with probability ``p_free``, independently of the others (which blocks
   are random depends on the family, see below);
2. start and goal are an ordered pair of distinct free blocks drawn uniformly;
3. the layout is accepted when the goal is reachable and the shortest path, counted in blocks
   **including both end blocks** (as in the authors' shipped set), is at least ``min_distance``. Start
   and goal are never adjacent (a path of 2 blocks), even when ``min_distance`` is below 3. A rejected
   draw is thrown away whole (grid and pair) and redrawn.

Because of step 3 the accepted layouts are *conditioned* on a long enough path: their observed free
fraction is somewhat above ``p_free``.

Families:

* ``maze`` (``random_mazes``): a ``size x size`` random interior inside a fence of walls, so the grid is
  ``(size + 2) x (size + 2)`` (6 x 6 by default, the paper's random mazes). 4-connected.
* ``arm`` (``random_arm_layouts``): a 9 x 9 table. Following the authors' fetch set
  (``RandomMazesNoFence_08.pkl``) the outer ring is always **free** (the object may travel around the
  maze; the table edge, not a wall, bounds it) and the 7 x 7 interior is random. Start (the object) and
  goal may lie anywhere free, the ring included. 4-connected.
* ``reacher`` (``random_reacher_layouts``): a 12 x 12 x 12 grid over the three joint angles, every cell
  random, no fence (a joint limit is the edge of the grid). Connectivity is **6-connected** (one joint
  moves one cell at a time), the same as ``Layout.shortest_path`` and ``bfs_distances``; the grid does
  not wrap around at +-pi. The default ``p_free`` is SPEC §2's 0.7 for all random layouts; in 3-D with
  6-connectivity this is far above the percolation threshold (~0.31), so the free space is one large
  connected region with scattered obstacles.

The random stream is ``numpy.random.default_rng(seed)``, consumed in a fixed order, so the same seed and
parameters give the same layouts, and a set of ``n`` layouts is the first ``n`` of a longer set. If
``MAX_TRIES`` draws in a row fail for one layout, the parameters are deemed impossible and a
``LayoutError`` says so.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from hidecli.errors import LayoutError
from hidecli.layouts.model import Layout
from hidecli.layouts.named import ARM_BLOCK, MAZE_BLOCK, REACHER_BLOCK, REACHER_CELLS

MAX_TRIES = 2000
"""Draws allowed for one layout before the parameters are deemed impossible."""

ARM_CELLS = 9

Progress = Callable[[int], None]


@dataclass(frozen=True)
class _Recipe:
    """What differs between the families: the grid, which blocks are random, and the task constants."""

    generator: str  # recorded as source.generator
    family: str
    name_prefix: str
    random: np.ndarray  # bool mask of the blocks drawn i.i.d.; the others are fixed
    fixed_free: bool  # the value of the non-random blocks (False: a fence of walls)
    block_size: tuple[float, float, float]
    max_steps: int


def random_mazes(n: int, size: int = 4, p_free: float = 0.7, min_distance: int = 5, seed: int = 0,
                 progress: Progress | None = None) -> list[Layout]:
    """``n`` navigation mazes: a ``size x size`` random interior inside a fence of walls."""
    _check_positive_int("--size", size)
    mask = np.zeros((size + 2, size + 2), dtype=bool)
    mask[1:-1, 1:-1] = True
    recipe = _Recipe("hide gen-mazes", "maze", "random", mask, False, MAZE_BLOCK, 800)
    return _generate(recipe, n, p_free, min_distance, seed, {"size": size}, progress)


def random_arm_layouts(n: int, p_free: float = 0.7, min_distance: int = 5, seed: int = 0,
                       progress: Progress | None = None) -> list[Layout]:
    """``n`` 9 x 9 arm table layouts: a free outer ring around a random 7 x 7 interior."""
    mask = np.zeros((ARM_CELLS, ARM_CELLS), dtype=bool)
    mask[1:-1, 1:-1] = True
    recipe = _Recipe("hide gen-arm", "arm", "arm-random", mask, True, ARM_BLOCK, 800)
    return _generate(recipe, n, p_free, min_distance, seed, {}, progress)


def random_reacher_layouts(n: int, p_free: float = 0.7, min_distance: int = 5, seed: int = 0,
                           progress: Progress | None = None) -> list[Layout]:
    """``n`` 12 x 12 x 12 reacher joint-space layouts, every cell random, 6-connected."""
    mask = np.ones((REACHER_CELLS,) * 3, dtype=bool)
    recipe = _Recipe("hide gen-reacher", "reacher", "reacher-random", mask, True, REACHER_BLOCK, 200)
    return _generate(recipe, n, p_free, min_distance, seed, {}, progress)


# ---------------------------------------------------------------------- the shared procedure
def _generate(recipe: _Recipe, n: int, p_free: float, min_distance: int, seed: int,
              params: dict[str, Any], progress: Progress | None) -> list[Layout]:
    _check_positive_int("--n", n)
    _check_positive_int("--min-distance", min_distance)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise LayoutError(f"--seed: must be a non-negative integer, not {seed!r}")
    if isinstance(p_free, bool) or not isinstance(p_free, (int, float)) or not 0 < p_free <= 1:
        raise LayoutError(f"--p-free: must be in (0, 1], not {p_free!r}")
    p_free = float(p_free)
    can_be_free = int(recipe.random.sum()) + (int((~recipe.random).sum()) if recipe.fixed_free else 0)
    if can_be_free < 2:
        raise LayoutError(f"{recipe.generator}: a grid with at most {can_be_free} free block cannot hold a "
                          "start and a goal; use a larger --size")
    if min_distance > can_be_free:
        raise LayoutError(f"--min-distance: {min_distance} blocks is impossible, the grid has at most "
                          f"{can_be_free} free blocks")
    need = max(min_distance, 3)  # never adjacent
    source = {"generator": recipe.generator, **params, "p_free": p_free, "min_distance": min_distance,
              "seed": seed}

    rng = np.random.default_rng(seed)
    base = np.full(recipe.random.shape, recipe.fixed_free, dtype=bool)
    n_random = int(recipe.random.sum())
    layouts = []
    for index in range(n):
        for _ in range(MAX_TRIES):
            free = base.copy()
            free[recipe.random] = rng.random(n_random) < p_free
            cand = np.flatnonzero(free)
            if cand.size < 2:
                continue
            a = int(rng.integers(cand.size))
            b = int(rng.integers(cand.size - 1))
            b += b >= a  # uniform among the other free blocks
            start = tuple(int(x) for x in np.unravel_index(cand[a], free.shape))
            goal = tuple(int(x) for x in np.unravel_index(cand[b], free.shape))
            d = path_blocks(free, start, goal)
            if d is not None and d >= need:
                break
        else:
            raise LayoutError(
                f"{recipe.generator}: no acceptable layout after {MAX_TRIES} draws for layout {index} "
                f"(--p-free {p_free}, --min-distance {min_distance}); these parameters are impossible or "
                "too unlikely: raise --p-free or lower --min-distance")
        layouts.append(Layout(f"{recipe.name_prefix}-{index:04d}", recipe.family, free, start, goal,
                              recipe.block_size, recipe.max_steps, {**source, "index": index}))
        if progress is not None:
            progress(index + 1)
    return layouts


def path_blocks(free: np.ndarray, start: tuple[int, ...], goal: tuple[int, ...]) -> int | None:
    """Shortest face-connected path from ``start`` to ``goal`` in blocks, both ends included; None when
    unreachable. Same answer as ``Layout.shortest_path``, but a wavefront that stops at the goal, which
    is what makes rejection sampling in 3-D fast."""
    if not (free[start] and free[goal]):
        return None
    if start == goal:
        return 1
    reached = np.zeros_like(free)
    reached[start] = True
    frontier = reached.copy()
    blocks = 1
    while True:
        grown = frontier.copy()
        for ax in range(free.ndim):
            lo = [slice(None)] * free.ndim
            hi = [slice(None)] * free.ndim
            lo[ax], hi[ax] = slice(None, -1), slice(1, None)
            grown[tuple(hi)] |= frontier[tuple(lo)]
            grown[tuple(lo)] |= frontier[tuple(hi)]
        frontier = grown & free & ~reached
        if not frontier.any():
            return None
        blocks += 1
        if frontier[goal]:
            return blocks
        reached |= frontier


def _check_positive_int(field: str, value: Any) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise LayoutError(f"{field}: must be a positive integer, not {value!r}")

