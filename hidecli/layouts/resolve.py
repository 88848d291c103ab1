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
        if not ref:
            raise LayoutError("an empty list of layouts")
        return list(ref)
    from hidecli.layouts.named import named_layout  # local import: named builds on the model

    path = layout_file(ref)
    return [named_layout(str(ref))] if path is None else read_layouts(path)


def layout_file(ref: "str | os.PathLike") -> Path | None:
    """Where `ref` is read from: None for a named layout (which takes precedence), else the file.

    A bare stem (`random-500`) is a file shipped in `layouts/`; a bare file name with its suffix
    (`random-500.jsonl`) is looked up in the current folder, then in `layouts/`; anything else is a path.
    """
    from hidecli.layouts.named import NAMED

    s = str(ref)
    if s in NAMED:
        return None
    p = Path(s)
    bare = p.name == s and s not in ("", ".", "..")
    if bare and p.suffix not in (".json", ".jsonl"):
        for suffix in (".json", ".jsonl"):
            shipped = LAYOUTS_DIR / f"{s}{suffix}"
            if shipped.is_file():
                return shipped
    if p.exists():
        return p
    if bare and (LAYOUTS_DIR / s).is_file():
        return LAYOUTS_DIR / s
    raise LayoutError(f"{s}: not a named layout, a shipped layout file or an existing path "
                      f"(named: {', '.join(sorted(NAMED))})")


def load_layout(ref: "str | os.PathLike | Layout") -> Layout:
    layouts = load_layouts(ref)
    if len(layouts) != 1:
        raise LayoutError(f"{ref}: holds {len(layouts)} layouts, expected one")
    return layouts[0]
