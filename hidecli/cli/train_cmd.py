"""`hide train`: train the control layer, the planning layer, or both; resume and export runs.

    hide train controller --agent ball --layout empty-maze --steps 100000 --seed 1 --out runs/ctrl-ball-1
    hide train planner --controller runs/ctrl-ball-1 --layout complex-training --steps 300000 --out runs/pl
    hide train hide --agent ant --layout simple-training --steps 2500000 --out runs/hide-ant-1
    hide train resume runs/hide-ant-1          (also: hide train --resume runs/hide-ant-1)
    hide train export runs/hide-ant-1          (best layers -> zoo/<agent>/<kind>/vN-seedS.safetensors)

The options of each mode are the fields of its configuration dataclass (`hidecli.training.config`).
"""

from __future__ import annotations

import inspect
import sys
from dataclasses import MISSING, fields
from pathlib import Path
from typing import Any, Callable, Optional

import typer
from rich.console import Console

from hidecli.cli.app import train_app
from hidecli.training.config import CONFIGS, field_docs

_out = Console(highlight=False)
_err = Console(stderr=True, highlight=False)

RUN_PANEL = "Run folder and output"


# ---------------------------------------------------------------------------------------------- progress
class _Progress:
    """A rich progress bar on a terminal; plain lines (every 25 episodes and at each evaluation) otherwise."""

    def __init__(self, total_steps: int, quiet: bool, label: str):
        self.quiet = quiet
        self.live = _err.is_terminal and not quiet
        self.total = total_steps
        self.label = label
        self.bar = None
        self.task = None

    def __enter__(self):
        if self.live:
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, \
                TimeRemainingColumn

            self.bar = Progress(TextColumn("[bold]{task.description}"), BarColumn(bar_width=None),
                                MofNCompleteColumn(), TextColumn("steps · {task.fields[info]}"),
                                TimeElapsedColumn(), TimeRemainingColumn(), console=_err, transient=False,
                                expand=False)
            self.bar.__enter__()
            self.task = self.bar.add_task(self.label, total=self.total, info="")
        return self

    def __exit__(self, *exc):
        if self.bar is not None:
            self.bar.__exit__(*exc)

    def __call__(self, p: dict[str, Any]) -> None:
        ev = f"{p['eval_success']:.0%}" if p["eval_success"] >= 0 else "–"
        if self.bar is not None:
            info = f"ep {p['episode']} · success {p['recent_success']:.0%} · eval {ev} · {p['steps_per_s']:.0f}/s"
            self.bar.update(self.task, completed=min(p["steps"], self.total), info=info)
        elif not self.quiet and (p["episode"] % 25 == 0 or p.get("evaluated")):
            info = (f"ep {p['episode']} · success {p['recent_success']:.0%} (last 100) · eval {ev} · "
                    f"{p['steps_per_s']:.0f} steps/s")
            _err.print(f"{self.label}: {p['steps']}/{self.total} steps · {info}", soft_wrap=True)


# ---------------------------------------------------------------------------------------------- options
def _config_params(cls) -> list[inspect.Parameter]:
    docs = field_docs(cls)
    params = []
    for f in fields(cls):
        default = f.default if f.default is not MISSING else f.default_factory()  # type: ignore[misc]
        name = "--" + f.name.replace("_", "-")
        is_bool = f.type in (bool, "bool")
        decls = [f"{name}/--no-{f.name.replace('_', '-')}"] if is_bool and default else [name]
        opt = typer.Option(default, *decls, help=docs.get(f.name, ""), rich_help_panel="Training configuration")
        ann = {"int": int, "float": float, "str": str, "bool": bool}.get(str(f.type), type(default))
        params.append(inspect.Parameter(f.name, inspect.Parameter.KEYWORD_ONLY, default=opt, annotation=ann))
    return params


def _run_params() -> list[inspect.Parameter]:
    def p(name, ann, opt):
        return inspect.Parameter(name, inspect.Parameter.KEYWORD_ONLY, default=opt, annotation=ann)

    return [
        p("out", Optional[Path], typer.Option(None, "--out", help="Run folder (default: runs/MODE-AGENT-LAYOUT-seedS).",
                                              show_default=False, rich_help_panel=RUN_PANEL)),
        p("overwrite", bool, typer.Option(False, "--overwrite", help="Replace a run already in --out.",
                                          rich_help_panel=RUN_PANEL)),
        p("export", bool, typer.Option(False, "--export", help="When done, copy the best layers into the zoo "
                                       "as new versions.", rich_help_panel=RUN_PANEL)),
        p("zoo_dir", Optional[Path], typer.Option(None, "--zoo-dir", help="Zoo folder for --export (default: the "
                                                  "shipped zoo/).", show_default=False, rich_help_panel=RUN_PANEL)),
        p("quiet", bool, typer.Option(False, "--quiet", "-q", help="No progress output.", rich_help_panel=RUN_PANEL)),
    ]


def _default_out(cfg) -> Path:
    layout = Path(str(cfg.layout)).stem
    return Path("runs") / f"{cfg.mode}-{cfg.agent}-{layout}-seed{cfg.seed}"


def _summary(res, run_dir: Path) -> None:
    c = res.counters
    state = "finished" if res.finished else f"stopped ({res.stop_reason}); continue with `hide train resume {run_dir}`"
    best = f"{c.best_eval:.1%} at episode {c.best_episode}" if c.best_eval >= 0 else "no evaluation yet"
    _out.print(f"{run_dir}: {state}\n  {c.episodes} episodes, {c.steps} steps, {c.wall_s:.0f} s; best evaluation {best}")


def _export(run_dir: Path, zoo_dir: Optional[Path]) -> None:
    from hidecli.training.export import export_run

    for p in export_run(run_dir, "best", zoo_dir):
        _out.print(f"exported {p}")


def _make_mode_command(mode: str, help_text: str) -> Callable:
    cls = CONFIGS[mode]
    names = [f.name for f in fields(cls)]

    def command(**kw: Any) -> None:
        from hidecli.training.api import train_run

        cfg = cls(**{k: kw[k] for k in names})
        cfg.validate()
        out = kw["out"] or _default_out(cfg)
        with _Progress(cfg.steps, kw["quiet"], f"{mode} {cfg.agent}") as prog:
            res = train_run(cfg, out, overwrite=kw["overwrite"], argv=["hide", *sys.argv[1:]], on_progress=prog)
        _summary(res, Path(out))
        if kw["export"] and res.finished:
            _export(Path(out), kw["zoo_dir"])

    command.__signature__ = inspect.Signature(_config_params(cls) + _run_params())  # type: ignore[attr-defined]
    command.__doc__ = help_text
    command.__name__ = f"train_{mode}"
    return command


train_app.command("controller", help=(
    "Train the control layer alone: random relative subgoals (±--subgoal-range world units) in an open arena "
    "(e.g. --layout empty-maze). Evaluation: the share of greedy attempts that reach their subgoal within H "
    "steps."))(_make_mode_command("controller", "Train the control layer alone."))
train_app.command("planner", help=(
    "Train the planning layer over a given controller (--controller: a zoo reference, an artifact file or a "
    "training run), frozen, or fine-tuned with --finetune. Evaluation: greedy episodes on --layout."))(
    _make_mode_command("planner", "Train the planning layer over a given controller."))
train_app.command("hide", help=(
    "Train both layers end to end (HiDe, Algorithm 1 with k = 2, H = 40, subgoal testing λ = 0.3, hindsight "
    "actions, HER). Evaluation: greedy episodes on --layout."))(
    _make_mode_command("hide", "Train both layers end to end."))


def _resume(run_dir: Path, steps: Optional[int], export: bool, zoo_dir: Optional[Path], quiet: bool) -> None:
    from hidecli.training.api import resume
    from hidecli.training.runs import Run

    _, cfg = Run.open(run_dir).read_config()
    total = steps if steps is not None else cfg.steps
    with _Progress(total, quiet, f"resume {run_dir.name}") as prog:
        res = resume(run_dir, steps=steps, on_progress=prog)
    _summary(res, run_dir)
    if export and res.finished:
        _export(run_dir, zoo_dir)


@train_app.command("resume", help=(
    "Continue a run from its latest checkpoint: networks, optimisers, counters, random states, and the replay "
    "buffers when the run saved them (--save-replay; otherwise they are refilled, and log.txt says which)."))
def train_resume(
    run: Path = typer.Argument(..., help="The run folder to continue."),
    steps: Optional[int] = typer.Option(None, "--steps", help="A new total step budget (default: the run's own).",
                                        show_default=False),
    export: bool = typer.Option(False, "--export", help="When done, copy the best layers into the zoo."),
    zoo_dir: Optional[Path] = typer.Option(None, "--zoo-dir", help="Zoo folder for --export.", show_default=False),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress output."),
) -> None:
    _resume(run, steps, export, zoo_dir, quiet)


@train_app.command("export", help=(
    "Copy a run's trained layers into the zoo as new artifact versions (with their training command, seed, "
    "steps, wall-clock and evaluation)."))
def train_export(
    run: Path = typer.Argument(..., help="The run folder."),
    which: str = typer.Option("best", "--which", help="best (by the continuous evaluation) or final."),
    zoo_dir: Optional[Path] = typer.Option(None, "--zoo-dir", help="Zoo folder (default: the shipped zoo/).",
                                           show_default=False),
    version: Optional[int] = typer.Option(None, "--zoo-version", help="Version to write (default: the next free one).",
                                          show_default=False),
) -> None:
    from hidecli.errors import HideError
    from hidecli.training.export import export_run

    if which not in ("best", "final"):
        raise HideError(f"--which {which}: best or final")
    for p in export_run(run, which, zoo_dir, version):
        _out.print(f"exported {p}")


@train_app.callback(invoke_without_command=True)
def _train_group(
    ctx: typer.Context,
    resume_run: Optional[Path] = typer.Option(None, "--resume", help="Continue this run folder (same as "
                                              "`hide train resume RUN`).", show_default=False),
) -> None:
    """Train the control layer, the planning layer, or both (HiDe). Each run is a folder with its
    configuration, progress.csv, checkpoints and the best layers by the continuous evaluation."""
    if ctx.invoked_subcommand is not None:
        if resume_run is not None:
            from hidecli.errors import HideError

            raise HideError("--resume takes no subcommand: `hide train --resume RUN`")
        return
    if resume_run is None:
        _out.print(ctx.get_help())
        raise typer.Exit()
    _resume(resume_run, None, False, None, False)

