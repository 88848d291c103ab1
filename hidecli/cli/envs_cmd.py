"""`hide render`: a video and/or a picture of an agent in a layout from the top-down camera."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from hidecli.cli.app import app
from hidecli.errors import HideError


def render_layout(agent: str, layout: "str | None" = None, *, out: "str | Path | None" = None, png: "str | Path | None" = None,
                  steps: int | None = None, seed: int = 0, policy=None, width: int = 480, height: int = 480,
                  layout_index: int | None = None):
    """Library function behind `hide render`: build the agent's environment on `layout`, run one episode
    with `policy` (`policy(obs) -> action` or `-> (action, subgoal)`; None = random actions) and write the
    mp4 `out` and/or the PNG `png` (the last frame). Returns `hidecli.envs.video.RecordResult`."""
    from hidecli.envs import env_class
    from hidecli.envs.video import record

    if out is None and png is None:
        raise HideError("render: give --out FILE.mp4, --png FILE.png or both")
    if steps is None and out is None:
        steps = 0  # a picture alone: the start of the episode
    kwargs = {"render_mode": "rgb_array", "render_width": width, "render_height": height}
    if layout is not None:
        kwargs["layout"] = layout
    env = env_class(agent)(**kwargs)  # no layout: the agent's own default (complex-training, arm-maze, ...)
    try:
        options = {"layout": layout_index} if layout_index is not None else None
        return record(env, steps=steps, seed=seed, policy=policy, out=out, png=png, options=options)
    finally:
        env.close()


@app.command("render")
def render_cmd(
    agent: str = typer.Option("ant", "--agent", help="ant, ball, arm or reacher."),
    layout: Optional[str] = typer.Option(None, "--layout", help="A named layout, a shipped set or a path "
                                         "(default: the agent's own, complex-training for ant and ball)."),
    out: Optional[Path] = typer.Option(None, "--out", help="Write an mp4 of the episode here."),
    png: Optional[Path] = typer.Option(None, "--png", help="Write one PNG (the last frame) here."),
    steps: Optional[int] = typer.Option(None, "--steps", help="Env steps (default: the layout's episode "
                                        "length with --out, 0 with --png alone)."),
    seed: int = typer.Option(0, "--seed", help="Seed of the environment and of the random policy."),
    index: Optional[int] = typer.Option(None, "--index", help="Which layout of a set (default: the first)."),
    size: int = typer.Option(480, "--size", help="Image width and height in pixels."),
) -> None:
    """Render an agent in a layout with a random policy (top-down camera, goal and subgoal markers).
    Headless: MUJOCO_GL=osmesa (package libosmesa6) on CPU, MUJOCO_GL=egl on a GPU."""
    res = render_layout(agent, layout, out=out, png=png, steps=steps, seed=seed, width=size, height=size,
                        layout_index=index)
    wrote = ", ".join(str(p) for p in (res.mp4, res.png) if p is not None)
    typer.echo(f"{agent} in {res.layout}: {res.steps} steps, success {res.success}, return "
               f"{res.episode_return:g}; wrote {wrote}")
