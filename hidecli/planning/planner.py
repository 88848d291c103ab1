"""The HiDe planning policy (SPEC §4): MVProp values, an attention window, the arg-max subgoal.

Inputs (map coordinates, docs/ARCHITECTURE.md): ``maps`` (B, C >= 2, *S) float, channel 0 occupancy
(1 free / 0 wall), channel 1 the goal one-hot (a channel 2 agent image, as in the environment's ``map``
observation, is ignored); ``agent`` (B, ndim), the continuous agent position in index order, cell
``(i, j)`` spanning ``[i, i+1) x [j, j+1)``.

Output of :meth:`Planner.act`: the centre of the chosen cell, relative to the agent (in map cells) or,
with ``relative=False`` (HiDe-A), absolute. The authors returned the cell's corner (reference facts §8,
fault 5); here it is always a centre, and always a free cell.

Subgoal choice: the arg-max of the log value ``w = log(1 + V)`` over the cells that are inside the window
*and* free (occupancy > 0.5). Ties go to the cell whose centre is nearest to the agent, then to the
lowest flat (row-major) index. If the window holds no free cell, the agent's own cell is chosen. Cells
the propagation has not reached (``-inf``) tie with each other, so a planner with no information stays
put instead of jumping to the map corner (fault 6).

Windows: ``"learned"`` (the Gaussian of :mod:`hidecli.planning.window`) or a fixed square of 3, 5 or 9
cells per side around the agent's cell (the paper's HiDe-3x3/5x5/9x9 ablations). Windows are computed on
a block of cells around the agent that provably holds every cell of the window (``window.Box``), so
their cost does not grow with the map.

Nothing depends on the map size: one planner runs on 24 x 24, on the 300 %-scaled maze and on 9 x 9.
With ``converge=True`` (default) the propagation goes on past K while any value changes, so values reach
agents more than K cells from the goal; ``converge=False`` is exactly the authors' K steps.

Typical use::

    planner = Planner(PlannerConfig(window="learned"))
    subgoal = planner.act(obs["map"], agent_position)          # (ndim,) or (B, ndim), map cells
    # saving: planner.state_dict() (plain tensors) + planner.config.to_dict()
    # loading: Planner(PlannerConfig.from_dict(d)).load_state_dict(tensors)
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
import torch
import torch.nn as nn

from hidecli.errors import HideError, refuse_unknown_fields
from hidecli.planning import mvprop
from hidecli.planning.window import (Box, WindowNet, correlations, distances2, log_mean_density, make_box,
                                     flat_index, score_at, square_mask, straight_through_mask, window_input,
                                     window_radii, window_scores)

WINDOWS = ("learned", "3", "5", "9")


@dataclass
class PlannerConfig:
    """Everything that defines a planner's shape and behaviour (saved with its weights)."""

    ndim: int = 2
    """Map dimension: 2 (mazes, arm) or 3 (reacher)."""
    K: int = 35
    """Value-propagation steps (appendix B.4.1)."""
    converge: bool = True
    """Keep propagating past K while values still change, so maps wider than K cells work."""
    window: str = "learned"
    """'learned' (Gaussian window) or '3' / '5' / '9' (fixed square window, the ablations)."""
    relative: bool = True
    """Subgoals relative to the agent (HiDe); False returns absolute cell centres (HiDe-A)."""
    horizon: int = 40
    """H: the subgoal horizon; Q = H * masked value, in [-H, 0]."""
    window_crop: int = 3
    """Side of the value-map crop the window network sees (0: the whole map). Planners saved before
    this default was 3 record their own (5)."""
    sigma_max: float = 2.0
    """Upper bound of the learned window's standard deviations, in map cells (window radius ~5 cells on 24 x 24)."""
    mask_temperature: float = 1.0
    """Temperature of the soft mask whose gradient the straight-through estimator uses."""

    def __post_init__(self):
        if self.ndim not in (2, 3):
            raise HideError(f"planner config: ndim must be 2 or 3, got {self.ndim!r}")
        self.window = str(self.window)
        if self.window not in WINDOWS:
            raise HideError(f"planner config: window must be one of {', '.join(WINDOWS)}, got {self.window!r}")
        if int(self.K) < 1:
            raise HideError(f"planner config: K must be >= 1, got {self.K!r}")
        if int(self.horizon) < 1:
            raise HideError(f"planner config: horizon must be >= 1, got {self.horizon!r}")
        if int(self.window_crop) < 0:
            raise HideError(f"planner config: window_crop must be >= 0, got {self.window_crop!r}")
        self.K, self.horizon, self.window_crop = int(self.K), int(self.horizon), int(self.window_crop)
        self.mask_temperature = float(self.mask_temperature)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "PlannerConfig":
        refuse_unknown_fields(cls, d, "planner config: unknown field(s)")
        return cls(**d)


class Plan(NamedTuple):
    """What :meth:`Planner.plan` computes (torch tensors, batch first)."""

    subgoal: torch.Tensor      # (B, ndim) relative (or absolute) cell centre, map cells
    cell: torch.Tensor         # (B, ndim) long, the chosen cell
    window: torch.Tensor       # (B, *S) bool, the window mask
    log_value: torch.Tensor    # (B, *S) w = log(1 + V)
    sigma: torch.Tensor | None  # (B, ndim) window scales (learned window only)
    rho: torch.Tensor | None    # (B, n_rho) window correlations (learned window only)


class WindowParams(NamedTuple):
    """What :meth:`Planner.window_params` computes: per sample, and per distinct (pair, cell) key."""

    sigma: torch.Tensor     # (B, ndim)
    corr: torch.Tensor      # (B, n_rho)
    keys: torch.Tensor      # (U,) sorted pair * cells + flat cell
    sigma_u: torch.Tensor   # (U, ndim)
    corr_u: torch.Tensor    # (U, n_rho)


class Window(NamedTuple):
    """A batch of windows on a block of cells around each agent (:class:`~hidecli.planning.window.Box`)."""

    box: Box
    mask: torch.Tensor            # (B, box cells) bool, the hard window
    scores: torch.Tensor | None   # (B, box cells) log density - log mean density (learned window)
    sigma: torch.Tensor | None    # (B, ndim)
    corr: torch.Tensor | None     # (B, n_rho) network outputs (see window.cholesky_factor)
    agent: torch.Tensor | None = None     # (B, ndim) the window centres (learned window)
    log_mean: torch.Tensor | None = None  # (B, 1) window.log_mean_density (learned window)
    params: WindowParams | None = None    # the network's outputs (learned window), for reuse


def unflatten(idx: torch.Tensor, shape: tuple[int, ...]) -> torch.Tensor:
    """Flat row-major indices (B,) -> cells (B, ndim)."""
    out = []
    for s in reversed(shape):
        out.append(idx % s)
        idx = idx // s
    return torch.stack(out[::-1], 1)


def agent_cells(agent: torch.Tensor, shape: tuple[int, ...]) -> torch.Tensor:
    """``floor(agent)`` clipped into the map, (B, ndim) long."""
    hi = torch.tensor(shape, dtype=torch.long) - 1
    return torch.minimum(torch.clamp(torch.floor(agent).long(), min=0), hi)


_HASH: dict[int, torch.Tensor] = {}


def unique_pairs(maps: torch.Tensor, pair=None) -> tuple[torch.Tensor, torch.Tensor]:
    """Distinct (occupancy, goal) pairs: ``reps`` (N,) indices into the batch and ``inverse`` (B,).

    ``pair`` (B,) integer ids from the caller (e.g. a replay buffer's episode and goal) skip the
    hashing; equal ids must mean equal maps and goals. Otherwise the two channels are hashed by a random
    projection and every group is checked for exact equality (falling back to an exact sort).
    """
    B = maps.shape[0]
    if pair is not None:
        ids = torch.as_tensor(np.asarray(pair) if not torch.is_tensor(pair) else pair).long().view(B)
        _, inverse = torch.unique(ids, return_inverse=True)
    else:
        rows = maps[:, :2].detach().float().reshape(B, -1)
        D = rows.shape[1]
        if D not in _HASH:
            _HASH[D] = torch.rand(D, 2, generator=torch.Generator().manual_seed(D)) + 0.5
        h = (rows @ _HASH[D]).contiguous().view(torch.int64).view(B)  # two float32 hashes as one key
        _, inverse = torch.unique(h, return_inverse=True)
        reps = _first_index(inverse, B)
        # every row equals its group's first row, bit for bit (compared as int64 words: fastest)
        words = rows.contiguous()
        words = words.view(torch.int64) if D % 2 == 0 else words.view(torch.int32)
        if reps.numel() < B and not torch.equal(words.index_select(0, reps[inverse]), words):
            # a collision: exact and slower
            arr = np.ascontiguousarray(rows.numpy())
            view = arr.view(np.dtype((np.void, arr.dtype.itemsize * D))).ravel()
            inverse = torch.from_numpy(np.unique(view, return_inverse=True)[1].reshape(-1)).long()
    return _first_index(inverse, B), inverse


def _first_index(inverse: torch.Tensor, B: int) -> torch.Tensor:
    N = int(inverse.max()) + 1 if B else 0
    return torch.full((N,), B, dtype=torch.long).scatter_reduce(0, inverse, torch.arange(B), "amin")


class Planner(nn.Module):
    """The learned HiDe planner. ``state_dict()`` holds plain tensors; the config goes alongside it."""

    def __init__(self, config: PlannerConfig | None = None, **overrides):
        super().__init__()
        if config is None:
            config = PlannerConfig(**overrides)
        elif overrides:
            config = PlannerConfig(**{**config.to_dict(), **overrides})
        self.config = config
        self.prop = mvprop.PropagationNet(config.ndim)
        self.window_net = WindowNet(config.ndim, config.window_crop, sigma_max=config.sigma_max) if config.window == "learned" else None

    # ------------------------------------------------------------------ pieces (used by the learner)
    def _split(self, maps: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        if maps.dim() != self.config.ndim + 2 or maps.shape[1] < 2:
            raise HideError(f"planner: maps must be (B, >=2, *S) with {self.config.ndim} spatial dims, "
                            f"got shape {tuple(maps.shape)}")
        return maps[:, 0].float(), maps[:, 1].float()

    def log_values(self, maps: torch.Tensor, pair=None, fast: bool = True, pairs=None, hint=None):
        """Log values per distinct pair: ``w`` (N, *S), ``inverse`` (B,) mapping samples to pairs.

        ``pair``: optional ids (see :func:`unique_pairs`); ``pairs``: an already computed
        ``unique_pairs`` result. ``fast=False`` is the plain-autograd reference: one propagation per
        sample, no de-duplication. ``hint`` (N,): about how many propagation steps each pair needs, a
        speed hint (see :func:`hidecli.planning.mvprop.propagate`) that changes no value.
        """
        occ, goal = self._split(maps)
        cfg = self.config
        if fast:
            reps, inverse = pairs if pairs is not None else unique_pairs(maps, pair)
            logp = self.prop(occ[reps])
            w = mvprop.propagate(logp, goal[reps], cfg.K, cfg.converge, hint=hint)
            return w, inverse
        logp = self.prop(occ)
        steps = mvprop.count_iterations(logp, goal, cfg.K, cfg.converge) if cfg.converge else cfg.K
        w = mvprop.propagate_reference(logp, goal, steps)
        return w, torch.arange(maps.shape[0])

    def values_at(self, pair_maps: torch.Tensor, at: torch.Tensor, hint=None):
        """The fast path's values when only a few need a gradient, from the maps of the distinct pairs
        ``pair_maps`` (N, C >= 2, *S): ``w`` (N, *S) without gradient, and ``w.view(-1)[at]`` with it
        (:func:`hidecli.planning.mvprop.propagate_at`; ``hint`` as for :meth:`log_values`)."""
        occ, goal = self._split(pair_maps)
        return mvprop.propagate_at(self.prop(occ), goal, at, self.config.K, self.config.converge, hint=hint)

    @torch.no_grad()
    def pair_values(self, pair_maps: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Log values ``w`` (R, *S) of the maps ``pair_maps`` (R, C >= 2, *S), one per distinct pair,
        without gradient, and about how many steps each took (R,)
        (:func:`hidecli.planning.mvprop.propagate_values`)."""
        occ, goal = self._split(pair_maps)
        return mvprop.propagate_values(self.prop(occ), goal, self.config.K, self.config.converge)

    def window_params(self, w_pairs: torch.Tensor, inverse: torch.Tensor, agent: torch.Tensor,
                      reuse: "WindowParams | None" = None) -> "WindowParams":
        """Learned window: ``sigma`` (B, ndim) and correlation outputs (B, n_rho) at these positions.

        The network's input depends only on the pair and the agent's *cell*, so it runs once per
        distinct (pair, cell): training batches repeat them a lot (the real ball batch of
        ``benchmarks/planner_update.py`` holds 286 among its 1024 states). ``reuse``: an earlier
        result on the same ``w_pairs`` (e.g. the TD loss's at s, for s'), whose rows are taken as
        they are (detached) instead of being computed again.
        """
        shape = tuple(w_pairs.shape[1:])
        cell = agent_cells(agent, shape)
        keys, rows = torch.unique(inverse * w_pairs[0].numel() + flat_index(cell, shape), return_inverse=True)
        first = _first_index(rows, rows.numel())
        ndim, n_rho = self.config.ndim, self.config.ndim * (self.config.ndim - 1) // 2
        sigma = agent.new_empty((keys.numel(), ndim))
        corr = agent.new_empty((keys.numel(), n_rho))
        todo = torch.ones(keys.numel(), dtype=torch.bool)
        if reuse is not None and reuse.keys.numel():
            at = torch.searchsorted(reuse.keys, keys).clamp(max=reuse.keys.numel() - 1)
            todo = reuse.keys[at] != keys
            done = ~todo
            sigma[done], corr[done] = reuse.sigma_u[at[done]].detach(), reuse.corr_u[at[done]].detach()
        if bool(todo.all()):
            sigma, corr = self.window_net(window_input(w_pairs, inverse[first], cell[first], self.config.window_crop))
        elif bool(todo.any()):
            idx = todo.nonzero().squeeze(1)
            s_new, c_new = self.window_net(window_input(w_pairs, inverse[first[idx]], cell[first[idx]],
                                                        self.config.window_crop))
            sigma, corr = sigma.index_put((idx,), s_new), corr.index_put((idx,), c_new)
        return WindowParams(sigma[rows], corr[rows], keys, sigma, corr)

    def window(self, w_pairs: torch.Tensor, inverse: torch.Tensor, agent: torch.Tensor,
               local: bool = True, cells: bool = True, reuse: Window | None = None) -> Window:
        """The window of each sample at ``agent`` (B, ndim), on a block of cells around the agent
        that holds every cell that can be in it (see :func:`~hidecli.planning.window.window_radii`); ``local=False``
        computes it on the whole map (the plain reference).

        A learned window's threshold (the mean density) is summed on a wider block than the one
        its cells are listed on. ``cells=False`` skips listing them (``box``, ``mask`` and ``scores``
        are ``None``) when only :meth:`mask_at` is needed, as in the TD loss. ``reuse``: an earlier
        learned window on the same ``w_pairs``, whose network outputs are reused where the (pair,
        cell) is the same (:meth:`window_params`).
        """
        shape = tuple(w_pairs.shape[1:])
        agent = agent.float()
        cell = agent_cells(agent, shape)
        whole = max(shape)
        if self.window_net is None:
            size = int(self.config.window)
            box = make_box(cell, shape, size // 2 if local else whole)
            return Window(box, square_mask(cell, box, size), None, None, None)
        params = self.window_params(w_pairs, inverse, agent, reuse.params if reuse is not None else None)
        sigma, corr = params.sigma, params.corr
        r_wide, r_tight = window_radii(agent, shape, sigma, corr) if local else (whole, whole)
        wide = make_box(cell, shape, r_wide)
        log_mean = log_mean_density(agent, shape, sigma, corr, wide)
        if not cells:
            return Window(None, None, None, sigma, corr, agent, log_mean, params)
        box = make_box(cell, shape, r_tight) if local else wide
        scores = window_scores(agent, shape, sigma, corr, box, log_mean)
        return Window(box, scores >= 0, scores, sigma, corr, agent, log_mean, params)

    def mask_at(self, win: Window, cell: torch.Tensor) -> torch.Tensor:
        """The window at global cells (B, ndim): (B,) float; straight-through (hard value, soft
        gradient of the exact score at the cell) for a learned window."""
        if win.sigma is None:
            idx, inside = win.box.local(cell)
            return (win.mask.gather(1, idx.unsqueeze(1)).squeeze(1) & inside).float()
        s = score_at(win.agent, cell, win.sigma, win.corr, win.log_mean)
        return straight_through_mask(s, self.config.mask_temperature)

    @staticmethod
    def select(w_pairs: torch.Tensor, free_pairs: torch.Tensor, inverse: torch.Tensor, win: Window,
               agent: torch.Tensor) -> torch.Tensor:
        """The greedy cell (B, ndim) long; see the module docstring for the tie and fallback rules.

        ``w_pairs``, ``free_pairs`` (N, *S): log values and occupancy per pair; ``inverse`` (B,).
        """
        # Float 0/1 masks and arithmetic throughout (boolean masks, torch.where and arg-reductions
        # are several times slower on CPU): the same choice as the rule above.
        box = win.box
        shape = tuple(w_pairs.shape[1:])
        agent = agent.float()
        idx = (inverse * w_pairs[0].numel() + box.base).unsqueeze(1) + box.offsets  # flat, in w_pairs
        w = torch.take(w_pairs.detach().contiguous(), idx)
        cand = torch.gt(torch.take(free_pairs.contiguous(), idx), 0.5, out=torch.empty(idx.shape))
        if win.scores is not None:  # the learned window's mask is scores >= 0
            cand.mul_(torch.ge(win.scores.detach(), 0.0, out=torch.empty(idx.shape)))
        else:
            cand.mul_(win.mask)
        none = cand.amax(dim=1) == 0
        if bool(none.any()):  # no free cell in the window: the agent's own cell
            own, _ = box.local(agent_cells(agent, shape))
            rows = none.nonzero().squeeze(1)
            cand[rows, own[rows]] = 1.0
        inf = float("inf")
        score = torch.minimum(w, (cand - 0.5) * inf)                 # -inf outside the candidates
        best = score.amax(dim=1, keepdim=True)
        tie = torch.eq(score, best, out=torch.empty(idx.shape)).mul_(cand)
        d2 = torch.maximum(distances2(agent, box), (0.5 - tie) * inf)  # +inf outside the ties
        K = idx.shape[1]
        if 2 * K >= 1 << 24:  # float indices would not be exact
            return box.origin + unflatten(d2.argmin(dim=1), box.size)
        # the first (lowest index) minimum, as argmin
        off = torch.ne(d2, d2.amin(dim=1, keepdim=True), out=torch.empty(idx.shape))
        first = torch.arange(K, dtype=torch.float32).add(off, alpha=float(K)).amin(dim=1)
        return box.origin + unflatten(first.long(), box.size)

    # ------------------------------------------------------------------ policy
    @torch.no_grad()
    def plan(self, maps, agent, pair=None, values=None) -> Plan:
        """Batched greedy planning on torch tensors (see :class:`Plan`).

        ``values``: an earlier ``log_values(...)`` result ``(w (N, *S), inverse (B,))`` for these maps
        (e.g. cached per episode: the values depend only on the map and goal), skipping propagation.
        """
        maps = torch.as_tensor(maps, dtype=torch.float32)
        agent = torch.as_tensor(agent, dtype=torch.float32)
        shape = tuple(maps.shape[2:])
        w, inverse = values if values is not None else self.log_values(maps, pair)
        free = maps.new_zeros((w.shape[0],) + shape)
        free[inverse] = maps[:, 0]
        win = self.window(w, inverse, agent)
        cell = self.select(w, free, inverse, win, agent)
        centre = cell.float() + 0.5
        subgoal = centre - agent if self.config.relative else centre
        rho = correlations(win.sigma, win.corr) if win.sigma is not None else None
        return Plan(subgoal, cell, win.box.scatter(win.mask, shape), w[inverse], win.sigma, rho)

    def act(self, maps, agent, explore_noise: float = 0.0, rng: np.random.Generator | None = None,
            random_prob: float = 0.0) -> np.ndarray:
        """Subgoals for a batch (or one unbatched map/position): (B, ndim) float64, map cells.

        ``explore_noise``: Gaussian noise with std ``explore_noise * S_i / 2`` per axis (the authors'
        ``noise * subgoal half-range``, 0.05 in SPEC §6); ``random_prob``: probability of a uniformly
        random point of the map instead. Noisy subgoals are clipped into the map.
        """
        maps_t = torch.as_tensor(np.asarray(maps) if not torch.is_tensor(maps) else maps, dtype=torch.float32)
        ag = (agent.detach().double().numpy() if torch.is_tensor(agent) else np.asarray(agent, np.float64))
        single = maps_t.dim() == self.config.ndim + 1
        if single:
            maps_t, ag = maps_t.unsqueeze(0), ag[None]
        shape = np.array(maps_t.shape[2:], dtype=np.float64)
        plan = self.plan(maps_t, torch.from_numpy(ag).float())
        if not (explore_noise > 0 or random_prob > 0):  # exactly Plan.subgoal
            out = plan.subgoal.double().numpy()
            return out[0] if single else out
        absolute = plan.cell.double().numpy() + 0.5
        rng = rng if rng is not None else np.random.default_rng()
        if explore_noise > 0:
            absolute = absolute + rng.normal(size=absolute.shape) * explore_noise * shape / 2
        if random_prob > 0:
            pick = rng.random(absolute.shape[0]) < random_prob
            absolute[pick] = rng.random((int(pick.sum()), absolute.shape[1])) * shape
        absolute = np.clip(absolute, 0.0, shape - 1e-6)
        out = absolute - ag if self.config.relative else absolute
        return out[0] if single else out
