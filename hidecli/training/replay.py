"""Replay storage and hindsight relabelling for both levels (SPEC §6; appendix Algorithm 1).

The learners only call `sample`; everything about what is stored — original transitions, hindsight
(HER) copies, hindsight actions and penalties — is decided here.

Which goal a reward refers to
-----------------------------
Every stored transition is ``(s, a, r, s′, g, done)`` and **its reward and `done` refer to its own goal g,
tested on the state after the action, s′**: ``r = 0, done = True`` when ``max_i |pos(s′)_i − g_i| <
threshold`` (L∞, world units), else ``r = −1, done = False``. A HER copy replaces g by a position achieved
later in the same window (FUTURE): for transition t it picks ``j`` uniformly in ``[t, last]`` and uses
``g = pos(s′_j)``; the copy's reward is recomputed against that new g (so ``j = t`` always gives r = 0).
With ``strategy="future-final"`` the second copy uses the window's last achieved position, as the
authors' code does.

* Controller (level 0): the window is one subgoal attempt (≤ H atomic steps), as in the authors' code.
  Positions and goals are stored **absolute** (world units); the relative subgoal the networks see is
  computed when sampling: ``g_rel = g − pos(s)`` and ``g′_rel = g − pos(s′)``, which is exactly the
  re-expression of a subgoal that stays fixed in the world. Threshold: the env's subgoal threshold.
  Steps are stored once and transitions refer to them by index, so the 1 + her_goals transitions of a
  step share its observations.
* Planner (level 1): the window is the whole episode. Each attempt gives (in this order): a **penalty**
  transition when the subgoal was tested and missed (``a`` = the proposed subgoal, ``r = −H``,
  ``done``; never relabelled); the **hindsight-action** transition (``a`` = the proposed subgoal if the
  controller reached it, else what it achieved, ``pos(s′) − pos(s)`` in map cells) with the episode's goal;
  and at the end of the episode `her_goals` HER copies of each hindsight-action transition. Threshold:
  the env's end-goal threshold. The occupancy map is stored once per layout (`add_map`), transitions
  refer to it by id; positions, goals and actions are kept in map cells (what the planner sees) and in
  world units (what the rewards are computed in).

Sizes: both buffers hold `episodes` (500) episodes' worth: the controller ``episodes × max_steps``
steps and ``(1 + her_goals)`` times as many transitions; the planner ``episodes × max_attempts × (2 +
her_goals)`` transitions (one hindsight + one possible penalty + HER per attempt). They are rings: the
oldest entries are overwritten first.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch


class Ring:
    """A fixed-capacity ring of named NumPy arrays (one row per entry)."""

    def __init__(self, capacity: int, specs: dict[str, tuple[tuple[int, ...], Any]]):
        if capacity < 1:
            raise ValueError("Ring capacity must be positive")
        self.capacity = int(capacity)
        self.specs = {k: (tuple(shape), np.dtype(dt)) for k, (shape, dt) in specs.items()}
        self.data = {k: np.zeros((self.capacity, *shape), dtype=dt) for k, (shape, dt) in self.specs.items()}
        self.ptr = 0  # next row to write
        self.size = 0  # rows holding data
        self.total = 0  # rows ever written

    def add(self, **rows: np.ndarray) -> np.ndarray:
        """Append n rows (every named array with leading dimension n); returns the rows written."""
        n = len(next(iter(rows.values())))
        if n == 0:
            return np.zeros(0, dtype=np.int64)
        if set(rows) != set(self.data):
            raise KeyError(f"Ring.add: expected {sorted(self.data)}, got {sorted(rows)}")
        idx = (self.ptr + np.arange(n)) % self.capacity
        for k, v in rows.items():
            self.data[k][idx] = v
        self.ptr = int((self.ptr + n) % self.capacity)
        self.size = int(min(self.capacity, self.size + n))
        self.total += n
        return idx

    def __len__(self) -> int:
        return self.size

    def nbytes(self) -> int:
        return sum(a.nbytes for a in self.data.values())

    # ------------------------------------------------------------------ checkpoints
    def state(self, prefix: str) -> tuple[dict[str, torch.Tensor], dict[str, int]]:
        """The filled rows as tensors plus the counters (JSON)."""
        t = {f"{prefix}.{k}": torch.from_numpy(np.ascontiguousarray(v[: self.size])) for k, v in self.data.items()}
        return t, {"capacity": self.capacity, "ptr": self.ptr, "size": self.size, "total": self.total}

    def load_state(self, prefix: str, tensors: dict[str, torch.Tensor], meta: dict[str, int]) -> None:
        if int(meta["capacity"]) != self.capacity:
            raise ValueError(f"replay {prefix}: saved capacity {meta['capacity']} != {self.capacity}")
        size = int(meta["size"])
        for k in self.data:
            self.data[k][:size] = tensors[f"{prefix}.{k}"].numpy()
        self.ptr, self.size, self.total = int(meta["ptr"]), size, int(meta["total"])


def _future_indices(n: int, k: int, strategy: str, rng: np.random.Generator) -> np.ndarray:
    """(n, k) indices j ≥ t into a window of n transitions (FUTURE; optionally the last one for copy 2)."""
    t = np.arange(n)[:, None]
    j = t + np.floor(rng.random((n, k)) * (n - t)).astype(np.int64)
    if strategy == "future-final" and k >= 2:
        j[:, 1] = n - 1
    return j


def _reached(pos: np.ndarray, goal: np.ndarray, threshold: float) -> np.ndarray:
    return np.max(np.abs(pos - goal), axis=-1) < threshold


class ControllerReplay:
    """Level-0 storage: atomic steps once, transitions (original + HER) by step index."""

    def __init__(self, obs_dim: int, action_dim: int, goal_dim: int, *, threshold: float,
                 episodes: int = 500, max_steps: int = 800, window: int = 40, her_goals: int = 2,
                 strategy: str = "future"):
        self.threshold = float(threshold)
        self.her_goals = int(her_goals)
        self.strategy = strategy
        n_steps = int(episodes) * int(max_steps)
        # + one window of margin: steps of the open window are written before their transitions
        self.steps = Ring(n_steps + int(window), {
            "obs": ((obs_dim,), np.float32), "action": ((action_dim,), np.float32),
            "next_obs": ((obs_dim,), np.float32), "pos": ((goal_dim,), np.float64),
            "next_pos": ((goal_dim,), np.float64)})
        self.trans = Ring(n_steps * (1 + self.her_goals), {
            "step": ((), np.int64), "goal": ((goal_dim,), np.float64),
            "reward": ((), np.float32), "done": ((), np.float32)})
        self._window: list[int] = []  # global step ids of the open window
        self._window_goal: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.trans)

    def add_step(self, obs, action, next_obs, pos, next_pos) -> None:
        """One atomic step of the open window (controller observations, world positions)."""
        gid = self.steps.total
        self.steps.add(obs=np.asarray(obs)[None], action=np.asarray(action)[None],
                       next_obs=np.asarray(next_obs)[None], pos=np.asarray(pos)[None],
                       next_pos=np.asarray(next_pos)[None])
        self._window.append(gid)

    def close_window(self, goal, rng: np.random.Generator) -> int:
        """End the subgoal attempt whose world target was `goal`: store its transitions and HER copies.
        Returns the number of transitions stored."""
        ids = np.asarray(self._window, dtype=np.int64)
        self._window = []
        n = len(ids)
        if n == 0:
            return 0
        slots = ids % self.steps.capacity
        next_pos = self.steps.data["next_pos"][slots]
        goals = np.broadcast_to(np.asarray(goal, dtype=np.float64), next_pos.shape)
        step_ids, goal_rows = [ids], [goals]
        if self.her_goals:
            j = _future_indices(n, self.her_goals, self.strategy, rng)
            step_ids.append(np.repeat(ids, self.her_goals))
            goal_rows.append(next_pos[j.reshape(-1)])
        step_ids_a = np.concatenate(step_ids)
        goals_a = np.concatenate(goal_rows)
        reached = _reached(next_pos[(step_ids_a - ids[0])], goals_a, self.threshold)
        self.trans.add(step=step_ids_a, goal=goals_a, reward=reached.astype(np.float32) - 1.0,
                       done=reached.astype(np.float32))
        return len(step_ids_a)

    def sample(self, batch: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
        """A uniform batch (with replacement): obs, goal (relative to s), action, reward, next_obs,
        next_goal (the same world goal relative to s′), done. float32."""
        rows = rng.integers(0, self.trans.size, batch)
        gid = self.trans.data["step"][rows]
        if gid.min() < self.steps.total - self.steps.capacity:
            raise RuntimeError("ControllerReplay: a transition refers to an overwritten step")
        s = gid % self.steps.capacity
        st = self.steps.data
        goal = self.trans.data["goal"][rows]
        return {"obs": st["obs"][s], "goal": (goal - st["pos"][s]).astype(np.float32),
                "action": st["action"][s], "reward": self.trans.data["reward"][rows],
                "next_obs": st["next_obs"][s], "next_goal": (goal - st["next_pos"][s]).astype(np.float32),
                "done": self.trans.data["done"][rows]}

    # ------------------------------------------------------------------ checkpoints
    def state(self) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
        t1, m1 = self.steps.state("controller.steps")
        t2, m2 = self.trans.state("controller.trans")
        return {**t1, **t2}, {"steps": m1, "trans": m2}

    def load_state(self, tensors: dict[str, torch.Tensor], meta: dict[str, Any]) -> None:
        self.steps.load_state("controller.steps", tensors, meta["steps"])
        self.trans.load_state("controller.trans", tensors, meta["trans"])
        self._window = []


class PlannerReplay:
    """Level-1 storage: attempts (hindsight action, penalty, HER) with the map stored once per layout."""

    def __init__(self, map_shape: tuple[int, ...], goal_dim: int, *, threshold: float, penalty: float,
                 episodes: int = 500, max_attempts: int = 40, her_goals: int = 2, strategy: str = "future"):
        nd = len(map_shape)
        self.map_shape = tuple(int(s) for s in map_shape)
        self.threshold = float(threshold)
        self.penalty = float(penalty)
        self.her_goals = int(her_goals)
        self.strategy = strategy
        self.trans = Ring(int(episodes) * int(max_attempts) * (2 + self.her_goals), {
            "map_id": ((), np.int32),
            "pos": ((nd,), np.float32), "action": ((nd,), np.float32), "next_pos": ((nd,), np.float32),
            "goal": ((nd,), np.float32),
            "reward": ((), np.float32), "done": ((), np.float32)})
        self.maps: dict[int, np.ndarray] = {}
        self._map_keys: dict[bytes, int] = {}
        self._episode: list[tuple] = []  # (map_id, pos_map, action_h, next_pos_map, next_pos_world)

    def __len__(self) -> int:
        return len(self.trans)

    def add_map(self, occupancy: np.ndarray) -> int:
        """The id of this occupancy map (1 free / 0 wall), storing it the first time it is seen."""
        occ = np.ascontiguousarray(occupancy, dtype=np.float32)
        if occ.shape != self.map_shape:
            raise ValueError(f"PlannerReplay: map shape {occ.shape} != {self.map_shape}")
        key = occ.tobytes()
        mid = self._map_keys.get(key)
        if mid is None:
            mid = len(self.maps)
            self.maps[mid] = occ.copy()
            self._map_keys[key] = mid
        return mid

    def add_attempt(self, map_id: int, pos_map, action_map, next_pos_map, pos_world, next_pos_world,
                    goal_map, goal_world, *, reached: bool, tested: bool) -> None:
        """One subgoal attempt: `action_map` is the proposed relative subgoal (map cells), `reached`
        whether the controller achieved it, `tested` whether it was a subgoal test."""
        pos_map = np.asarray(pos_map, dtype=np.float32)
        next_pos_map = np.asarray(next_pos_map, dtype=np.float32)
        goal_map = np.asarray(goal_map, dtype=np.float32)
        done = bool(_reached(np.asarray(next_pos_world, dtype=np.float64)[None],
                             np.asarray(goal_world, dtype=np.float64)[None], self.threshold)[0])
        rows = []
        if tested and not reached:
            rows.append((pos_map, np.asarray(action_map, dtype=np.float32), next_pos_map, goal_map,
                         self.penalty, 1.0))
        hindsight = np.asarray(action_map, dtype=np.float32) if reached else (next_pos_map - pos_map)
        rows.append((pos_map, hindsight, next_pos_map, goal_map, 0.0 if done else -1.0, float(done)))
        self._add_rows(map_id, rows)
        self._episode.append((map_id, pos_map, hindsight, next_pos_map,
                              np.asarray(next_pos_world, dtype=np.float64)))

    def _add_rows(self, map_id: int, rows: list[tuple]) -> None:
        if not rows:
            return
        p, a, n, g, r, d = (np.stack([np.asarray(x[i], dtype=np.float32) for x in rows]) for i in range(6))
        self.trans.add(map_id=np.full(len(rows), map_id, dtype=np.int32), pos=p, action=a, next_pos=n,
                       goal=g, reward=r, done=d)

    def close_episode(self, rng: np.random.Generator) -> int:
        """HER over the episode's hindsight-action transitions; returns the number of copies stored."""
        ep, self._episode = self._episode, []
        n = len(ep)
        if n == 0 or self.her_goals == 0:
            return 0
        j = _future_indices(n, self.her_goals, self.strategy, rng)
        next_w = np.stack([e[4] for e in ep])
        next_m = np.stack([e[3] for e in ep])
        t = np.repeat(np.arange(n), self.her_goals)
        jj = j.reshape(-1)
        reached = _reached(next_w[t], next_w[jj], self.threshold)
        self.trans.add(map_id=np.asarray([ep[i][0] for i in t], dtype=np.int32),
                       pos=np.stack([ep[i][1] for i in t]), action=np.stack([ep[i][2] for i in t]),
                       next_pos=next_m[t], goal=next_m[jj],
                       reward=reached.astype(np.float32) - 1.0, done=reached.astype(np.float32))
        return len(t)

    def sample(self, batch: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
        """A uniform batch: `maps` (M, *map_shape) the distinct occupancy maps it uses, `map_index` (B,)
        into them, `goal_cell` (B, nd) the goal's map cell (for the goal one-hot), and `pos`, `action`,
        `next_pos`, `goal` (map cells), `reward`, `done`. (map, goal cell) pairs repeat a lot within a
        batch; `pair_index`/`pairs` number the distinct ones so a learner can propagate once per pair."""
        rows = rng.integers(0, self.trans.size, batch)
        d = {k: v[rows] for k, v in self.trans.data.items()}
        ids, map_index = np.unique(d.pop("map_id"), return_inverse=True)
        goal_cell = np.clip(np.floor(d["goal"]).astype(np.int64), 0, np.asarray(self.map_shape) - 1)
        key = np.concatenate([map_index[:, None], goal_cell], axis=1)
        pairs, pair_index = np.unique(key, axis=0, return_inverse=True)
        d.update(maps=np.stack([self.maps[int(i)] for i in ids]), map_index=map_index.astype(np.int64),
                 goal_cell=goal_cell, pairs=pairs, pair_index=pair_index.reshape(-1).astype(np.int64))
        return d

    # ------------------------------------------------------------------ checkpoints
    def state(self) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
        t, m = self.trans.state("planner.trans")
        for mid, occ in self.maps.items():
            t[f"planner.map.{mid}"] = torch.from_numpy(occ.copy())
        return t, {"trans": m, "maps": sorted(self.maps)}

    def load_state(self, tensors: dict[str, torch.Tensor], meta: dict[str, Any]) -> None:
        self.trans.load_state("planner.trans", tensors, meta["trans"])
        self.maps, self._map_keys = {}, {}
        for mid in meta["maps"]:
            occ = tensors[f"planner.map.{mid}"].numpy().astype(np.float32)
            self.maps[int(mid)] = occ
            self._map_keys[occ.tobytes()] = int(mid)
        self._episode = []
