"""Shared helpers for the planning tests: small maze generators and an 8-connected BFS."""

from __future__ import annotations

from collections import deque
import itertools

import numpy as np
import pytest
import torch




def dfs_maze(rng: np.random.Generator, cells: int) -> np.ndarray:
    """A perfect maze on a (2*cells+1)^2 grid (True = free), carved by randomised depth-first search."""
    n = 2 * cells + 1
    free = np.zeros((n, n), bool)
    stack = [(0, 0)]
    seen = {(0, 0)}
    free[1, 1] = True
    while stack:
        i, j = stack[-1]
        nb = [(i + di, j + dj) for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1))
              if 0 <= i + di < cells and 0 <= j + dj < cells and (i + di, j + dj) not in seen]
        if not nb:
            stack.pop()
            continue
        a, b = nb[rng.integers(len(nb))]
        free[2 * a + 1, 2 * b + 1] = True
        free[i + a + 1, j + b + 1] = True
        seen.add((a, b))
        stack.append((a, b))
    return free


def random_grid(rng: np.random.Generator, shape, wall_prob: float = 0.3) -> np.ndarray:
    """Random obstacles (True = free); the goal's component is what the tests use."""
    return rng.random(shape) > wall_prob


def bfs8(free: np.ndarray, source) -> np.ndarray:
    """Hop distances over free cells with the 3^ndim - 1 neighbourhood (what 3x3 max pooling
    propagates along); -1 where unreachable or a wall."""
    dist = np.full(free.shape, -1, np.int64)
    dist[source] = 0
    q = deque([tuple(source)])
    offs = [o for o in itertools.product((-1, 0, 1), repeat=free.ndim) if any(o)]
    while q:
        p = q.popleft()
        for o in offs:
            r = tuple(a + b for a, b in zip(p, o))
            if all(0 <= x < s for x, s in zip(r, free.shape)) and free[r] and dist[r] < 0:
                dist[r] = dist[p] + 1
                q.append(r)
    return dist


def maps_of(free: np.ndarray, goal) -> np.ndarray:
    """(2, *S) float32 planner input: occupancy, goal one-hot."""
    g = np.zeros(free.shape, np.float32)
    g[tuple(goal)] = 1.0
    return np.stack([free.astype(np.float32), g])


def lanes(size: int = 200, lane: int = 38, wall: int = 2) -> np.ndarray:
    """A serpentine of wide lanes joined at alternate ends (True = free), fenced."""
    free = np.zeros((size, size), bool)
    free[1:-1, 1:-1] = True
    row, k = lane + 1, 0
    while row + wall < size - 1:
        free[row:row + wall, :] = False
        if k % 2 == 0:
            free[row:row + wall, size - 1 - lane // 2: size - 1] = True
        else:
            free[row:row + wall, 1: 1 + lane // 2] = True
        free[:, 0] = free[:, -1] = False
        row += wall + lane
        k += 1
    return free
