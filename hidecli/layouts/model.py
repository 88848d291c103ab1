"""The layout type: a 2-D or 3-D grid of wall/free blocks with a start and a goal (SPEC §2).

Conventions used everywhere in hide:

* `cells` is a list of strings, one per grid row, **top row first** (row 0 has the largest world y).
  A 3-D layout is a list of such slices (slice 0 first).
* `free` is a boolean numpy array in *index order*: `(rows, cols)` for 2-D and `(slices, rows, cols)`
  for 3-D. `start` and `goal` are index tuples in the same order.
* Map coordinates used by the planner are continuous coordinates in that same index order: cell
  `(i, j)` covers `[i, i+1) x [j, j+1)` and its centre is `(i + 0.5, j + 0.5)`.
"""

from __future__ import annotations

import json
import math
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hidecli.errors import LayoutError

FORMAT = "hide-layout/1"
FAMILIES = ("maze", "arm", "reacher")
WALL, FREE, START, GOAL = "#", ".", "S", "G"
_ALLOWED = set(WALL + FREE + START + GOAL)
REQUIRED_FIELDS = ("format", "name", "family", "cells", "block_size", "max_steps", "source")


@dataclass(frozen=True)
class Layout:
    """One task layout. Immutable; transformations return new layouts."""

    name: str
    family: str
    free: np.ndarray  # bool, index order (rows, cols) or (slices, rows, cols)
    start: tuple[int, ...]
    goal: tuple[int, ...]
    block_size: tuple[float, float, float]
    max_steps: int
    source: dict[str, Any] = field(default_factory=dict)

    # ------------------------------------------------------------------ basic facts
    @property
    def ndim(self) -> int:
        return self.free.ndim

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(self.free.shape)

    @property
    def cells(self) -> list[str] | list[list[str]]:
        """The `cells` field of the file format."""
        if self.ndim == 2:
            return _grid_rows(self.free, self.start, self.goal)
        return [
            _grid_rows(self.free[k], self.start[1:] if self.start[0] == k else None,
                       self.goal[1:] if self.goal[0] == k else None)
            for k in range(self.shape[0])
        ]

    def shortest_path(self, a: tuple[int, ...] | None = None, b: tuple[int, ...] | None = None) -> int | None:
        """Shortest path length from `a` to `b` (default start to goal), counted in blocks **including both
        end blocks** (SPEC §2); None when unreachable. 2-D: 4-connected; 3-D: 6-connected."""
        a = self.start if a is None else a
        b = self.goal if b is None else b
        dist = bfs_distances(self.free, a)
        d = dist[b]
        return None if d < 0 else int(d) + 1

    # ------------------------------------------------------------------ transformations
    def swapped(self, name: str | None = None) -> "Layout":
        """Start and goal exchanged (how *Backward* is made from *Training*)."""
        return Layout(name or self.name, self.family, self.free.copy(), self.goal, self.start,
                      self.block_size, self.max_steps, dict(self.source))

    def mirrored(self, axis: str, name: str | None = None) -> "Layout":
        """Mirrored in world `x` (columns reversed) or world `y` (rows reversed)."""
        if axis not in ("x", "y"):
            raise LayoutError(f"mirror axis must be 'x' or 'y', not {axis!r}")
        ax = self.ndim - 1 if axis == "x" else self.ndim - 2
        free = np.flip(self.free, axis=ax).copy()
        n = self.shape[ax]

        def flip(p: tuple[int, ...]) -> tuple[int, ...]:
            q = list(p)
            q[ax] = n - 1 - q[ax]
            return tuple(q)

        return Layout(name or self.name, self.family, free, flip(self.start), flip(self.goal),
                      self.block_size, self.max_steps, dict(self.source))

    def renamed(self, name: str, **source: Any) -> "Layout":
        src = dict(self.source)
        src.update(source)
        return Layout(name, self.family, self.free.copy(), self.start, self.goal, self.block_size,
                      self.max_steps, src)

    # ------------------------------------------------------------------ file format
    def to_dict(self) -> dict[str, Any]:
        return {
            "format": FORMAT,
            "name": self.name,
            "family": self.family,
            "cells": self.cells,
            "block_size": [float(x) for x in self.block_size],
            "max_steps": int(self.max_steps),
            "source": self.source,
        }

    def to_json(self, indent: int | None = None) -> str:
        return json.dumps(self.to_dict(), indent=indent, sort_keys=False)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Layout):
            return NotImplemented
        return self.to_dict() == other.to_dict()

    def __hash__(self) -> int:
        return hash(self.to_json())


def _grid_rows(free: np.ndarray, start, goal) -> list[str]:
    rows = [[FREE if f else WALL for f in row] for row in free]
    if start is not None:
        rows[start[0]][start[1]] = START
    if goal is not None:
        rows[goal[0]][goal[1]] = GOAL
    return ["".join(r) for r in rows]


def neighbours(shape: tuple[int, ...], p: tuple[int, ...]):
    """Face neighbours (4 in 2-D, 6 in 3-D) inside the grid."""
    for ax in range(len(shape)):
        for d in (-1, 1):
            q = list(p)
            q[ax] += d
            if 0 <= q[ax] < shape[ax]:
                yield tuple(q)


def bfs_distances(free: np.ndarray, source: tuple[int, ...]) -> np.ndarray:
    """Hop distances (0 at `source`) over free cells, face-connected; -1 where unreachable or a wall."""
    dist = np.full(free.shape, -1, dtype=np.int64)
    if not free[source]:
        return dist
    dist[source] = 0
    queue = deque([source])
    shape = free.shape
    while queue:
        p = queue.popleft()
        d = dist[p] + 1
        for q in neighbours(shape, p):
            if free[q] and dist[q] < 0:
                dist[q] = d
                queue.append(q)
    return dist


# ---------------------------------------------------------------------- parsing
def _positive_finite(x: float) -> bool:
    try:
        return math.isfinite(float(x)) and x > 0
    except OverflowError:  # an integer too large for a float
        return False


def layout_from_dict(obj: Any, where: str) -> Layout:
    """Validate and build a layout from a parsed JSON object. `where` names the file (and line) in errors."""
    if not isinstance(obj, dict):
        raise LayoutError(f"{where}: a layout must be a JSON object")
    for key in REQUIRED_FIELDS:
        if key not in obj:
            raise LayoutError(f"{where}: missing field '{key}'")
    if obj["format"] != FORMAT:
        raise LayoutError(f"{where}: field 'format': unknown format version {obj['format']!r} (expected {FORMAT!r})")
    name = obj["name"]
    if not isinstance(name, str) or not name:
        raise LayoutError(f"{where}: field 'name': must be a non-empty string")
    family = obj["family"]
    if family not in FAMILIES:
        raise LayoutError(f"{where}: field 'family': {family!r} is not one of {', '.join(FAMILIES)}")
    bs = obj["block_size"]
    if (not isinstance(bs, list) or len(bs) != 3 or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in bs)
            or not all(_positive_finite(x) for x in bs)):
        raise LayoutError(f"{where}: field 'block_size': must be three positive numbers")
    ms = obj["max_steps"]
    if not isinstance(ms, int) or isinstance(ms, bool) or ms <= 0:
        raise LayoutError(f"{where}: field 'max_steps': must be a positive integer")
    source = obj["source"]
    if not isinstance(source, dict):
        raise LayoutError(f"{where}: field 'source': must be an object")

    cells = obj["cells"]
    if not isinstance(cells, list) or not cells:
        raise LayoutError(f"{where}: field 'cells': must be a non-empty list")
    three_d = isinstance(cells[0], list)
    slices = cells if three_d else [cells]
    free_slices, starts, goals = [], [], []
    width = height = None
    for k, sl in enumerate(slices):
        label = f"cells[{k}]" if three_d else "cells"
        if not isinstance(sl, list) or not sl or not all(isinstance(r, str) for r in sl):
            raise LayoutError(f"{where}: field '{label}': must be a non-empty list of strings")
        if height is None:
            height = len(sl)
        elif len(sl) != height:
            raise LayoutError(f"{where}: field '{label}': has {len(sl)} rows, slice 0 has {height}")
        fr = np.zeros((len(sl), len(sl[0])), dtype=bool)
        for i, row in enumerate(sl):
            if width is None:
                width = len(row)
            if len(row) == 0:
                raise LayoutError(f"{where}: field '{label}': row {i} is empty")
            if len(row) != width:
                raise LayoutError(f"{where}: field '{label}': ragged rows (row {i} has {len(row)} cells, expected {width})")
            for j, ch in enumerate(row):
                if ch not in _ALLOWED:
                    raise LayoutError(f"{where}: field '{label}': unknown character {ch!r} at row {i}, column {j}")
                fr[i, j] = ch != WALL
                if ch == START:
                    starts.append((k, i, j) if three_d else (i, j))
                elif ch == GOAL:
                    goals.append((k, i, j) if three_d else (i, j))
        free_slices.append(fr)
    if len(starts) != 1:
        raise LayoutError(f"{where}: field 'cells': {'missing' if not starts else 'duplicated'} start 'S' ({len(starts)} found)")
    if len(goals) != 1:
        raise LayoutError(f"{where}: field 'cells': {'missing' if not goals else 'duplicated'} goal 'G' ({len(goals)} found)")
    free = np.stack(free_slices) if three_d else free_slices[0]
    layout = Layout(name, family, free, starts[0], goals[0], tuple(float(x) for x in bs), ms, source)
    if family in ("maze", "arm") and layout.ndim != 2:
        raise LayoutError(f"{where}: field 'cells': family {family!r} needs a 2-D grid, got 3-D")
    if family == "reacher" and layout.ndim != 3:
        raise LayoutError(f"{where}: field 'cells': family 'reacher' needs a 3-D grid (a list of slices)")
    if layout.shortest_path() is None:
        raise LayoutError(f"{where}: field 'cells': goal is unreachable from the start")
    return layout


def parse_layout_text(text: str, where: str) -> Layout:
    try:
        obj = json.loads(text)
    except json.JSONDecodeError as e:
        raise LayoutError(f"{where}: bad JSON: {e.msg} (line {e.lineno}, column {e.colno})") from None
    return layout_from_dict(obj, where)
