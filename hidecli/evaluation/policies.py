"""Policies for the episode runner (`hidecli.evaluation.runner.BatchPolicy`).

* `HierarchicalPolicy` — HiDe at test time: a planner proposes a subgoal (relative, in map cells), the
  environment converts it into world units (the seam), the controller acts greedily towards it; a new
  subgoal when it is reached (L∞ < ``env.subgoal_threshold``) or after H steps, as in
  `hidecli.training.hierarchy.run_episode(train=False)`. The planner's value map is computed once per
  episode (batch 1, at reset: map and goal do not change within an episode) and reused at every
  proposal; the window, the arg-max and the controller are batched over the slots, the controller
  through `batch_invariant_actor` so that a row never depends on the others (see the runner's caveat).
* `ScriptedBallPolicy` — a fixed, non-learned ball policy (for tests and benchmarks): a PD push from block
  centre to block centre along the BFS path of the layout. Every row is computed alone in float64, so its
  results never depend on the batch composition.
* `RandomPolicy` — uniform random actions from a per-episode generator seeded by the episode seed.

Policy factories for worker processes must be picklable: use the module-level `*_factory` functions with
`functools.partial`.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from hidecli.agent import needs_new_subgoal
from hidecli.errors import HideError


# ---------------------------------------------------------------------------------------------- HiDe
class HierarchicalPolicy:
    """Planner + controller, greedy, batched over environment slots (see the module docstring).

    planner: a `hidecli.planning.Planner` (or anything with ``act(maps, agent) -> (B, ndim)`` subgoals in
    map cells; ``relative`` says whether they are relative to the agent — else absolute positions).
    controller: a `hidecli.control.Controller` (``act(body, relative_subgoal_world) -> actions``).
    horizon: H, the steps the controller gets per subgoal.
    exact: the controller's rows through `batch_invariant_actor` (True) or `Controller.act` (BLAS, whose
    rounding depends on the batch size).
    """

    def __init__(self, planner, controller, horizon: int = 40, *, relative: bool | None = None,
                 cache_values: bool = True, show_subgoal: bool = True, exact: bool = True):
        self.planner = planner
        self.controller = controller
        self.horizon = int(horizon)
        cfg = getattr(planner, "config", None)
        self.relative = bool(relative if relative is not None else getattr(cfg, "relative", True))
        self.cache_values = bool(cache_values) and _plan_takes_values(planner)
        self.show_subgoal = show_subgoal
        self.exact = bool(exact)
        self._target: dict[int, np.ndarray | None] = {}
        self._age: dict[int, int] = {}
        self._w: dict[int, Any] = {}
        self._subgoals: dict[int, int] = {}

    # -- runner protocol ---------------------------------------------------------------------------
    def reset(self, slot: int, env, obs: dict, episode=None) -> None:
        self._target[slot] = None
        self._age[slot] = 0
        self._subgoals[slot] = 0
        if self.cache_values:
            import torch

            with torch.no_grad():
                maps = torch.as_tensor(np.asarray(obs["map"], dtype=np.float32)[None])
                w, inverse = self.planner.log_values(maps)
                self._w[slot] = w[inverse][0].clone()

    def finish(self, slot: int) -> dict[str, Any]:
        return {"subgoals": int(self._subgoals.get(slot, 0))}

    def act(self, slots: Sequence[int], envs: Sequence, obs: Sequence[dict]) -> np.ndarray:
        n = len(slots)
        pos = [np.asarray(o["achieved_goal"], dtype=np.float64) for o in obs]
        need = []
        for j, k in enumerate(slots):
            if needs_new_subgoal(self._target[k], self._age[k], pos[j], envs[j].subgoal_threshold, self.horizon):
                need.append(j)
        if need:
            pos_m = np.stack([envs[j].proj(pos[j]) for j in need])
            rel = self._propose([slots[j] for j in need], [obs[j] for j in need], pos_m)
            for r, j in enumerate(need):
                k = slots[j]
                target = envs[j].proj_inv(pos_m[r] + rel[r])
                self._target[k] = target
                self._age[k] = 0
                self._subgoals[k] += 1
                if self.show_subgoal:
                    envs[j].set_subgoal(target)
        body = np.stack([envs[j].controller_observation(obs[j]["observation"]) for j in range(n)])
        sub = np.stack([self._target[k] - pos[j] for j, k in enumerate(slots)])
        for k in slots:
            self._age[k] += 1
        if self.exact:
            return batch_invariant_actor(self.controller, body, sub)
        return self.controller.act(body, sub)

    # -- the planner -------------------------------------------------------------------------------
    def _propose(self, slots: Sequence[int], obs: Sequence[dict], pos_m: np.ndarray) -> np.ndarray:
        """Subgoals relative to the agent, map cells, (B, ndim) float64."""
        maps = np.stack([np.asarray(o["map"], dtype=np.float32) for o in obs])
        if not self.cache_values:
            out = np.asarray(self.planner.act(maps, pos_m), dtype=np.float64)
            return out if self.relative else out - pos_m
        import torch

        p = self.planner
        w = torch.stack([self._w[k] for k in slots])
        inverse = torch.arange(len(slots))
        maps_t, agent_t = torch.as_tensor(maps), torch.as_tensor(pos_m, dtype=torch.float32)
        with torch.no_grad():
            plan = p.plan(maps_t, agent_t, values=(w, inverse))
        out = plan.subgoal.double().numpy()  # as Planner.act
        return out if self.relative else out - pos_m


def _plan_takes_values(planner) -> bool:
    """Whether `planner.plan` accepts cached values (`Planner.plan(maps, agent, values=(w, inverse))`)."""
    import inspect

    try:
        return hasattr(planner, "log_values") and "values" in inspect.signature(planner.plan).parameters
    except (AttributeError, TypeError, ValueError):
        return False


def batch_invariant_actor(controller, body, subgoal) -> np.ndarray:
    """The controller's greedy actions, each row computed exactly as it would be alone.

    `Controller.act` multiplies through BLAS, whose kernels round a row differently depending on how many
    rows there are; a trained policy's trajectories are chaotic enough that such last-bit differences
    change episodes. Here every layer is an `np.einsum` without BLAS (each output is a plain sum over the
    inputs in a fixed order), so a batch of n gives the same float32 rows as n batches of one — what makes
    `hide eval`'s numbers independent of --envs and --processes. About 1.5x the cost of the BLAS forward
    (still tens of microseconds for 8 rows).
    """
    controller._weights()  # the NumPy copy of the actor (refreshed by Controller.refresh)
    layers = controller._np
    x = np.concatenate([np.asarray(body, dtype=np.float32), np.asarray(subgoal, dtype=np.float32)], axis=-1)
    for W, b in layers[:-1]:
        x = np.einsum("bk,kn->bn", x, W) + b
        np.maximum(x, 0.0, out=x)
    W, b = layers[-1]
    a = np.tanh(np.einsum("bk,kn->bn", x, W) + b) * controller._scale + controller._offset
    return a.astype(np.float32, copy=False)


class AgentPolicy:
    """Adapter: a `hidecli.agent.HierarchicalAgent` (positional over a fixed list of environments) as a
    runner policy (slots). Every call hands the agent all slots seen so far, a retired slot with its
    last observation, and returns the rows of the asked slots. `HierarchicalPolicy` does the same work
    with the planner's values cached per episode (faster); the tests check both act identically."""

    def __init__(self, agent):
        self.agent = agent
        self._envs: list = []
        self._obs: list = []

    def reset(self, slot: int, env, obs: dict, episode=None) -> None:
        while len(self._envs) <= slot:
            self._envs.append(None)
            self._obs.append(None)
        self._envs[slot], self._obs[slot] = env, obs
        if len(self.agent.targets) != len(self._envs):
            keep = list(self.agent.targets), np.array(self.agent.steps), np.array(self.agent.subgoals_planned)
            self.agent.reset(len(self._envs))
            n = min(len(keep[0]), len(self._envs))
            self.agent.targets[:n] = keep[0][:n]
            self.agent.steps[:n] = keep[1][:n]
            self.agent.subgoals_planned[:n] = keep[2][:n]
        self.agent.reset_one(slot)
        self.agent.subgoals_planned[slot] = 0

    def finish(self, slot: int) -> dict[str, Any]:
        return {"subgoals": int(self.agent.subgoals_planned[slot])}

    def act(self, slots: Sequence[int], envs: Sequence, obs: Sequence[dict]) -> np.ndarray:
        for k, o in zip(slots, obs):
            self._obs[k] = o
        if any(e is None for e in self._envs):
            raise HideError("AgentPolicy: act() for a slot that was never reset")
        actions = self.agent.act(self._envs, self._obs)
        return np.asarray(actions)[list(slots)]


def hierarchical_policy_from_files(planner_path: str, controller_path: str, horizon: int | None = None,
                                   torch_threads: int | None = None) -> HierarchicalPolicy:
    """A `HierarchicalPolicy` from two artifact files (verified on load). Picklable through
    ``functools.partial`` — what worker processes call."""
    from hidecli.zoo.artifact import load_artifact

    if torch_threads:
        import torch

        torch.set_num_threads(int(torch_threads))
    planner = load_artifact(Path(planner_path), kind="planner")
    controller = load_artifact(Path(controller_path), kind="controller")
    return policy_from_artifacts(planner, controller, horizon)


def policy_from_artifacts(planner_art, controller_art, horizon: int | None = None) -> HierarchicalPolicy:
    """A `HierarchicalPolicy` from loaded planner and controller artifacts."""
    from hidecli.control.artifact import controller_from_artifact

    planner = planner_from_artifact(planner_art)
    controller = controller_from_artifact(controller_art)
    H = int(horizon if horizon is not None else controller_art.meta.iface.horizon)
    relative = bool(planner_art.meta.iface.relative)
    return HierarchicalPolicy(planner, controller, H, relative=relative)


def planner_from_artifact(art):
    """The planning policy of a planner artifact (the learned MVProp planner written by `hide train`)."""
    if art.meta.kind != "planner":
        raise HideError(f"{art.display}: is a {art.meta.kind}, not a planner")
    try:
        from hidecli.training.planner_level import planner_from_artifact as _load
    except ImportError as e:  # pragma: no cover - depends on the build
        raise HideError(f"{art.display}: this build cannot load planners ({e})") from None
    if "planner_config" not in art.meta.interface:
        raise HideError(f"{art.display}: interface has no 'planner_config' (not a planner written by hide train)")
    return _load(art)


# ---------------------------------------------------------------------------------------------- scripted
class ScriptedBallPolicy:
    """Push the ball from block centre to block centre along the layout's BFS path to the goal block.

    A waypoint advances to the next block once the ball is within `reach` world units (L∞) of its centre;
    in the goal block the waypoint is the goal itself. Action = clip(kp · (waypoint − pos) − kd · velocity).
    Non-learned and float64 per row: identical results whatever the batch.
    """

    def __init__(self, kp: float = 0.6, kd: float = 0.35, reach: float = 1.0):
        self.kp, self.kd, self.reach = float(kp), float(kd), float(reach)
        self._dist: dict[int, np.ndarray] = {}
        self._way: dict[int, tuple[int, ...]] = {}

    def reset(self, slot: int, env, obs: dict, episode=None) -> None:
        from hidecli.layouts import bfs_distances

        lay = env.layout
        self._dist[slot] = bfs_distances(lay.free, tuple(lay.goal))
        self._way[slot] = self._block(env, obs["achieved_goal"])

    @staticmethod
    def _block(env, world) -> tuple[int, ...]:
        k = env.map_cells_per_block
        return tuple(int(c) // k for c in env.map_cell(world))

    def _next(self, dist: np.ndarray, b: tuple[int, ...]) -> tuple[int, ...]:
        best, best_d = b, dist[b] if dist[b] >= 0 else math.inf
        for ax in range(dist.ndim):
            for step in (-1, 1):
                q = list(b)
                q[ax] += step
                q = tuple(q)
                if all(0 <= q[i] < dist.shape[i] for i in range(dist.ndim)) and 0 <= dist[q] < best_d:
                    best, best_d = q, dist[q]
        return best

    def act(self, slots: Sequence[int], envs: Sequence, obs: Sequence[dict]) -> np.ndarray:
        out = []
        for k, env, o in zip(slots, envs, obs):
            pos = np.asarray(o["achieved_goal"], dtype=np.float64)
            vel = np.asarray(o["observation"][3:5], dtype=np.float64)
            dist = self._dist[k]
            way = self._way[k]
            if dist[way] == 0:
                target = np.asarray(o["desired_goal"], dtype=np.float64)
            else:
                centre = env.block_centre(way)
                if float(np.max(np.abs(pos - centre))) < self.reach:
                    way = self._way[k] = self._next(dist, way)
                target = env.block_centre(way) if dist[way] != 0 else np.asarray(o["desired_goal"], dtype=np.float64)
            a = np.clip(self.kp * (target - pos) - self.kd * vel, -1.0, 1.0)
            out.append(a)
        return np.asarray(out, dtype=np.float32)


class RandomPolicy:
    """Uniform random actions; each episode draws from its own generator seeded by the episode seed."""

    def __init__(self, low, high):
        self.low = np.asarray(low, dtype=np.float64)
        self.high = np.asarray(high, dtype=np.float64)
        self._rng: dict[int, np.random.Generator] = {}

    def reset(self, slot: int, env, obs: dict, episode=None) -> None:
        self._rng[slot] = np.random.default_rng(0 if episode is None else [episode.seed, 1])

    def act(self, slots, envs, obs) -> np.ndarray:
        return np.stack([self._rng[k].uniform(self.low, self.high) for k in slots]).astype(np.float32)


def untrained_policy(agent: str, seed: int = 0, horizon: int = 40, window: str = "learned") -> HierarchicalPolicy:
    """A `HierarchicalPolicy` of a freshly initialised planner and controller (torch seeded with `seed`):
    no skill, but exactly the cost of a trained one — for benchmarks and tests. Picklable through
    ``functools.partial``."""
    import torch

    from hidecli.control import Controller, ControllerConfig
    from hidecli.envs import make_env
    from hidecli.planning import Planner, PlannerConfig

    env = make_env(agent)
    state = torch.random.get_rng_state()
    try:
        torch.manual_seed(int(seed))
        controller = Controller(ControllerConfig.for_env(env, horizon=horizon))
        planner = Planner(PlannerConfig(ndim=len(env.map_shape), horizon=horizon, window=window))
    finally:
        torch.random.set_rng_state(state)
        env.close()
    planner.eval()
    return HierarchicalPolicy(planner, controller, horizon)


def scripted_ball_factory(**kw) -> ScriptedBallPolicy:
    return ScriptedBallPolicy(**kw)


def random_factory(low, high) -> RandomPolicy:
    return RandomPolicy(low, high)


__all__ = ["AgentPolicy", "HierarchicalPolicy", "batch_invariant_actor", "RandomPolicy", "ScriptedBallPolicy", "hierarchical_policy_from_files",
           "planner_from_artifact", "policy_from_artifacts", "random_factory", "scripted_ball_factory",
           "untrained_policy"]
