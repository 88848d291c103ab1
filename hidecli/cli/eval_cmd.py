"""`hide eval`: the evaluation protocol of SPEC §8 on a composed agent, zoo layers or training runs.

    hide eval ball                                      the zoo's ball planner + ball controller
    hide eval composed/ant-planner-v1-seed0+ball-controller-v1-seed0.json --layouts complex-training
    hide eval ball --seeds all --json eval.json --csv eval.csv
    hide eval runs/hide-ball-seed{seed} --seeds 1,2,3 --episodes 100 --video videos/

Thin: parses, calls `hidecli.evaluation.protocol.resolve_agent` / `evaluate` / `write_videos` and
`hidecli.evaluation.results`, prints.
"""

from __future__ import annotations

import os
import textwrap
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.console import Console

from hidecli.cli.app import app
from hidecli.errors import HideError

_stdout = Console(highlight=False)
_stderr = Console(stderr=True, highlight=False)


def _doc(text: str) -> str:
    paras = textwrap.dedent(text).strip().split("\n\n")
    return "\n\n".join(" ".join(line.strip() for line in p.splitlines()) for p in paras)


def _check_writable(path: Optional[Path], option: str) -> None:
    """Fail before a long evaluation, not after, when an output file cannot be written."""
    if path is None:
        return
    if path.is_dir():
        raise HideError(f"{path}: {option} needs a file name, this is a folder")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise HideError(f"{path}: cannot write {option}, folder {parent} does not exist")
    if not os.access(parent, os.W_OK) or (path.exists() and not os.access(path, os.W_OK)):
        raise HideError(f"{path}: cannot write {option}, permission denied")


def _cpus() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def parallel_plan(envs: int, threads: Optional[int], processes: Optional[int], total_episodes: int) -> tuple[int, int, int]:
    """(envs, threads, processes) from the options; `None` = automatic: as many worker processes as CPUs
    (at most one per 4 environments), and 2 stepping threads when a single process runs."""
    if envs < 1:
        raise HideError(f"--envs must be >= 1, not {envs}")
    cpus = _cpus()
    if processes is None:
        processes = max(1, min(cpus, envs // 4)) if total_episodes >= 2 * envs else 1
    if processes < 1:
        raise HideError(f"--processes must be >= 1, not {processes}")
    if threads is None:
        threads = 2 if processes == 1 and cpus > 1 else 1
    if threads < 1:
        raise HideError(f"--threads must be >= 1, not {threads}")
    return envs, threads, processes


class _Bar:
    """A rich progress bar counting episodes on a terminal; one line per layout x seed otherwise."""

    def __init__(self, total: int, quiet: bool):
        self.total = total
        self.quiet = quiet
        self.live = _stderr.is_terminal and not quiet
        self.bar = None
        self.task = None
        self.phase = ""
        self.done = 0
        self.ok = 0

    def __enter__(self):
        if self.live:
            from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn,
                                       TimeRemainingColumn)

            self.bar = Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
                                TextColumn("episodes"), TextColumn("{task.fields[info]}"), TimeElapsedColumn(),
                                TextColumn("eta"), TimeRemainingColumn(), console=_stderr, transient=True)
            self.bar.__enter__()
            self.task = self.bar.add_task("evaluating", total=self.total, info="")
        return self

    def __exit__(self, *exc):
        self._line()
        if self.bar is not None:
            self.bar.__exit__(*exc)

    def _line(self) -> None:
        if self.phase and not self.live and not self.quiet:
            _stderr.print(f"{self.phase}: {self.ok}/{self.done} successes", markup=False, soft_wrap=True)

    def phase_start(self, layout: str, seed: int, mazes: int) -> None:
        self._line()
        from hidecli.evaluation.results import _display

        self.phase = f"{_display(layout)} · seed {seed}"
        self.done = self.ok = 0
        if self.bar is not None:
            self.bar.update(self.task, description=self.phase)

    def __call__(self, rec) -> None:
        self.done += 1
        self.ok += int(rec.success)
        if self.bar is not None:
            self.bar.update(self.task, advance=1, info=f"{self.ok}/{self.done} successes")


@app.command("eval", help=_doc(
    """Evaluate an agent with the paper's protocol (SPEC §8): --episodes test episodes per layout and
    training seed, the success rate per layout, mean ± standard deviation across seeds.

    AGENT is a composed agent (the .json manifest `hide compose` writes); a zoo name (`ball`: the zoo's
    default ball planner with the default ball controller; `ball@v2`; `ant/planner@v1`, paired with the
    default controller of its agent); PLANNER+CONTROLLER (`ant/planner@v1+ball`); a planner .safetensors
    file or hf://OWNER/REPO\\[@REV]\\[/FILE]; a training run folder (its best layers), or a folder of run
    folders (one per seed). `{seed}` in AGENT is replaced by each of --seeds.

    Named layouts (complex-training, complex-flipped, ...) fix the start and the goal, the initial joint
    positions and velocities are random. A layout set (random-500) gives one maze per episode, in order;
    with fewer mazes than episodes it cycles (a note says so). Episode i is reset with a seed derived from
    (--episode-seed, i), so every seed's layers meet the same episodes, and the numbers do not depend on
    --envs, --threads or --processes (the controller computes every environment's action exactly as it
    would alone).

    Examples: [bold]hide eval ball[/bold], [bold]hide eval ball --seeds all --json ball.json --csv ball.csv[/bold],
    [bold]hide eval runs/hide-ball-seed{seed} --seeds 1,2,3 --layouts complex-training --episodes 100[/bold]
    """))
def eval_cmd(
    agent: Annotated[str, typer.Argument(
        help="Composed-agent manifest, zoo name, PLANNER+CONTROLLER, planner file, hub reference, run folder "
             "or folder of runs.", show_default=False)],
    layouts: Annotated[Optional[str], typer.Option(
        "--layouts", "-l", help="Comma-separated layouts or layout sets. Default: complex-training, "
                                "complex-backward, complex-flipped, random-500 for the ant and the ball "
                                "(arm: arm-maze, arm-random-500; reacher: reacher-default, reacher-random-500).",
        show_default=False)] = None,
    episodes: Annotated[int, typer.Option("--episodes", "-n", help="Test episodes per layout and seed.")] = 500,
    seeds: Annotated[Optional[str], typer.Option(
        "--seeds", help="Training seeds to evaluate: 0,1,2 or 0-4 or all (zoo names: those seeds of the "
                        "version; run folders: replaces {seed} in AGENT, or picks runs of a folder of runs). "
                        "Default: the zoo's default layer, or every run of a folder of runs.",
        show_default=False)] = None,
    episode_seed: Annotated[int, typer.Option(
        "--episode-seed", help="Evaluation seed: episode i is reset with a seed derived from (this, i).")] = 0,
    json_out: Annotated[Optional[Path], typer.Option(
        "--json", help="Write the results as JSON (schema: hidecli/evaluation/results.py).", show_default=False)] = None,
    csv_out: Annotated[Optional[Path], typer.Option(
        "--csv", help="Write one CSV row per layout and seed.", show_default=False)] = None,
    video: Annotated[Optional[Path], typer.Option(
        "--video", help="Write one rendered episode per layout (the first seed's episode 0) into this folder "
                        "as AGENT-LAYOUT.mp4. Needs OpenGL (MUJOCO_GL=egl or osmesa).", show_default=False)] = None,
    envs: Annotated[int, typer.Option("--envs", help="Environments stepped together (the policy is batched "
                                                     "over them).")] = 8,
    threads: Annotated[Optional[int], typer.Option(
        "--threads", help="Stepping threads per process. Default: 2 when one process runs, else 1.",
        show_default=False)] = None,
    processes: Annotated[Optional[int], typer.Option(
        "--processes", help="Worker processes. Default: one per CPU, at most one per 4 environments (1 for "
                            "short evaluations).", show_default=False)] = None,
    zoo: Annotated[Optional[Path], typer.Option(
        "--zoo", help="Zoo folder to use instead of the shipped zoo/ ($HIDE_HOME/zoo).", show_default=False)] = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress output.")] = False,
) -> None:
    from hidecli.evaluation import protocol, results

    if episodes < 1:
        raise HideError(f"--episodes must be >= 1, not {episodes}")
    _check_writable(json_out, "--json")
    _check_writable(csv_out, "--csv")
    if video is not None and video.exists() and not video.is_dir():
        raise HideError(f"{video}: --video needs a folder, this is a file")
    agents = protocol.resolve_agent(agent, protocol.parse_seeds(seeds), zoo_dir=zoo)
    names = [x.strip() for x in layouts.split(",") if x.strip()] if layouts else protocol.default_layouts(agents)
    if not names:
        raise HideError("--layouts names no layout")
    from hidecli.layouts import load_layouts

    sizes = {name: len(load_layouts(name)) for name in names}  # fail on a bad layout before running anything
    for name in names:
        note = protocol.cycling_note(name, sizes[name], episodes)
        if note:
            _stderr.print(f"note: {note}", markup=False, soft_wrap=True)
    total = episodes * len(names) * len(agents)
    n_envs, n_threads, n_procs = parallel_plan(envs, threads, processes, episodes)
    with _Bar(total, quiet) as bar:
        ev = protocol.evaluate(agents, names, episodes=episodes, episode_seed=episode_seed, n_envs=n_envs,
                               threads=n_threads, processes=n_procs, progress=bar, on_phase=bar.phase_start,
                               agent_ref=agent)
    seeds_txt = ", ".join(str(a.seed) for a in agents)
    title = (f"{agents[0].name if len(agents) == 1 else agent} · {agents[0].env_id} · "
             f"{'seed' if len(agents) == 1 else 'seeds'} {seeds_txt}")
    _stdout.print(results.table(ev, title=title))
    rate = total / ev.wall_s if ev.wall_s > 0 else 0.0
    if not quiet:
        _stderr.print(f"{total} episodes in {ev.wall_s:.1f} s ({rate:.1f}/s; {n_envs} envs, {n_procs} "
                      f"process{'es' if n_procs > 1 else ''}, {n_threads} thread{'s' if n_threads > 1 else ''} each)",
                      markup=False)
    if json_out is not None:
        results.write_json(ev, json_out)
        _stdout.print(f"wrote {json_out}", markup=False, soft_wrap=True)
    if csv_out is not None:
        results.write_csv(ev, csv_out)
        _stdout.print(f"wrote {csv_out}", markup=False, soft_wrap=True)
    if video is not None:
        for path, rec in protocol.write_videos(agents[0], names, video, episode_seed=episode_seed):
            outcome = "success" if rec.success else "no success"
            _stdout.print(f"wrote {path} ({rec.layout}, {rec.steps} steps, {outcome})", markup=False, soft_wrap=True)


@app.command("demo", help=_doc(
    """Compose the zoo's planner and controller, evaluate them on the complex layouts (training, backward,
    flipped) and the first random mazes, print the table and write the manifest, eval.json, eval.csv and one
    rendered episode (complex-training) into --out.

    The SPEC §8 protocol with fewer episodes (500 per layout and 5 seeds is `hide eval`); what `make demo`
    runs. Example: [bold]hide demo --planner ant --controller ball[/bold]
    """))
def demo_cmd(
    out: Annotated[Path, typer.Option("--out", help="Folder for the manifest, results and video.")] = Path("demo"),
    planner: Annotated[str, typer.Option("--planner", help="Planner: a zoo name, file or hf:// reference.")] = "ball",
    controller: Annotated[str, typer.Option("--controller", help="Controller: a zoo name, file or hf:// "
                                                                 "reference.")] = "ball",
    episodes: Annotated[int, typer.Option("--episodes", "-n", help="Episodes per complex layout.")] = 50,
    random_mazes: Annotated[int, typer.Option("--random", help="Random mazes (one episode each).")] = 50,
    video: Annotated[bool, typer.Option("--video/--no-video", help="Write one rendered episode.")] = True,
    envs: Annotated[int, typer.Option("--envs", help="Environments stepped together.")] = 8,
    processes: Annotated[Optional[int], typer.Option("--processes", help="Worker processes (default: automatic).",
                                                     show_default=False)] = None,
    zoo: Annotated[Optional[Path], typer.Option("--zoo", help="Zoo folder instead of the shipped zoo/.",
                                                show_default=False)] = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress output.")] = False,
) -> None:
    from hidecli.evaluation import results
    from hidecli.evaluation.demo import run_demo

    if episodes < 1 or random_mazes < 1:
        raise HideError("--episodes and --random must be >= 1")
    n_envs, n_threads, n_procs = parallel_plan(envs, None, processes, min(episodes, random_mazes))
    with _Bar(3 * episodes + random_mazes, quiet) as bar:
        res = run_demo(out, planner=planner, controller=controller, zoo_dir=zoo, episodes=episodes,
                       random_mazes=random_mazes, video=video, n_envs=n_envs, threads=n_threads, processes=n_procs,
                       progress=bar, on_phase=bar.phase_start)
    ev = res.evaluation
    a = ev.agents[0]
    _stdout.print(results.table(ev, title=f"{a.name} · {a.env_id}"))
    if not quiet:
        _stderr.print(f"{3 * episodes + random_mazes} episodes in {ev.wall_s:.1f} s", markup=False)
    for p in (res.manifest, res.json, res.csv):
        _stdout.print(f"wrote {p}", markup=False, soft_wrap=True)
    for path, rec in res.videos:
        outcome = "success" if rec.success else "no success"
        _stdout.print(f"wrote {path} ({rec.layout}, {rec.steps} steps, {outcome})", markup=False, soft_wrap=True)
    if res.video_error:
        _stderr.print(f"hide: warning: no video: {res.video_error}", markup=False, soft_wrap=True)
