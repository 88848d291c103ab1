"""TD (double-DQN style) learning of the planner (reference facts §3.4, with the fixes of SPEC §4).

The planner has no separate critic: ``Q(s, a) = H * Vm_s[cell(a)]`` where ``Vm = mask * (1 + V) - 1`` is
the window-masked value map at ``s`` (``1 + V = exp(w)``, :mod:`hidecli.planning.mvprop`) and
``cell(a) = floor(agent + a)`` (``floor(a)`` for an absolute planner), clipped into the map. The mask is
the straight-through window (hard forward, soft gradient), so the TD loss trains the window network as
well as the two propagation convolutions.

Target: ``y = clamp(r + gamma * (1 - done) * H * Vm'_{s'}[a'], -H, 0)`` with ``a'`` the *online*
planner's greedy cell at ``s'`` (free cells inside the online window, the same rule as acting) and
``Vm'_{s'}[a'] = exp(w'[a']) - 1``, ``w'`` from the *target* planner's propagation. ``a'`` lies inside the
online window by construction, so its mask is 1: that is also the authors' effective target (their
target mask network equals the online one, never trained). Re-applying the target's own, slightly
different learned window would only zero ``a'`` at the window edge at random, and cost one more CNN pass.
The target starts as a copy and follows by soft updates (``tau``) after every update. Adam over all
planner parameters (propagation convolutions and window network), MSE.

Speed (``benchmarks/planner_update.py``): the fast path (``fast=True``) propagates once per distinct
(map, goal) pair with :mod:`~hidecli.planning.mvprop`'s hand-written backward and computes windows on a
small block around each agent. The target planner runs first, only for the pairs of live transitions and
without gradient; its per-pair step counts are the online propagation's hint (pairs that converge
together share a chunk, which stops at its fixed point), and the online propagation returns the values
at ``cell(a)`` with their gradient directly (:func:`~hidecli.planning.mvprop.propagate_at`: its backward
starts from those cells). ``fast=False`` is the plain-autograd reference (one propagation per sample,
whole-map windows) with the same loss and gradients (``tests/test_planning_grad.py``). It is CPU code;
``torch.set_num_threads(1)`` is best when anything else runs (its ops are small). The window network
(the same in both paths) runs once per distinct (pair, agent cell), at s and then only for the new keys
at s' (:meth:`~hidecli.planning.planner.Planner.window_params`); the TD loss reads the window's exact
score at ``cell(a)`` and lists no window cells at s. On batches whose states are all different the
network costs about as much as everything else together.

Batch (a dict of tensors or numpy arrays, B transitions):

=============  ==================  ==========================================================================
key            shape / dtype       meaning
=============  ==================  ==========================================================================
``maps``       (B, C>=2, *S) f32   channel 0 occupancy (1 free / 0 wall), channel 1 the goal one-hot (the
                                   goal used for this transition, i.e. the relabelled one for HER);
                                   further channels are ignored. ``s`` and ``s'`` share it.
``agent``      (B, ndim) f32       agent position at ``s``, continuous map coordinates (index order)
``action``     (B, ndim) f32       the (hindsight) subgoal: relative to ``agent`` in map cells, or absolute
                                   map coordinates for a ``relative=False`` planner
``reward``     (B,) f32            0 / -1 per subgoal, or the penalty (-H) of a missed tested subgoal
``next_agent`` (B, ndim) f32       agent position at ``s'``
``done``       (B,) f32 / bool     1 when the transition is terminal (goal reached, penalty)
``pair``       (B,) int, optional  an id per distinct (map, goal): equal ids must mean equal maps and
                                   goals (e.g. episode index x goal index). Skips hashing the maps.
=============  ==================  ==========================================================================
"""

from __future__ import annotations

import copy
import math

import numpy as np
import torch
import torch.nn.functional as F

from hidecli.planning.planner import Planner, agent_cells, unique_pairs
from hidecli.planning.window import flat_index

BATCH_KEYS = ("maps", "agent", "action", "reward", "next_agent", "done")


def _t(x, dtype=torch.float32):
    return torch.as_tensor(np.asarray(x) if not torch.is_tensor(x) else x).to(dtype)


class PlannerLearner:
    """Owns the online planner's optimiser and the target planner."""

    def __init__(self, planner: Planner, gamma: float = 0.98, tau: float = 0.05, lr: float = 1e-3):
        self.planner = planner
        self.target = copy.deepcopy(planner)
        for p in self.target.parameters():
            p.requires_grad_(False)
        self.gamma, self.tau, self.lr = float(gamma), float(tau), float(lr)
        # fused: one kernel for all parameters, faster than the per-tensor loop on CPU
        self.optimizer = torch.optim.Adam(planner.parameters(), lr=lr, fused=True)
        self._online = list(planner.parameters())
        self._targets = list(self.target.parameters())
        self.updates = 0

    # ------------------------------------------------------------------ loss
    def loss(self, batch: dict, fast: bool = True) -> tuple[torch.Tensor, dict]:
        """MSE TD loss and diagnostics. ``fast=False``: plain-autograd reference (same value/gradients)."""
        online, target = self.planner, self.target
        cfg = online.config
        H = float(cfg.horizon)
        maps = _t(batch["maps"])
        agent = _t(batch["agent"])
        action = _t(batch["action"])
        reward = _t(batch["reward"]).view(-1)
        next_agent = _t(batch["next_agent"])
        done = _t(batch["done"]).view(-1)
        pair = batch.get("pair") if fast else None
        B = maps.shape[0]
        shape = tuple(maps.shape[2:])

        live = (done < 0.5).nonzero().squeeze(1)  # terminal transitions need no a'
        point = agent + action if cfg.relative else action
        a_flat = flat_index(agent_cells(point, shape), shape)  # cell(a), flat
        # target values (no gradient): per sample for the reference; for the fast path only for the
        # pairs of live transitions, then the online values (with gradient) per distinct pair, with the
        # target's step counts as a hint (the online maps converge almost as the target's: pairs that
        # converge together share a chunk; it changes no value)
        if fast:
            pairs = unique_pairs(maps, pair)
            N = int(pairs[0].numel())
            pair_maps = maps[pairs[0], :2]  # occupancy and goal per pair, gathered once
            free = pair_maps[:, 0]
            used = torch.zeros(N, dtype=torch.bool)
            used[pairs[1][live]] = True
            live_pairs = used.nonzero().squeeze(1)
            hint, w_t, inv_t = None, None, None
            if live_pairs.numel():
                w_t, steps_t = target.pair_values(pair_maps if live_pairs.numel() == N else pair_maps[live_pairs])
                inv_t = torch.full((N,), -1, dtype=torch.long)
                inv_t[live_pairs] = torch.arange(live_pairs.numel())
                inv_t = inv_t[pairs[1]]  # sample -> row of w_t (live samples only)
                hint = torch.zeros(N, dtype=torch.long)
                hint[live_pairs] = steps_t
            # only the values at cell(a) need a gradient
            inverse = pairs[1]
            w, w_a = online.values_at(pair_maps, inverse * math.prod(shape) + a_flat, hint=hint)
        else:
            free = maps[:, 0]  # occupancy per sample
            with torch.no_grad():
                w_t, inv_t = target.log_values(maps, fast=False)
            w, inverse = online.log_values(maps, fast=False)
            w_a = w.reshape(w.shape[0], -1)[inverse, a_flat]
        w_det = w.detach()
        win = online.window(w_det, inverse, agent, local=fast, cells=False)  # only m_a is needed
        with torch.no_grad():
            y = reward.clone()
            if live.numel():
                inv_live, nxt_live = inverse[live], next_agent[live]
                # a' = the online planner's greedy cell at s'
                win_next = online.window(w_det, inv_live, nxt_live, local=fast, reuse=win)
                a_next = flat_index(online.select(w_det, free, inv_live, win_next, nxt_live), shape)
                # a' lies inside the online window by construction, so its masked value is its value
                v_next = w_t.reshape(w_t.shape[0], -1)[inv_t[live], a_next]
                y[live] = reward[live] + self.gamma * H * (torch.exp(v_next) - 1.0)
            y = y.clamp(-H, 0.0)

        m_a = online.mask_at(win, agent_cells(point, shape))
        sigma = win.sigma
        q = H * (m_a * torch.exp(w_a) - 1.0)
        loss = F.mse_loss(q, y)
        info = {"loss": float(loss.detach()), "q_mean": float(q.detach().mean()),
                "target_mean": float(y.mean()), "pairs": int(w.shape[0]),
                "in_window": float((m_a.detach() > 0.5).float().mean())}
        if sigma is not None:
            info["sigma_mean"] = float(sigma.detach().mean())
        return loss, info

    # ------------------------------------------------------------------ update
    def update(self, batch: dict, fast: bool = True) -> dict:
        """One Adam step on the TD loss, then the soft target update. Returns diagnostics."""
        loss, info = self.loss(batch, fast=fast)
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self.optimizer.step()
        self.soft_update()
        self.updates += 1
        return info

    @torch.no_grad()
    def soft_update(self) -> None:
        torch._foreach_lerp_(self._targets, self._online, self.tau)

    # ------------------------------------------------------------------ checkpointing
    def state_dict(self) -> dict:
        return {"planner": self.planner.state_dict(), "target": self.target.state_dict(),
                "optimizer": self.optimizer.state_dict(), "updates": self.updates}

    def load_state_dict(self, state: dict) -> None:
        self.planner.load_state_dict(state["planner"])
        self.target.load_state_dict(state["target"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.updates = int(state.get("updates", 0))
