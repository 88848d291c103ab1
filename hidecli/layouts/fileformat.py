"""Reading and writing `hide-layout/1` files: one layout as JSON, a set as JSON Lines (SPEC §2)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Iterable

from hidecli.errors import LayoutError
from hidecli.fileio import atomic_write_text
from hidecli.layouts.model import Layout, parse_layout_text


def read_layouts(path: str | os.PathLike) -> list[Layout]:
    """Read a `.json` (one layout) or `.jsonl` (a set, one layout a line) file."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise LayoutError(f"{path}: no such layout file") from None
    except (OSError, UnicodeDecodeError) as e:
        raise LayoutError(f"{path}: cannot read: {e}") from None
    if path.suffix == ".jsonl":
        layouts = []
        for lineno, line in enumerate(text.split("\n"), start=1):
            if line.strip():
                layouts.append(parse_layout_text(line, f"{path}:{lineno}"))
        if not layouts:
            raise LayoutError(f"{path}: empty layout set")
        return layouts
    return [parse_layout_text(text, str(path))]


def layouts_to_text(layouts: Iterable[Layout], jsonl: bool) -> str:
    layouts = list(layouts)
    if jsonl:
        return "".join(l.to_json() + "\n" for l in layouts)
    if len(layouts) != 1:
        raise LayoutError("a .json file holds exactly one layout; use .jsonl for a set")
    return layouts[0].to_json(indent=1) + "\n"


def write_layouts(path: str | os.PathLike, layouts: Iterable[Layout]) -> None:
    """Write atomically: an existing file is replaced only once the new one is complete."""
    path = Path(path)
    text = layouts_to_text(layouts, jsonl=path.suffix == ".jsonl")
    if path.is_dir():
        raise LayoutError(f"{path}: cannot write, it is a folder")
    try:
        atomic_write_text(path, text)
    except OSError as e:
        raise LayoutError(f"{path}: cannot write: {e.strerror or e}") from None
