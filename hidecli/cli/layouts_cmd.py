"""Layout commands: `hide gen-mazes`, `hide gen-arm`, `hide gen-reacher` and `hide show`."""

from __future__ import annotations

import contextlib
import os
import secrets
import sys
import textwrap
from pathlib import Path
from typing import Annotated, Callable, Iterator, Optional

import typer
from rich.console import Console

from hidecli.cli.app import app
from hidecli.errors import HideError
from hidecli.layouts import generate
from hidecli.layouts.fileformat import write_layouts
from hidecli.layouts.resolve import layout_file, load_layouts

_stdout = Console(highlight=False)
_stderr = Console(stderr=True, highlight=False)

def _doc(text: str) -> str:
    """Help text with each paragraph on one line, so the terminal, not the source, decides the wrapping."""
    paras = textwrap.dedent(text).strip().split("\n\n")
    return "\n\n".join(" ".join(line.strip() for line in p.splitlines()) for p in paras)


# ---------------------------------------------------------------------- shared options
N = Annotated[int, typer.Option("--n", help="How many layouts to generate (500 is the evaluation set).",
                                show_default=False)]
P_FREE = Annotated[float, typer.Option("--p-free", help="Probability that a random block is free, in (0, 1].")]
MIN_DISTANCE = Annotated[int, typer.Option(
    "--min-distance", help="Shortest start-goal path, in blocks counting both end blocks. Start and goal "
                           "are never adjacent, whatever this says.")]
SEED = Annotated[Optional[int], typer.Option(
    "--seed", help="Seed of numpy.random.default_rng. The same seed and options give the same file, byte "
                   "for byte. Default: a fresh seed, printed and recorded in every layout's source.",
    show_default=False)]


def _out_option(stem: str):
    return Annotated[Optional[Path], typer.Option(
        "--out", help=f"Output JSON Lines file. Default: layouts/{stem}-N.jsonl (N = --n) in the current "
                      "folder. An existing file is replaced only once the new one is complete.",
        show_default=False)]


def _check_out(out: Path, n: int) -> None:
    """Fail before generating, not after, when the output cannot be written."""
    if out.is_dir():
        raise HideError(f"{out}: cannot write, it is a folder")
    if out.suffix != ".jsonl" and not (out.suffix == ".json" and n == 1):
        raise HideError(f"{out}: --out must end in .jsonl (a set of layouts; .json holds exactly one)")
    parent = out.parent
    if not parent.is_dir():
        raise HideError(f"{out}: cannot write, folder {parent} does not exist")
    if not os.access(parent, os.W_OK) or (out.exists() and not os.access(out, os.W_OK)):
        raise HideError(f"{out}: cannot write, permission denied")


@contextlib.contextmanager
def _progress_bar(n: int, label: str) -> Iterator[Callable[[int], None]]:
    """A rich progress bar on stderr (shown only on a terminal); yields the generator's callback."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    with Progress(TextColumn(label), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                  console=_stderr, transient=True, disable=not sys.stderr.isatty()) as bar:
        task = bar.add_task(label, total=n)
        yield lambda done: bar.update(task, completed=done)


def _run(make: Callable[..., list], stem: str, n: int, seed: Optional[int], out: Optional[Path],
         **params) -> None:
    out = out if out is not None else Path("layouts") / f"{stem}-{n}.jsonl"
    _check_out(out, n)
    drawn = seed is None
    seed = secrets.randbelow(2**31) if drawn else seed
    with _progress_bar(n, f"generating {stem} layouts") as progress:
        layouts = make(n=n, seed=seed, progress=progress, **params)
    write_layouts(out, layouts)
    note = f"; drawn at random, pass --seed {seed} to regenerate this file" if drawn else ""
    _stdout.print(f"wrote {len(layouts)} layouts to {out} (seed {seed}{note})", soft_wrap=True)


# ---------------------------------------------------------------------- generators
@app.command("gen-mazes", help=_doc(
    """Generate random navigation mazes (ant, ball) as in the paper's Random test set.

    Each maze is a fence of walls around a --size × --size interior whose blocks are free with
    probability --p-free, independently. Start and goal are drawn uniformly among the free blocks;
    a maze whose goal is unreachable, adjacent to the start, or closer than --min-distance blocks
    is thrown away and redrawn. Blocks are 4 × 4 × 4 world units, episodes 800 steps.

    Grow --size for the scaling study (the paper grows it by +100%, +150%, +225%, +300%).

    Example: [bold]hide gen-mazes --n 500 --seed 2026[/bold] writes layouts/random-500.jsonl.
    """))
def gen_mazes(
    n: N,
    size: Annotated[int, typer.Option("--size", help="Side of the random interior in blocks; the maze is "
                                                     "(size + 2) × (size + 2) with its fence of walls.")] = 4,
    p_free: P_FREE = 0.7,
    min_distance: MIN_DISTANCE = 5,
    seed: SEED = None,
    out: _out_option("random") = None,
) -> None:
    _run(generate.random_mazes, "random", n, seed, out, size=size, p_free=p_free, min_distance=min_distance)


@app.command("gen-arm", help=_doc(
    """Generate random 9 × 9 table mazes for the arm pushing an object.

    As in the authors' fetch set, the outer ring of the table is always free and each block of the
    7 × 7 interior is free with probability --p-free. Object start and goal are drawn uniformly among
    the free blocks, with the same distance and reachability rules as gen-mazes. Walls are
    0.05 × 0.05 × 0.03 m, episodes 800 steps.

    Example: [bold]hide gen-arm --n 500 --seed 2026[/bold] writes layouts/arm-random-500.jsonl.
    """))
def gen_arm(
    n: N,
    p_free: P_FREE = 0.7,
    min_distance: MIN_DISTANCE = 5,
    seed: SEED = None,
    out: _out_option("arm-random") = None,
) -> None:
    _run(generate.random_arm_layouts, "arm-random", n, seed, out, p_free=p_free, min_distance=min_distance)


@app.command("gen-reacher", help=_doc(
    """Generate random 12 × 12 × 12 joint-space layouts for the 3-joint reacher.

    Each cell (1/12 of every joint's range) is free with probability --p-free; there is no fence.
    Start and goal configurations are drawn uniformly among the free cells. Paths are 6-connected
    (one joint moves by one cell at a time) and do not wrap around at ±π; distance and
    reachability rules as gen-mazes. Episodes 200 steps.

    Example: [bold]hide gen-reacher --n 500 --seed 2026[/bold] writes layouts/reacher-random-500.jsonl.
    """))
def gen_reacher(
    n: N,
    p_free: P_FREE = 0.7,
    min_distance: MIN_DISTANCE = 5,
    seed: SEED = None,
    out: _out_option("reacher-random") = None,
) -> None:
    _run(generate.random_reacher_layouts, "reacher-random", n, seed, out, p_free=p_free,
         min_distance=min_distance)


# ---------------------------------------------------------------------- show
@app.command("show", help=_doc(
    """Print a layout as text art with its metadata, and optionally save a picture.

    The map is drawn as the planner sees it: row 0 at the top (largest world y), column 0 at the
    left. For a set, says how many layouts it holds.

    Examples: [bold]hide show complex-flipped[/bold], [bold]hide show random-500 --index 7 --png maze7.png[/bold]
    """))
def show(
    layout: Annotated[str, typer.Argument(
        help="A named layout (complex-flipped, simple-training, ...), a file shipped in layouts/ by its "
             "stem (random-500), or a path to a .json or .jsonl file.", show_default=False)],
    index: Annotated[int, typer.Option("--index", "-i", help="Which layout of a set (.jsonl) to show, "
                                                             "counting from 0.")] = 0,
    png: Annotated[Optional[Path], typer.Option(
        "--png", help="Also write a top-down picture (walls, free, start, goal) to this PNG file; a 3-D "
                      "layout gets one panel per slice.", show_default=False)] = None,
) -> None:
    from hidecli.layouts import show as art

    layouts = load_layouts(layout)
    path = layout_file(layout)
    where = "named layout" if path is None else str(path)
    if not 0 <= index < len(layouts):
        raise HideError(f"{where}: --index {index} is out of range, it holds {len(layouts)} layout(s) "
                        f"(0..{len(layouts) - 1})")
    chosen = layouts[index]
    if png is not None:
        art.write_png(chosen, png)
    _stdout.print(art.metadata(chosen, where, index, len(layouts)))
    _stdout.print()
    _stdout.print(art.text_art(chosen, width=_stdout.width))
    _stdout.print()
    _stdout.print(art.legend())
    if png is not None:
        _stdout.print(f"wrote {png}", soft_wrap=True)
