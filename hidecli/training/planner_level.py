"""Level 1 of the hierarchy with the learned planner: a thin adapter over `hidecli.planning`.

It gives the training loop what it needs and nothing else:

* `propose(maps, pos)`: greedy subgoals relative to the agent in map cells (an absolute HiDe-A planner's
  output is made relative here, so the seam is always relative); exploration is added by the loop;
* `train(replay, rng, updates, batch_size)`: `PlannerLearner.update` on batches from `PlannerReplay`.
  The buffer keeps each occupancy map once; a batch is expanded here into the learner's
  ``maps`` (B, 2, *S) = [occupancy, goal one-hot] and given ``pair`` ids, one per distinct
  (map, goal cell), so the learner propagates values once per pair;
* `state()` / `load_state()`: planner, target planner and Adam state as flat tensors plus JSON;
* `artifact()`: the planner's tensors and its `PlannerInterface` for the zoo.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from hidecli.training.ddpg import load_optimizer_state, optimizer_state


class PlannerLevel:
    def __init__(self, planner, learner=None):
        self.planner = planner
        self.learner = learner

    @property
    def relative(self) -> bool:
        return bool(self.planner.config.relative)

    def propose(self, maps: np.ndarray, pos: np.ndarray) -> np.ndarray:
        out = np.asarray(self.planner.act(maps, pos), dtype=np.float64)
        return out if self.relative else out - np.asarray(pos, dtype=np.float64)

    def train(self, replay, rng: np.random.Generator, updates: int, batch_size: int) -> dict[str, float]:
        logs: list[dict] = []
        for _ in range(updates):
            logs.append(self.learner.update(learner_batch(replay.sample(batch_size, rng), self.relative)))
        if not logs:
            return {}
        keys = [k for k, v in logs[0].items() if isinstance(v, (int, float))]
        return {k: float(np.mean([x[k] for x in logs])) for k in keys}

    # ------------------------------------------------------------------ checkpoints
    def state(self) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
        t = {f"online.{k}": v.detach().clone() for k, v in self.planner.state_dict().items()}
        meta: dict[str, Any] = {"config": self.planner.config.to_dict()}
        if self.learner is not None:
            t.update({f"target.{k}": v.detach().clone() for k, v in self.learner.target.state_dict().items()})
            ot, om = optimizer_state(self.learner.optimizer, "optimizer")
            t.update(ot)
            meta.update(optimizer=om, updates=self.learner.updates)
        return t, meta

    def load_state(self, tensors: dict[str, torch.Tensor], meta: dict[str, Any]) -> None:
        def part(prefix):
            return {k[len(prefix):]: v for k, v in tensors.items() if k.startswith(prefix)}

        self.planner.load_state_dict(part("online."))
        if self.learner is not None:
            self.learner.target.load_state_dict(part("target."))
            load_optimizer_state(self.learner.optimizer, tensors, meta["optimizer"], "optimizer")
            self.learner.updates = int(meta.get("updates", 0))

    def artifact(self) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
        return planner_artifact(self.planner)


def learner_batch(b: dict[str, np.ndarray], relative: bool = True) -> dict[str, Any]:
    """`PlannerReplay.sample` output -> the `PlannerLearner` batch (see hidecli.planning.learner)."""
    occ = b["maps"][b["map_index"]]  # (B, *S)
    B = occ.shape[0]
    goal = np.zeros_like(occ)
    goal.reshape(B, -1)[np.arange(B), np.ravel_multi_index(tuple(b["goal_cell"].T), occ.shape[1:])] = 1.0
    action = b["action"] if relative else b["pos"] + b["action"]
    return {"maps": np.stack([occ, goal], axis=1), "agent": b["pos"], "action": action, "reward": b["reward"],
            "next_agent": b["next_pos"], "done": b["done"], "pair": b["pair_index"]}


def planner_interface(planner) -> dict[str, Any]:
    cfg = planner.config
    window = cfg.window if cfg.window == "learned" else f"fixed-{cfg.window}x{cfg.window}"
    return {"map_ndim": cfg.ndim, "map_channels": 3, "subgoal_dim": cfg.ndim, "horizon": cfg.horizon,
            "window": window, "relative": bool(cfg.relative), "subgoal_units": "map cells",
            "planner_config": cfg.to_dict()}


def planner_artifact(planner) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    return ({k: v.detach().clone() for k, v in planner.state_dict().items()}, planner_interface(planner))


def planner_from_artifact(art):
    """The `Planner` of a loaded planner artifact written by `hide train`."""
    from hidecli.planning import Planner, PlannerConfig

    cfg = PlannerConfig.from_dict(dict(art.meta.interface["planner_config"]))
    p = Planner(cfg)
    p.load_state_dict(art.tensors)
    return p


def make_planner_level(cfg, env) -> PlannerLevel:
    """A fresh planner (and its learner) for a training config."""
    from hidecli.planning import Planner, PlannerConfig, PlannerLearner

    pc = PlannerConfig(ndim=len(env.map_shape), K=cfg.planner_k, window=cfg.planner_window,
                       window_crop=cfg.planner_window_crop, relative=not cfg.planner_absolute,
                       horizon=cfg.horizon)
    planner = Planner(pc)
    learner = PlannerLearner(planner, gamma=cfg.gamma, tau=cfg.planner_tau, lr=cfg.planner_lr)
    return PlannerLevel(planner, learner)
