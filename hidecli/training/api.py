"""The library functions behind `hide train`: start a run folder, or continue one."""

from __future__ import annotations

import os
from typing import Any, Callable

from hidecli.training.config import ControllerTrainConfig, HiDeTrainConfig, PlannerTrainConfig, TrainConfig
from hidecli.training.hierarchy import TrainResult, train
from hidecli.training.runs import Run


def train_run(cfg: TrainConfig, out: str | os.PathLike, *, overwrite: bool = False, argv: list[str] | None = None,
              on_progress: Callable[[dict], None] | None = None, **kw: Any) -> TrainResult:
    """Create the run folder `out` for `cfg` and train it (any mode)."""
    preflight(cfg)
    run = Run.create(out, cfg, argv=argv, overwrite=overwrite)
    return train(cfg, run, on_progress=on_progress, **kw)


def preflight(cfg: TrainConfig) -> None:
    """Refuse a config that cannot run (unknown agent or layout, missing controller) before any folder is made."""
    from hidecli.envs import env_class
    from hidecli.layouts import load_layouts

    cfg.validate()
    env_class(cfg.agent)
    load_layouts(cfg.layout)
    if cfg.mode == "planner":
        from hidecli.training.hierarchy import check_controller_fits, make_training_env
        from hidecli.training.runs import load_controller

        controller = load_controller(cfg.controller)
        env = make_training_env(cfg)
        try:
            check_controller_fits(controller, env, cfg)
        finally:
            env.close()


def train_controller(cfg: ControllerTrainConfig, out: str | os.PathLike, **kw: Any) -> TrainResult:
    """The control layer alone on random relative subgoals in an open arena."""
    return train_run(cfg, out, **kw)


def train_planner(cfg: PlannerTrainConfig, out: str | os.PathLike, **kw: Any) -> TrainResult:
    """The planning layer over a given controller (frozen, or fine-tuned with `cfg.finetune`)."""
    return train_run(cfg, out, **kw)


def train_hide(cfg: HiDeTrainConfig, out: str | os.PathLike, **kw: Any) -> TrainResult:
    """Both layers end to end."""
    return train_run(cfg, out, **kw)


def resume(run_dir: str | os.PathLike, *, steps: int | None = None,
           on_progress: Callable[[dict], None] | None = None, **kw: Any) -> TrainResult:
    """Continue a run from its latest checkpoint (optionally with a new total step budget)."""
    run = Run.open(run_dir)
    _, cfg = run.read_config()
    if steps is not None and int(steps) != cfg.steps:
        run.log(f"step budget changed from {cfg.steps} to {int(steps)}")
        cfg.steps = int(steps)
        run.update_config(cfg)
    return train(cfg, run, resume=True, on_progress=on_progress, **kw)
