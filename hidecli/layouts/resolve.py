"""Turn what a user types (`complex-flipped`, `random-500`, `path/to/file.jsonl`) into layouts."""

from __future__ import annotations

import os
from pathlib import Path

from hidecli.errors import LayoutError
from hidecli.layouts.fileformat import read_layouts
from hidecli.layouts.model import Layout
from hidecli.paths import LAYOUTS_DIR


def load_layouts(ref: "str | os.PathLike | Layout | list[Layout]") -> list[Layout]:
    """A named layout, a shipped layout file by stem, or a path; always a non-empty list."""
    if isinstance(ref, Layout):
        return [ref]
    if isinstance(ref, list):
        return list(ref)
    from hidecli.layouts.named import NAMED, named_layout  # local import: named builds on the model

    s = str(ref)
    if s in NAMED:
        return [named_layout(s)]
    for suffix in (".json", ".jsonl"):
        shipped = LAYOUTS_DIR / f"{s}{suffix}"
        if "/" not in s and shipped.exists():
            return read_layouts(shipped)
    p = Path(s)
    if p.exists():
        return read_layouts(p)
    raise LayoutError(f"{s}: not a named layout, a shipped layout file or an existing path "
                      f"(named: {', '.join(sorted(NAMED))})")


def load_layout(ref: "str | os.PathLike | Layout") -> Layout:
    layouts = load_layouts(ref)
    if len(layouts) != 1:
        raise LayoutError(f"{ref}: holds {len(layouts)} layouts, expected one")
    return layouts[0]
