"""Trained layers of a run as zoo artifacts (`hidecli.zoo.artifact`), and their export into the zoo.

Every run writes `best/` (at each new best continuous evaluation) and `final/` (at the end of the
budget) as complete artifacts: interface, environment id, training command, configuration, seed, steps,
episodes, wall-clock and the evaluation that selected them. `export_run` copies them into a zoo folder
under the next free version (or a given one), which is what `hide train ... --export` does.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Any

from hidecli.errors import HideError


def _evaluation(lv) -> dict[str, dict[str, Any]]:
    c, cfg = lv.counters, lv.cfg
    if c.evaluations == 0:
        return {}
    if cfg.mode == "controller":
        protocol = (f"greedy attempts at random relative subgoals within ±{cfg.subgoal_range} world units, "
                    f"{cfg.horizon} steps each")
    else:
        protocol = "greedy test episodes, top level unlimited in attempts, until the goal or max_steps"
    return {cfg.layout: {"success_rate": float(c.best_eval), "episodes": int(cfg.eval_episodes),
                         "at_episode": int(c.best_episode), "last_success_rate": float(c.last_eval),
                         "protocol": protocol, "source": "continuous evaluation during training"}}


def layer_artifacts(lv, command: str) -> dict[str, tuple[dict, dict[str, Any]]]:
    """{kind: (tensors, artifact metadata)} of the layers this run trains."""
    from hidecli.control.artifact import controller_interface
    from hidecli.envs.registration import ENV_IDS

    cfg, c = lv.cfg, lv.counters
    common = {"agent": cfg.agent, "version": 1, "env_id": ENV_IDS[cfg.agent], "trained_on": str(cfg.layout),
              "training_command": command or f"hide train {cfg.mode}", "config": {"mode": cfg.mode, **cfg.to_dict()},
              "seed": int(cfg.seed), "steps": int(c.steps), "episodes": int(c.episodes),
              "wall_clock_s": float(round(c.wall_s, 1)), "evaluation": _evaluation(lv)}
    out: dict[str, tuple[dict, dict[str, Any]]] = {}
    if lv.ddpg is not None:
        obs_layout = f"{cfg.agent} observation without the global position ({lv.controller.config.obs_dim})"
        out["controller"] = (lv.controller.tensors(),
                             {**common, "kind": "controller",
                              "interface": controller_interface(lv.controller.config, obs_layout),
                              "description": f"{cfg.agent} controller trained by `hide train {cfg.mode}`"})
    if cfg.mode != "controller":
        tensors, iface = lv.proposer.artifact()
        out["planner"] = (tensors, {**common, "kind": "planner", "interface": iface,
                                    "description": f"planner trained by `hide train {cfg.mode}` with the "
                                                   f"{cfg.agent}"})
    return out


# Settings that differ between the seeds of one configuration, or do not change what is trained.
_NOT_CONFIG = ("seed", "threads", "checkpoint_minutes", "save_replay")


def _same_config_version(meta, zoo_dir) -> int | None:
    """The zoo version whose layers were trained with this configuration (up to the seed) and that has
    no layer of this seed yet: seeds of one configuration share a version (SPEC §8's mean ± std)."""
    from hidecli.zoo.artifact import read_meta
    from hidecli.zoo.zoo import layer_files

    key = _config_key(meta.config)
    files = layer_files(meta.agent, meta.kind, zoo_dir)
    taken = {v for (v, s) in files if s == meta.seed}
    for (v, _), path in sorted(files.items()):
        if v not in taken and _config_key(read_meta(path).config) == key:
            return v
    return None


def _config_key(config: dict) -> dict:
    """A stored training configuration with every field the layer's config omits filled with its default
    (artifacts made before a field existed were trained with that default), less ``_NOT_CONFIG``."""
    from hidecli.training.config import config_from_dict

    try:
        full = {"mode": config["mode"], **config_from_dict(config["mode"], {k: v for k, v in config.items()
                                                                             if k != "mode"}).to_dict()}
    except (HideError, KeyError, TypeError):  # not a configuration this version knows: compare as stored
        full = config
    return {k: v for k, v in full.items() if k not in _NOT_CONFIG}


def export_run(run_dir: str | os.PathLike, which: str = "best", zoo_dir: str | os.PathLike | None = None,
               version: int | None = None) -> list[Path]:
    """Copy a run's `best` (or `final`) layers into the zoo as new versions; returns the zoo files."""
    from hidecli.zoo.artifact import load_artifact, save_artifact
    from hidecli.zoo.zoo import next_version, zoo_path

    folder = Path(run_dir) / which
    files = sorted(folder.glob("*.safetensors")) if folder.is_dir() else []
    if not files:
        raise HideError(f"{folder}: no layers to export (the run has not written {which}/ yet)")
    written = []
    for f in files:
        art = load_artifact(f)
        m = art.meta
        v = version if version is not None else (_same_config_version(m, zoo_dir)
                                                  or next_version(m.agent, m.kind, zoo_dir))
        meta = dataclasses.replace(m, version=int(v), created="", checksum="")
        dest = zoo_path(m.agent, m.kind, int(v), m.seed, zoo_dir)
        if dest.exists():
            raise HideError(f"{dest}: exists already; choose another --zoo-version")
        save_artifact(dest, art.tensors, meta)
        written.append(dest)
    return written
