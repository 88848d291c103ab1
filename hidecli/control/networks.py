"""The control layer's networks (SPEC §5, appendix B.4.2, reference facts §4).

Inputs: `env.controller_observation(obs)` (the body state without the global position) followed by the
relative subgoal in the agent's world units (target − current position, re-expressed every atomic step).

* `Actor`: three fully connected ReLU layers of 64 units, then a linear layer, tanh, scaled and shifted
  to the action range.
* `Critic`: the same trunk over (observation, subgoal, action) and a scalar head bounded to [−H, 0]:
  ``Q = −H · sigmoid(x + q_offset)`` with ``q_offset = −ln(H / q_init − 1)``, so that a fresh critic
  predicts the optimistic ``Q ≈ −q_init`` (the authors' 0.067).
* Initialisation as the authors: hidden layers U(±1/√fan_in) (PyTorch's default for `nn.Linear`),
  output layers U(±3·10⁻³).

`Controller` bundles both with its `ControllerConfig` and is the policy object everything else uses:
`act(obs, subgoal, noise, rng)` is batched, NumPy in and out, and runs the actor through a NumPy copy of
its weights (about 3× cheaper than a torch forward at batch 1; call `refresh()` after changing weights —
the DDPG learner does).
"""

from __future__ import annotations

import math
from dataclasses import MISSING, asdict, dataclass, fields
from typing import Any

import numpy as np
import torch
from torch import nn

from hidecli.errors import ArtifactError, refuse_unknown_fields


@dataclass
class ControllerConfig:
    """The shape of a control layer; everything needed to rebuild its networks."""

    obs_dim: int
    """Size of the controller observation (body state without global position)."""
    action_dim: int
    """Number of actuators."""
    action_low: list[float]
    """Lower bound of each action component."""
    action_high: list[float]
    """Upper bound of each action component."""
    subgoal_dim: int = 2
    """Dimension of the relative subgoal (world units of the agent)."""
    hidden: int = 64
    """Units per hidden layer."""
    layers: int = 3
    """Number of hidden ReLU layers."""
    horizon: int = 40
    """H: the maximum subgoal horizon; the critic is bounded to [−H, 0]."""
    q_init: float = 0.067
    """The critic's initial (optimistic) prediction is −q_init."""
    agent: str = ""
    """The agent this controller was built for (informational)."""

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "ControllerConfig":
        refuse_unknown_fields(cls, d, "controller config: unknown fields", ArtifactError)
        missing = [f.name for f in fields(cls) if f.name not in d and f.default is MISSING
                   and f.default_factory is MISSING]
        if missing:
            raise ArtifactError(f"controller config: missing fields {', '.join(missing)}")
        d = dict(d)
        d["action_low"] = [float(x) for x in d["action_low"]]
        d["action_high"] = [float(x) for x in d["action_high"]]
        return cls(**d)

    @classmethod
    def for_env(cls, env, **kw) -> "ControllerConfig":
        """The config that fits a hide environment (its controller observation, actions, goal dimension)."""
        u = env.unwrapped
        space = u.action_space
        return cls(obs_dim=int(u.controller_observation_dim), action_dim=int(space.shape[0]),
                   action_low=[float(x) for x in space.low], action_high=[float(x) for x in space.high],
                   subgoal_dim=int(u.goal_dim), agent=str(getattr(u, "agent", "")), **kw)

    @property
    def q_offset(self) -> float:
        return -math.log(self.horizon / self.q_init - 1.0)


def _mlp(n_in: int, n_out: int, hidden: int, layers: int) -> nn.Sequential:
    mods: list[nn.Module] = []
    d = n_in
    for _ in range(layers):
        mods += [nn.Linear(d, hidden), nn.ReLU()]
        d = hidden
    out = nn.Linear(d, n_out)
    nn.init.uniform_(out.weight, -3e-3, 3e-3)
    nn.init.uniform_(out.bias, -3e-3, 3e-3)
    mods.append(out)
    return nn.Sequential(*mods)


class Actor(nn.Module):
    """(observation, relative subgoal) → action in the action range."""

    def __init__(self, cfg: ControllerConfig):
        super().__init__()
        self.net = _mlp(cfg.obs_dim + cfg.subgoal_dim, cfg.action_dim, cfg.hidden, cfg.layers)
        lo = torch.tensor(cfg.action_low, dtype=torch.float32)
        hi = torch.tensor(cfg.action_high, dtype=torch.float32)
        self.register_buffer("scale", (hi - lo) / 2)
        self.register_buffer("offset", (hi + lo) / 2)

    def forward(self, obs: torch.Tensor, subgoal: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.net(torch.cat([obs, subgoal], dim=-1))) * self.scale + self.offset


class Critic(nn.Module):
    """(observation, relative subgoal, action) → Q in [−H, 0]."""

    def __init__(self, cfg: ControllerConfig):
        super().__init__()
        self.net = _mlp(cfg.obs_dim + cfg.subgoal_dim + cfg.action_dim, 1, cfg.hidden, cfg.layers)
        self.horizon = float(cfg.horizon)
        self.q_offset = float(cfg.q_offset)

    def forward(self, obs: torch.Tensor, subgoal: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        x = self.net(torch.cat([obs, subgoal, action], dim=-1)).squeeze(-1)
        return -self.horizon * torch.sigmoid(x + self.q_offset)


class Controller(nn.Module):
    """The control layer as a policy: an actor, its critic and the config that built them."""

    def __init__(self, cfg: ControllerConfig):
        super().__init__()
        self.config = cfg
        self.actor = Actor(cfg)
        self.critic = Critic(cfg)
        self._low = np.asarray(cfg.action_low, dtype=np.float32)
        self._high = np.asarray(cfg.action_high, dtype=np.float32)
        self._np: list[tuple[np.ndarray, np.ndarray]] | None = None

    # ------------------------------------------------------------------ acting (NumPy, batched)
    def refresh(self) -> None:
        """Re-read the actor's weights into the NumPy fast path (after an update or a load)."""
        self._np = None

    def _weights(self) -> list[tuple[np.ndarray, np.ndarray]]:
        if self._np is None:
            lin = [m for m in self.actor.net if isinstance(m, nn.Linear)]
            self._np = [(m.weight.detach().numpy().T.copy(), m.bias.detach().numpy().copy()) for m in lin]
            self._scale = self.actor.scale.numpy().copy()
            self._offset = self.actor.offset.numpy().copy()
        return self._np

    def act(self, obs, subgoal, noise: float = 0.0, rng: np.random.Generator | None = None,
            random_prob: float = 0.0) -> np.ndarray:
        """Actions for a batch (or one) of controller observations and relative subgoals.

        `noise` is the Gaussian exploration std as a fraction of the action half-range (0 = greedy);
        with probability `random_prob` an action is instead drawn uniformly from the action range (the
        authors' exploration). Actions are clipped to the range. NumPy float32 in and out.
        """
        obs = np.asarray(obs, dtype=np.float32)
        sg = np.asarray(subgoal, dtype=np.float32)
        single = obs.ndim == 1
        x = np.concatenate([np.atleast_2d(obs), np.atleast_2d(sg)], axis=-1)
        w = self._weights()
        for W, b in w[:-1]:
            x = x @ W
            x += b
            np.maximum(x, 0.0, out=x)
        W, b = w[-1]
        a = np.tanh(x @ W + b) * self._scale + self._offset
        if noise > 0.0 or random_prob > 0.0:
            if rng is None:
                raise ValueError("Controller.act: exploration needs an rng")
            n = a.shape[0]
            if noise > 0.0:
                a = a + rng.normal(0.0, 1.0, a.shape).astype(np.float32) * (noise * self._scale)
            if random_prob > 0.0:
                pick = rng.random(n) < random_prob
                if pick.any():
                    a[pick] = rng.uniform(self._low, self._high, (int(pick.sum()), a.shape[1]))
            a = np.clip(a, self._low, self._high)
        a = a.astype(np.float32, copy=False)
        return a[0] if single else a

    def act_torch(self, obs: torch.Tensor, subgoal: torch.Tensor) -> torch.Tensor:
        """The actor through torch (for gradients)."""
        return self.actor(obs, subgoal)

    def q_value(self, obs, subgoal, action) -> np.ndarray:
        """The critic's Q for a batch, NumPy in and out (e.g. for a planner's reachability check)."""
        with torch.no_grad():
            q = self.critic(torch.as_tensor(np.atleast_2d(obs), dtype=torch.float32),
                            torch.as_tensor(np.atleast_2d(subgoal), dtype=torch.float32),
                            torch.as_tensor(np.atleast_2d(action), dtype=torch.float32))
        return q.numpy()

    # ------------------------------------------------------------------ tensors
    def tensors(self) -> dict[str, torch.Tensor]:
        """Actor and critic weights under stable names (`actor.net.0.weight`, ...), for safetensors."""
        return {k: v.detach().clone().contiguous() for k, v in self.state_dict().items()}

    def load_tensors(self, tensors: dict[str, torch.Tensor]) -> None:
        own = self.state_dict()
        missing = sorted(set(own) - set(tensors))
        if missing:
            raise ArtifactError(f"controller: missing tensors {', '.join(missing[:5])}")
        for k, v in own.items():
            if tuple(tensors[k].shape) != tuple(v.shape):
                raise ArtifactError(f"controller: tensor {k} has shape {tuple(tensors[k].shape)}, "
                                    f"expected {tuple(v.shape)}")
        self.load_state_dict({k: tensors[k] for k in own})
        self.refresh()

    @classmethod
    def from_tensors(cls, cfg: ControllerConfig | dict, tensors: dict[str, torch.Tensor]) -> "Controller":
        if isinstance(cfg, dict):
            cfg = ControllerConfig.from_dict(cfg)
        c = cls(cfg)
        c.load_tensors(tensors)
        return c
