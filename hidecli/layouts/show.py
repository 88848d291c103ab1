"""Pictures of a layout: text art for the terminal (rich) and a top-down PNG (Pillow).

Both draw the map as the planner sees it: row 0 at the top (largest world y), column 0 at the left
(smallest world x). A 3-D (reacher) layout is drawn as one panel per slice (slice = first joint,
row = second joint, column = third joint), laid out in a grid.
"""

from __future__ import annotations

import io
import json
import math
import os
from pathlib import Path

from rich.table import Table
from rich.text import Text

from hidecli.errors import HideError
from hidecli.fileio import atomic_write_bytes
from hidecli.layouts.model import Layout

# text art: two characters per block keep blocks roughly square in a terminal
_TEXT = {"wall": ("██", "grey50"), "free": ("· ", "grey37"), "start": ("S ", "bold green"),
         "goal": ("G ", "bold red")}
# PNG colours (RGB)
_RGB = {"wall": (45, 45, 48), "free": (246, 246, 242), "start": (40, 160, 70), "goal": (210, 45, 40),
        "grid": (205, 205, 205), "text": (20, 20, 20), "paper": (255, 255, 255)}

_UNITS = {"maze": "world units", "arm": "m", "reacher": "rad"}
_AXES = {2: "rows × columns", 3: "slices × rows × columns"}


def _kind(layout: Layout, p: tuple[int, ...]) -> str:
    if p == layout.start:
        return "start"
    if p == layout.goal:
        return "goal"
    return "free" if layout.free[p] else "wall"


def _slice_text(layout: Layout, k: int | None) -> list[Text]:
    """One text line per row of a 2-D layout (k None) or of slice k of a 3-D one."""
    rows, cols = layout.shape[-2:]
    lines = []
    for i in range(rows):
        line = Text()
        for j in range(cols):
            chars, style = _TEXT[_kind(layout, (i, j) if k is None else (k, i, j))]
            line.append(chars, style=style)
        lines.append(line)
    return lines


def text_art(layout: Layout, width: int = 80) -> Text:
    """The layout as styled text. 3-D slices sit side by side, as many as fit in `width` columns."""
    if layout.ndim == 2:
        return Text("\n").join(_slice_text(layout, None))
    n, rows, cols = layout.shape
    panel_w, gap = 2 * cols, 3
    per_band = max(1, (width + gap) // (panel_w + gap))
    out: list[Text] = []
    for first in range(0, n, per_band):
        ks = range(first, min(n, first + per_band))
        panels = {k: _slice_text(layout, k) for k in ks}
        out.append(Text((" " * gap).join(f"slice {k}".ljust(panel_w) for k in ks), style="bold"))
        for i in range(rows):
            line = Text()
            for m, k in enumerate(ks):
                if m:
                    line.append(" " * gap)
                line.append_text(panels[k][i])
            out.append(line)
        out.append(Text(""))
    return Text("\n").join(out[:-1])


def _fmt_num(x: float) -> str:
    return f"{x:g}" if x == round(x, 4) else f"{x:.4f}"


def _fmt_cell(p: tuple[int, ...]) -> str:
    names = ("slice", "row", "column")[-len(p):]
    return ", ".join(f"{n} {v}" for n, v in zip(names, p))


def metadata(layout: Layout, where: str | None = None, index: int = 0, count: int = 1) -> Table:
    """A two-column table: what the layout is and where it came from."""
    t = Table.grid(padding=(0, 2))
    t.add_column(style="bold")
    t.add_column()
    d = layout.shortest_path()
    shape = " × ".join(str(s) for s in layout.shape)
    rows = [
        ("name", layout.name),
        ("family", layout.family),
        ("shape", f"{shape} ({_AXES[layout.ndim]}, row 0 at the top)"),
        ("block size", " × ".join(_fmt_num(b) for b in layout.block_size) + f" ({_UNITS.get(layout.family, '')})"),
        ("max steps", str(layout.max_steps)),
        ("start", _fmt_cell(layout.start)),
        ("goal", _fmt_cell(layout.goal)),
        ("shortest path", "unreachable" if d is None else f"{d} blocks (start and goal included)"),
        ("free blocks", f"{int(layout.free.sum())} of {layout.free.size}"),
        ("source", json.dumps(layout.source)),
    ]
    if where is not None:
        if count > 1:
            where = f"{where}: layout {index} of {count} (choose with --index 0..{count - 1})"
        rows.append(("from", where))
    for k, v in rows:
        t.add_row(k, Text(v))
    return t


def legend() -> Text:
    t = Text()
    for i, key in enumerate(("wall", "free", "start", "goal")):
        chars, style = _TEXT[key]
        if i:
            t.append("   ")
        t.append(chars, style=style)
        t.append(f" {key}")
    return t


# ---------------------------------------------------------------------- PNG
def render_png(layout: Layout):
    """A Pillow image: top-down blocks (wall, free, start, goal); 3-D: one labelled panel per slice."""
    from PIL import Image, ImageDraw, ImageFont

    font = ImageFont.load_default()
    rows, cols = layout.shape[-2:]
    n = 1 if layout.ndim == 2 else layout.shape[0]
    cell = max(8, min(48, (480 if n == 1 else 192) // max(rows, cols)))
    grid_cols = 1 if n == 1 else math.ceil(math.sqrt(n))
    grid_rows = math.ceil(n / grid_cols)
    margin, label_h, title_h = 10, (0 if n == 1 else 16), 18
    panel_w, panel_h = cols * cell, rows * cell + label_h
    width = margin + grid_cols * (panel_w + margin)
    height = title_h + margin + grid_rows * (panel_h + margin)
    img = Image.new("RGB", (width, height), _RGB["paper"])
    draw = ImageDraw.Draw(img)
    draw.text((margin, 4), layout.name, fill=_RGB["text"], font=font)
    for k in range(n):
        x0 = margin + (k % grid_cols) * (panel_w + margin)
        y0 = title_h + margin + (k // grid_cols) * (panel_h + margin)
        if n > 1:
            draw.text((x0, y0), f"slice {k}", fill=_RGB["text"], font=font)
        y0 += label_h
        for i in range(rows):
            for j in range(cols):
                kind = _kind(layout, (i, j) if n == 1 else (k, i, j))
                box = (x0 + j * cell, y0 + i * cell, x0 + (j + 1) * cell - 1, y0 + (i + 1) * cell - 1)
                draw.rectangle(box, fill=_RGB[kind], outline=_RGB["grid"])
                if kind in ("start", "goal") and cell >= 12:
                    draw.text((box[0] + cell // 2, box[1] + cell // 2), kind[0].upper(),
                              fill=_RGB["paper"], font=font, anchor="mm")
    return img


def write_png(layout: Layout, path: str | os.PathLike) -> None:
    """Write the picture atomically (an existing file is replaced only by a complete one)."""
    path = Path(path)
    if path.is_dir():
        raise HideError(f"{path}: cannot write the picture, it is a folder")
    buf = io.BytesIO()
    render_png(layout).save(buf, format="PNG")
    try:
        atomic_write_bytes(path, buf.getvalue())
    except OSError as e:
        raise HideError(f"{path}: cannot write the picture: {e.strerror or e}") from None
