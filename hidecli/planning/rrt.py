"""HiDe-RRT (SPEC §4 ablation): a sampling-based planner in place of the learned one.

For each sample it plans, on the occupancy grid, a collision-free path from the agent's position to the
goal cell's centre with RRT, shortcuts it, and returns the point ``step`` map cells along the path
(2 by default, about where the learned planner puts its subgoals: reference facts §3.2), or the goal
if the path is shorter. Like :class:`~hidecli.planning.planner.Planner` it returns that waypoint
relative to the agent (or absolute with ``relative=False``), in map cells. It replans at every call.

Backends: ``"ompl"`` (OMPL's ``RRT`` through its Python bindings, ``pip install ompl``; the project's
``rrt`` extra) or ``"numpy"`` (a small RRT written here, used when OMPL is not importable);
``"auto"`` picks OMPL when available. The numpy backend is reproducible with ``rng``; OMPL's global
random generator can only be seeded once per process, before its first use (the first call seeds it
from ``rng`` when one is given).

Validity: a point is valid when it lies in the map and every cell within ``clearance`` (per axis) of it
is free; segments are checked every ``resolution`` cells. If the agent itself is closer than
``clearance`` to a wall, that plan uses no clearance. When no path is found within the budget, the
waypoint is the agent's own cell centre (stay), never a wall.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from hidecli.errors import HideError, refuse_unknown_fields

BACKENDS = ("auto", "ompl", "numpy")


def ompl_available() -> bool:
    try:
        import ompl.base  # noqa: F401
        import ompl.geometric  # noqa: F401
    except Exception:
        return False
    return True


@dataclass
class RRTConfig:
    """Settings of the RRT planner."""

    ndim: int = 2
    """Map dimension: 2 or 3."""
    step: float = 2.0
    """Distance along the path (map cells) of the returned waypoint."""
    relative: bool = True
    """Waypoints relative to the agent (as HiDe) or absolute."""
    horizon: int = 40
    """H, for interface compatibility with the learned planner."""
    backend: str = "auto"
    """'ompl', 'numpy' or 'auto' (OMPL when importable)."""
    extend: float = 1.0
    """RRT step (range), map cells."""
    goal_bias: float = 0.05
    """Probability of sampling the goal."""
    clearance: float = 0.2
    """Minimum distance (per axis, cells) a path keeps from walls."""
    resolution: float = 0.1
    """Collision-checking resolution along segments, map cells."""
    time_limit: float = 0.5
    """Seconds per plan (OMPL backend)."""
    max_samples: int = 20000
    """Samples per plan (numpy backend)."""
    simplify: bool = True
    """Shortcut the path before walking along it."""

    def __post_init__(self):
        if self.ndim not in (2, 3):
            raise HideError(f"rrt config: ndim must be 2 or 3, got {self.ndim!r}")
        if self.backend not in BACKENDS:
            raise HideError(f"rrt config: backend must be one of {', '.join(BACKENDS)}, got {self.backend!r}")
        if not self.step > 0:
            raise HideError(f"rrt config: step must be > 0, got {self.step!r}")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "RRTConfig":
        refuse_unknown_fields(cls, d, "rrt config: unknown field(s)")
        return cls(**d)


class _Grid:
    """Validity checks on one occupancy grid (continuous map coordinates, index order)."""

    def __init__(self, free: np.ndarray, clearance: float, resolution: float):
        self.free = free
        self.shape = np.array(free.shape, dtype=np.float64)
        self.c = float(clearance)
        self.res = float(resolution)
        corners = np.array(np.meshgrid(*[[-1.0, 1.0]] * free.ndim, indexing="ij")).reshape(free.ndim, -1).T
        self.corners = corners * self.c

    def valid(self, x: np.ndarray) -> bool:
        return bool(self.valid_many(np.asarray(x, dtype=np.float64)[None])[0])

    def valid_many(self, pts: np.ndarray) -> np.ndarray:
        """(P, ndim) -> (P,) bool."""
        inside = np.all((pts >= 0) & (pts < self.shape), axis=1)
        probe = pts[:, None, :] + self.corners[None] if self.c > 0 else pts[:, None, :]
        cells = np.floor(probe).astype(np.int64)
        ok_bounds = np.all((cells >= 0) & (cells < self.shape.astype(np.int64)), axis=2)
        cells = np.clip(cells, 0, self.shape.astype(np.int64) - 1)
        fr = self.free[tuple(cells[..., a] for a in range(cells.shape[-1]))] & ok_bounds
        return inside & fr.all(axis=1)

    def segment(self, a: np.ndarray, b: np.ndarray) -> bool:
        n = max(2, int(np.ceil(np.linalg.norm(b - a) / self.res)) + 1)
        t = np.linspace(0.0, 1.0, n)[:, None]
        return bool(self.valid_many(a[None] + t * (b - a)[None]).all())


def _rrt_numpy(grid: _Grid, start: np.ndarray, goal: np.ndarray, cfg: RRTConfig,
               rng: np.random.Generator) -> list[np.ndarray] | None:
    nodes = np.empty((cfg.max_samples + 2, start.size))
    parent = np.empty(cfg.max_samples + 2, dtype=np.int64)
    nodes[0], parent[0], n = start, -1, 1
    if np.linalg.norm(goal - start) <= cfg.extend and grid.segment(start, goal):
        return [start, goal]
    for _ in range(cfg.max_samples):
        x = goal if rng.random() < cfg.goal_bias else rng.random(start.size) * grid.shape
        near = int(np.argmin(((nodes[:n] - x) ** 2).sum(1)))
        d = x - nodes[near]
        dist = float(np.linalg.norm(d))
        if dist == 0:
            continue
        new = nodes[near] + d * min(1.0, cfg.extend / dist)
        if not grid.segment(nodes[near], new):
            continue
        nodes[n], parent[n] = new, near
        n += 1
        if np.linalg.norm(goal - new) <= cfg.extend and grid.segment(new, goal):
            nodes[n], parent[n] = goal, n - 1
            path, i = [], n
            while i >= 0:
                path.append(nodes[i].copy())
                i = parent[i]
            return path[::-1]
    return None


def _shortcut(grid: _Grid, path: list[np.ndarray]) -> list[np.ndarray]:
    """Greedy shortcutting: from each kept point jump to the farthest point in straight sight."""
    out, i = [path[0]], 0
    while i < len(path) - 1:
        j = len(path) - 1
        while j > i + 1 and not grid.segment(path[i], path[j]):
            j -= 1
        out.append(path[j])
        i = j
    return out


_OMPL_SEEDED = False


def _rrt_ompl(grid: _Grid, start: np.ndarray, goal: np.ndarray, cfg: RRTConfig,
              rng: np.random.Generator | None) -> list[np.ndarray] | None:
    global _OMPL_SEEDED
    from ompl import base as ob, geometric as og, util as ou

    ou.setLogLevel(ou.LOG_ERROR)
    if rng is not None and not _OMPL_SEEDED:
        ou.RNG.setSeed(int(rng.integers(1, 2**31 - 1)))
    _OMPL_SEEDED = True
    nd = start.size
    space = ob.RealVectorStateSpace(nd)
    bounds = ob.RealVectorBounds(nd)
    bounds.setLow(0.0)
    for a in range(nd):
        bounds.setHigh(a, float(grid.shape[a]))
    space.setBounds(bounds)
    ss = og.SimpleSetup(space)
    ss.setStateValidityChecker(lambda s: grid.valid(np.array([s[a] for a in range(nd)])))
    st, gl = space.allocState(), space.allocState()
    for a in range(nd):
        st[a], gl[a] = float(start[a]), float(goal[a])
    ss.setStartAndGoalStates(st, gl, 1e-6)
    si = ss.getSpaceInformation()
    si.setStateValidityCheckingResolution(cfg.resolution / space.getMaximumExtent())
    planner = og.RRT(si)
    planner.setRange(cfg.extend)
    planner.setGoalBias(cfg.goal_bias)
    ss.setPlanner(planner)
    solved = ss.solve(cfg.time_limit)
    if not solved or not ss.haveExactSolutionPath():
        return None
    path = ss.getSolutionPath()
    return [np.array([path.getState(i)[a] for a in range(nd)]) for i in range(path.getStateCount())]


def walk(path: list[np.ndarray], step: float) -> np.ndarray:
    """The point at arc length ``step`` along a polyline (its end if shorter)."""
    left = step
    for a, b in zip(path[:-1], path[1:]):
        seg = float(np.linalg.norm(b - a))
        if seg >= left:
            return a + (b - a) * (left / seg if seg > 0 else 0.0)
        left -= seg
    return path[-1].copy()


class RRTPlanner:
    """Plans with RRT on the map; the same ``act`` interface as the learned planner."""

    def __init__(self, config: RRTConfig | None = None, **overrides):
        if config is None:
            config = RRTConfig(**overrides)
        elif overrides:
            config = RRTConfig(**{**config.to_dict(), **overrides})
        self.config = config
        backend = config.backend
        if backend == "auto":
            backend = "ompl" if ompl_available() else "numpy"
        elif backend == "ompl" and not ompl_available():
            raise HideError("rrt: backend 'ompl' needs OMPL's Python bindings (pip install ompl)")
        self.backend = backend

    def path(self, free: np.ndarray, start: np.ndarray, goal: np.ndarray,
             rng: np.random.Generator | None = None) -> list[np.ndarray] | None:
        """A collision-free (shortcut) path from ``start`` to ``goal`` or None."""
        cfg = self.config
        grid = _Grid(free, cfg.clearance, cfg.resolution)
        if not grid.valid(start):
            grid = _Grid(free, 0.0, cfg.resolution)
            if not grid.valid(start):
                return None
        if self.backend == "ompl":
            path = _rrt_ompl(grid, start, goal, cfg, rng)
        else:
            path = _rrt_numpy(grid, start, goal, cfg, rng if rng is not None else np.random.default_rng())
        if path is not None and cfg.simplify:
            path = _shortcut(grid, path)
        return path

    def act(self, maps, agent, explore_noise: float = 0.0, rng: np.random.Generator | None = None,
            random_prob: float = 0.0) -> np.ndarray:
        """Waypoints for a batch (or one unbatched map/position): (B, ndim) float64, map cells."""
        maps = maps.numpy() if torch.is_tensor(maps) else np.asarray(maps)
        agent = agent.numpy() if torch.is_tensor(agent) else np.asarray(agent)
        nd = self.config.ndim
        single = maps.ndim == nd + 1
        if single:
            maps, agent = maps[None], agent[None]
        agent = agent.astype(np.float64)
        out = np.empty_like(agent)
        shape = np.array(maps.shape[2:], dtype=np.float64)
        for b in range(maps.shape[0]):
            free = maps[b, 0] > 0.5
            goal = np.array(np.unravel_index(int(np.argmax(maps[b, 1])), free.shape), dtype=np.float64) + 0.5
            start = np.clip(agent[b], 0.0, shape - 1e-6)
            path = self.path(free, start, goal, rng)
            if path is None:
                out[b] = np.floor(start) + 0.5
            else:
                out[b] = walk(path, self.config.step)
        if explore_noise > 0 or random_prob > 0:
            rng = rng if rng is not None else np.random.default_rng()
            if explore_noise > 0:
                out = out + rng.normal(size=out.shape) * explore_noise * shape / 2
            if random_prob > 0:
                pick = rng.random(out.shape[0]) < random_prob
                out[pick] = rng.random((int(pick.sum()), nd)) * shape
            out = np.clip(out, 0.0, shape - 1e-6)
        if self.config.relative:
            out = out - agent
        return out[0] if single else out
