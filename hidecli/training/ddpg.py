"""The controller's learner: DDPG (appendix B.4.3, reference facts §4).

γ = 0.98, Adam (lr 1e-3) for actor and critic, soft target updates τ = 0.05 after every update, target
networks initialised as **copies** of the online ones (the authors' were independent random inits, facts
§8.8), batch 1024, no gradient clipping, rewards and observations unnormalised. The critic target
``y = r + γ (1 − done) Q′(s′, g′, μ′(s′, g′))`` is clamped to [−H, 0]; the actor maximises
``Q(s, g, μ(s, g))``. The learner only samples from a replay buffer (`hidecli.training.replay`).
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from hidecli.control import Controller


class DDPG:
    """Updates a `Controller` in place from batches of (obs, goal, action, reward, next_obs, next_goal, done)."""

    def __init__(self, controller: Controller, *, lr: float = 1e-3, gamma: float = 0.98, tau: float = 0.05):
        self.controller = controller
        self.target = copy.deepcopy(controller)
        for p in self.target.parameters():
            p.requires_grad_(False)
        self.gamma = float(gamma)
        self.tau = float(tau)
        self.horizon = float(controller.config.horizon)
        # fused: one kernel per step for all parameters, faster than the per-tensor loop on CPU
        self.actor_opt = torch.optim.Adam(controller.actor.parameters(), lr=lr, fused=True)
        self.critic_opt = torch.optim.Adam(controller.critic.parameters(), lr=lr, fused=True)
        self._online = list(controller.actor.parameters()) + list(controller.critic.parameters())
        self._targets = list(self.target.actor.parameters()) + list(self.target.critic.parameters())
        self._critic_params = list(controller.critic.parameters())
        self.updates = 0

    def update(self, batch: dict[str, np.ndarray]) -> dict[str, float]:
        """One critic step, one actor step, one soft target update."""
        t = {k: torch.from_numpy(np.ascontiguousarray(v)) for k, v in batch.items()}
        obs, goal, act = t["obs"], t["goal"], t["action"]
        c = self.controller
        with torch.no_grad():
            next_a = self.target.actor(t["next_obs"], t["next_goal"])
            q_next = self.target.critic(t["next_obs"], t["next_goal"], next_a)
            y = (t["reward"] + self.gamma * (1.0 - t["done"]) * q_next).clamp_(-self.horizon, 0.0)
        q = c.critic(obs, goal, act)
        critic_loss = F.mse_loss(q, y)
        self.critic_opt.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_opt.step()

        for p in self._critic_params:
            p.requires_grad_(False)
        actor_loss = -c.critic(obs, goal, c.actor(obs, goal)).mean()
        self.actor_opt.zero_grad(set_to_none=True)
        actor_loss.backward()
        self.actor_opt.step()
        for p in self._critic_params:
            p.requires_grad_(True)

        with torch.no_grad():
            torch._foreach_lerp_(self._targets, self._online, self.tau)
        self.updates += 1
        return {"critic_loss": critic_loss.item(), "actor_loss": actor_loss.item(), "q": q.detach().mean().item()}

    def train(self, replay, rng: np.random.Generator, updates: int, batch_size: int) -> dict[str, float]:
        """`updates` updates on batches sampled from `replay`; refreshes the controller's fast path."""
        logs: list[dict[str, float]] = []
        for _ in range(updates):
            logs.append(self.update(replay.sample(batch_size, rng)))
        self.controller.refresh()
        if not logs:
            return {}
        return {k: float(np.mean([x[k] for x in logs])) for k in logs[0]}

    # ------------------------------------------------------------------ checkpoints
    def state(self, prefix: str = "ddpg") -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
        tensors = {f"{prefix}.target.{k}": v for k, v in self.target.tensors().items()}
        meta: dict[str, Any] = {"updates": self.updates}
        for name, opt in (("actor_opt", self.actor_opt), ("critic_opt", self.critic_opt)):
            t, m = optimizer_state(opt, f"{prefix}.{name}")
            tensors.update(t)
            meta[name] = m
        return tensors, meta

    def load_state(self, tensors: dict[str, torch.Tensor], meta: dict[str, Any], prefix: str = "ddpg") -> None:
        n = len(f"{prefix}.target.")
        self.target.load_tensors({k[n:]: v for k, v in tensors.items() if k.startswith(f"{prefix}.target.")})
        load_optimizer_state(self.actor_opt, tensors, meta["actor_opt"], f"{prefix}.actor_opt")
        load_optimizer_state(self.critic_opt, tensors, meta["critic_opt"], f"{prefix}.critic_opt")
        self.updates = int(meta["updates"])


def optimizer_state(opt: torch.optim.Optimizer, prefix: str) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    """An optimizer's state_dict as flat tensors (safetensors) plus JSON (param groups, scalar entries)."""
    sd = opt.state_dict()
    tensors: dict[str, torch.Tensor] = {}
    scalars: dict[str, dict[str, Any]] = {}
    for pid, st in sd["state"].items():
        for k, v in st.items():
            if torch.is_tensor(v):
                tensors[f"{prefix}.{pid}.{k}"] = v.detach().clone().contiguous()
            else:
                scalars.setdefault(str(pid), {})[k] = v
    return tensors, {"param_groups": sd["param_groups"], "params": sorted(int(p) for p in sd["state"]),
                     "scalars": scalars}


def load_optimizer_state(opt: torch.optim.Optimizer, tensors: dict[str, torch.Tensor], meta: dict[str, Any],
                         prefix: str) -> None:
    state: dict[int, dict[str, Any]] = {}
    for pid in meta["params"]:
        st: dict[str, Any] = dict(meta["scalars"].get(str(pid), {}))
        pre = f"{prefix}.{pid}."
        for k, v in tensors.items():
            if k.startswith(pre):
                st[k[len(pre):]] = v.clone()
        state[int(pid)] = st
    # how the step is computed (fused, foreach) is the optimizer's, not the checkpoint's
    impl = ("fused", "foreach", "capturable", "differentiable")
    groups = [{**g, **{k: cur[k] for k in impl if k in cur}} for g, cur in zip(meta["param_groups"], opt.param_groups)]
    opt.load_state_dict({"state": state, "param_groups": groups})
