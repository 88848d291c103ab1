"""`make demo` / `hide demo`: compose the zoo's planner and controller, evaluate them on the complex
layouts and the first random mazes, write the results and one rendered episode (issue 5, part 6).

    result = run_demo("demo")     # demo/agent.json, demo/eval.json, demo/eval.csv, demo/<agent>-complex-training.mp4

Everything it runs is the public library: `hidecli.zoo.compose` (the manifest), `protocol.evaluate`
(the SPEC §8 protocol on fewer episodes) and `protocol.write_videos`.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from hidecli.errors import EnvError, HideError

COMPLEX = ("complex-training", "complex-backward", "complex-flipped")
RANDOM = "random-500"


@dataclass
class DemoResult:
    evaluation: object
    """The `protocol.Evaluation`."""
    manifest: Path
    json: Path
    csv: Path
    videos: list = field(default_factory=list)
    """[(path, EpisodeRecord)] of the rendered episode(s)."""
    video_error: str | None = None
    """Why no video was written (no OpenGL), when none was."""


def run_demo(out_dir: str | os.PathLike = "demo", *, planner: str = "ball", controller: str = "ball",
             zoo_dir: str | os.PathLike | None = None, episodes: int = 50, random_mazes: int = 50,
             video: bool = True, n_envs: int = 8, threads: int = 2, processes: int = 1,
             progress: Callable | None = None, on_phase: Callable | None = None) -> DemoResult:
    """Compose `planner` + `controller` (zoo references), write the manifest, evaluate `episodes` episodes
    on each complex layout and one episode on each of the first `random_mazes` random mazes, write
    eval.json and eval.csv and (with `video`) one rendered episode on complex-training into `out_dir`."""
    from hidecli.evaluation import protocol, results
    from hidecli.zoo.compose import compose, load_composed, write_manifest

    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise HideError(f"{out}: the demo writes into a folder; this is a file")
    out.mkdir(parents=True, exist_ok=True)
    manifest = write_manifest(compose(planner, controller, zoo_dir=zoo_dir), out / "agent.json")
    agent = protocol.SeedAgent(load_composed(manifest, zoo_dir=zoo_dir), "composed")
    layouts = [*COMPLEX, RANDOM]
    counts = {**{name: int(episodes) for name in COMPLEX}, RANDOM: int(random_mazes)}
    ev = protocol.evaluate([agent], layouts, episodes=counts, n_envs=n_envs, threads=threads, processes=processes,
                           progress=progress, on_phase=on_phase, agent_ref=str(manifest))
    res = DemoResult(ev, manifest, out / "eval.json", out / "eval.csv")
    results.write_json(ev, res.json)
    results.write_csv(ev, res.csv)
    if video:
        try:
            res.videos = protocol.write_videos(agent, [COMPLEX[0]], out)
        except EnvError as e:  # no OpenGL backend: the numbers are still the demo
            res.video_error = str(e)
    return res


__all__ = ["COMPLEX", "DemoResult", "RANDOM", "run_demo"]
