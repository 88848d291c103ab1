"""Named layouts (SPEC §2; shapes from the authors' maze definitions, reference facts §1.2).

Text row 0 is the top of the map (largest world y). Backward layouts swap start and goal; Flipped
layouts mirror the training maze (the simple maze in x; the complex maze in y, then swap, exactly as the
authors' `WallTestFlipped`).
"""

from __future__ import annotations

import math
from typing import Callable

from hidecli.errors import LayoutError
from hidecli.layouts.model import Layout, layout_from_dict, FORMAT

MAZE_BLOCK = (4.0, 4.0, 4.0)
ARM_BLOCK = (0.05, 0.05, 0.03)
REACHER_CELLS = 12
REACHER_BLOCK = (2 * math.pi / REACHER_CELLS,) * 3  # one cell = 1/12 of a joint's range of 2*pi

SIMPLE = ["#####",
          "#G..#",
          "###.#",
          "#S..#",
          "#####"]

COMPLEX = ["######",
           "#S#G.#",
           "#.##.#",
           "#..#.#",
           "#....#",
           "######"]

ARM = [".........",
       ".S.......",
       ".........",
       "#####....",
       ".........",
       ".........",
       "....#####",
       ".......G.",
       "........."]


def _maze(name: str, cells: list[str], max_steps: int) -> Layout:
    return layout_from_dict({"format": FORMAT, "name": name, "family": "maze", "cells": cells,
                             "block_size": list(MAZE_BLOCK), "max_steps": max_steps,
                             "source": {"generator": "named"}}, f"named layout {name}")


def _empty(n: int, name: str) -> Layout:
    rows = ["#" * n] + ["#" + "." * (n - 2) + "#" for _ in range(n - 2)] + ["#" * n]
    rows[1] = "#S" + rows[1][2:]
    rows[n - 2] = rows[n - 2][:-2] + "G#"
    return _maze(name, rows, 500)


def simple_training() -> Layout:
    return _maze("simple-training", SIMPLE, 500)


def complex_training() -> Layout:
    return _maze("complex-training", COMPLEX, 800)


def arm_maze() -> Layout:
    return layout_from_dict({"format": FORMAT, "name": "arm-maze", "family": "arm", "cells": ARM,
                             "block_size": list(ARM_BLOCK), "max_steps": 800,
                             "source": {"generator": "named"}}, "named layout arm-maze")


def empty_arm() -> Layout:
    rows = ["." * 9 for _ in range(9)]
    rows[2] = "..S......"
    rows[6] = "......G.."
    return layout_from_dict({"format": FORMAT, "name": "empty-arm", "family": "arm", "cells": rows,
                             "block_size": list(ARM_BLOCK), "max_steps": 800,
                             "source": {"generator": "named"}}, "named layout empty-arm")


def reacher_default() -> Layout:
    n = REACHER_CELLS
    slices = [["." * n for _ in range(n)] for _ in range(n)]
    # start and goal configurations: joint cells (slice=joint 1, row=joint 2, col=joint 3)
    s, g = (6, 6, 2), (6, 6, 9)
    slices[s[0]][s[1]] = slices[s[0]][s[1]][:s[2]] + "S" + slices[s[0]][s[1]][s[2] + 1:]
    slices[g[0]][g[1]] = slices[g[0]][g[1]][:g[2]] + "G" + slices[g[0]][g[1]][g[2] + 1:]
    return layout_from_dict({"format": FORMAT, "name": "reacher-default", "family": "reacher",
                             "cells": slices, "block_size": list(REACHER_BLOCK), "max_steps": 200,
                             "source": {"generator": "named"}}, "named layout reacher-default")


NAMED: dict[str, Callable[[], Layout]] = {
    "simple-training": simple_training,
    "simple-backward": lambda: simple_training().swapped("simple-backward"),
    "simple-flipped": lambda: simple_training().mirrored("x", "simple-flipped"),
    "complex-training": complex_training,
    "complex-backward": lambda: complex_training().swapped("complex-backward"),
    "complex-flipped": lambda: complex_training().mirrored("y").swapped("complex-flipped"),
    "empty-maze": lambda: _empty(6, "empty-maze"),
    "empty-maze-large": lambda: _empty(10, "empty-maze-large"),
    "arm-maze": arm_maze,
    "empty-arm": empty_arm,
    "reacher-default": reacher_default,
}


def named_layout(name: str) -> Layout:
    try:
        return NAMED[name]()
    except KeyError:
        raise LayoutError(f"{name}: not a named layout (named: {', '.join(sorted(NAMED))})") from None
