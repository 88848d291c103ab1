"""MVProp value propagation (SPEC §4), in the log (max-plus) domain, with a fast custom backward.

The authors' update (reference facts §3.1), with ``r = -(1 - goal)`` and a learned propagation map
``p = sigmoid(conv3(ReLU(conv3(grid))))``, is ``v <- max(v, r + p * (maxpool3(v) - r))`` repeated K times,
starting from ``v = r``. Writing ``u = 1 + v`` it is ``u <- max(u, p * maxpool3(u))`` away from the goal
and ``u = 1`` at the goal, so in the log domain ``w = log(1 + v)``::

    w_0 = 0 at the goal, -inf elsewhere;      w_t = max(w_{t-1}, log p + maxpool3(w_{t-1}))

``w`` is the best sum of ``log p`` over paths of at most t steps (8-connected in 2-D, 26 in 3-D, as the
3 x 3 (x 3) pooling is). ``exp(w) - 1`` is exactly the authors' ``v``, but ``w`` itself never saturates:
far from the goal it keeps ordering cells by (learned) distance, where float32 ``v`` rounds to -1
(reference facts §8, fault 6). ``log p`` comes straight from ``logsigmoid`` so it is never -inf.

Two implementations of the same function:

* :func:`propagate_reference` -- plain autograd, one map per sample, ``F.max_pool`` on ``(N, 1, *S)``
  tensors and ``torch.where`` for the update. This is the reference the fast version is tested and
  benchmarked against.
* :func:`propagate` -- :class:`MaxPlusPropagation`, a ``torch.autograd.Function`` whose forward runs
  without a graph, in chunks of maps small enough to stay in cache, on a channels-last ``(*S, n)`` layout
  (separable 3-wide ``amax`` over unfolded views), keeping the history of ``w``; a chunk stops at its
  fixed point. Its backward follows, from every cell that receives gradient, the single winning neighbour
  back in time (each ``w_t`` depends on exactly one ``w_{t-1}`` cell plus one ``log p`` term), so its cost
  is that of the cells the loss reads, not of the maps. :func:`propagate_at` is the same when only the
  values at a few given cells need a gradient (the TD loss reads one cell per sample);
  :func:`propagate_values` runs it without gradient and also estimates each map's number of steps,
  a ``hint`` for a later propagation of the same maps (chunks of maps that converge together stop
  together; the online planner after the target's in the learner).

Both are CPU code built from many small ops: ``torch.set_num_threads(1)`` suits them best whenever
anything else runs on the machine (two threads on a busy CPU made them ~10x slower here).

Tie rules (shared, so the gradients are identical): within the 3 x 3 (x 3) window the winner is the
*first* maximum in row-major window order (what ``F.max_pool2d/3d`` picks on CPU), and a cell is updated
only if the candidate is *strictly* larger than its current value (``torch.where(cand > w, cand, w)``).

``converge=True`` keeps iterating after K steps while any value still changes (at most one step per
map cell), so maps larger than K cells from the goal still get finite, ordered values everywhere.
"""

from __future__ import annotations

import itertools
import math
import threading

import torch
import torch.nn as nn
import torch.nn.functional as F

NEG_INF = float("-inf")


# ----------------------------------------------------------------------------- propagation map p
class PropagationNet(nn.Module):
    """``log p = logsigmoid(conv3(ReLU(conv3(occupancy))))``, 1 -> 1 channel, size-preserving padding.

    Initialisation follows the authors (reference facts §3.1): weights U(0, 0.5), PyTorch default biases.
    """

    def __init__(self, ndim: int = 2):
        super().__init__()
        if ndim not in (2, 3):
            raise ValueError(f"ndim must be 2 or 3, got {ndim}")
        conv = nn.Conv2d if ndim == 2 else nn.Conv3d
        self.ndim = ndim
        self.conv1 = conv(1, 1, 3, padding=1)
        self.conv2 = conv(1, 1, 3, padding=1)
        with torch.no_grad():
            self.conv1.weight.uniform_(0.0, 0.5)
            self.conv2.weight.uniform_(0.0, 0.5)

    @torch.no_grad()
    def set_prior(self, p_free: float = 0.8, p_wall: float = 1e-3) -> "PropagationNet":
        """Set the weights so that ``p`` is exactly ``p_free`` on free and ``p_wall`` on wall cells.

        A known-good starting point (or a fixed, hand-set planner for tests and baselines).
        """
        logit = lambda p: math.log(p) - math.log1p(-p)
        for conv in (self.conv1, self.conv2):
            conv.weight.zero_()
        centre = (0, 0) + (1,) * self.ndim
        self.conv1.weight[centre] = 1.0
        self.conv1.bias.zero_()
        self.conv2.weight[centre] = logit(p_free) - logit(p_wall)
        self.conv2.bias.fill_(logit(p_wall))
        return self

    def forward(self, occupancy: torch.Tensor) -> torch.Tensor:
        """``occupancy`` (N, *S), 1 free / 0 wall -> ``log p`` (N, *S)."""
        h = F.relu(self._conv(self.conv1, occupancy))
        return F.logsigmoid(self._conv(self.conv2, h))

    def _conv(self, conv: nn.Module, x: torch.Tensor) -> torch.Tensor:
        # The same 1 -> 1 convolution, run as a depthwise convolution over a (1, N, *S) tensor: on CPU
        # that is ~20x faster than the (N, 1, *S) layout, and exactly equal.
        N = x.shape[0]
        fn = F.conv2d if self.ndim == 2 else F.conv3d
        weight = conv.weight.expand(N, *conv.weight.shape[1:])
        return fn(x.unsqueeze(0), weight, conv.bias.expand(N), padding=1, groups=N)[0]


def initial_values(goal: torch.Tensor) -> torch.Tensor:
    """``w_0``: 0 at the goal cell(s) (goal one-hot > 0.5), -inf elsewhere."""
    # float arithmetic only (1 -> +inf -> 0, 0 -> -inf): several times faster than a boolean mask
    w0 = torch.gt(goal, 0.5, out=torch.empty(goal.shape, dtype=torch.float32))
    return w0.sub_(0.5).mul_(float("inf")).clamp_(max=0.0)


# ----------------------------------------------------------------------------- reference (autograd)
def propagate_reference(logp: torch.Tensor, goal: torch.Tensor, iterations: int) -> torch.Tensor:
    """Plain-autograd max-plus propagation: ``logp``, ``goal`` (N, *S) -> ``w`` (N, *S).

    Exactly ``iterations`` steps (use :func:`count_iterations` to match a ``converge=True`` run).
    """
    ndim = logp.dim() - 1
    pool = F.max_pool2d if ndim == 2 else F.max_pool3d
    w = initial_values(goal)
    lp = logp.unsqueeze(1)
    w = w.unsqueeze(1)
    for _ in range(iterations):
        cand = lp + pool(w, 3, 1, 1)
        w = torch.where(cand > w, cand, w)
    return w.squeeze(1)


def propagate_linear_reference(p: torch.Tensor, goal: torch.Tensor, iterations: int) -> torch.Tensor:
    """The authors' linear-domain MVProp (``v`` in [-1, 0]); saturates in float32. For comparison only."""
    ndim = p.dim() - 1
    pool = F.max_pool2d if ndim == 2 else F.max_pool3d
    r = -(1.0 - (goal > 0.5).float()).unsqueeze(1)
    pp = p.unsqueeze(1)
    v = r
    for _ in range(iterations):
        v = torch.maximum(v, r + pp * (pool(v, 3, 1, 1) - r))
    return v.squeeze(1)


# ----------------------------------------------------------------------------- fast version
def _offsets(ndim: int) -> list[tuple[int, ...]]:
    """Window offsets in row-major order (the order max pooling scans, so first-max ties agree)."""
    return list(itertools.product((-1, 0, 1), repeat=ndim))


class _Workspace:
    """A small pool of padded history buffers, reused between calls (large fresh allocations page-fault).

    A buffer is taken by a forward and given back by its backward; one whose backward never runs is
    simply freed. Buffers keep their -inf border, only the interior is ever written.
    """

    def __init__(self, max_bytes: int = 768 << 20):
        self.max_bytes = max_bytes
        self.free: list[torch.Tensor] = []
        self.lock = threading.Lock()

    def take(self, shape: tuple[int, ...]) -> torch.Tensor:
        with self.lock:
            for i, buf in enumerate(self.free):
                if tuple(buf.shape) == shape:
                    return self.free.pop(i)
        return torch.full(shape, NEG_INF, dtype=torch.float32)

    def give(self, buf: torch.Tensor) -> None:
        with self.lock:
            self.free.append(buf)
            total = sum(b.numel() * 4 for b in self.free)
            while self.free and total > self.max_bytes:
                total -= self.free.pop(0).numel() * 4


_WORKSPACE = _Workspace()
_CHUNK = 36  # history steps per buffer (K = 35 -> one buffer)


def _scratch(shape: tuple[int, ...], ndim: int) -> list[torch.Tensor]:
    """Buffers for the separable pooling: after axis k, axes <= k are unpadded."""
    bufs = []
    s = list(shape)
    for ax in range(ndim):
        s[ax] -= 2
        bufs.append(torch.empty(s, dtype=torch.float32))
    return bufs


_CHECK_FROM = 12  # look for a fixed point every 2nd step from here (maps converge in ~15-30 steps)
_HINT_MARGIN = 4  # with step hints, a chunk looks for its fixed point from 4 steps before its largest
_CHUNK_FLOATS = 100_000  # one chunk's padded map stack: ~400 KB, so a step's working set stays in L2


def _chunking(N: int, P: int) -> tuple[int, int]:
    """(number of chunks C, maps per chunk n) with C * n >= N."""
    most = max(1, min(N, _CHUNK_FLOATS // P))
    C = -(-N // most)
    return C, -(-N // C)


class _History:
    """Padded per-step values, ``view(t)`` is (C, *(S+2), n) holding ``w_t`` (for the backward)."""

    def __init__(self, shape: tuple[int, ...]):
        self.shape = shape
        self.blocks: list[torch.Tensor] = []

    def view(self, t: int) -> torch.Tensor:
        while t // _CHUNK >= len(self.blocks):
            self.blocks.append(_WORKSPACE.take((_CHUNK,) + self.shape))
        return self.blocks[t // _CHUNK][t % _CHUNK]

    def release(self) -> None:
        for b in self.blocks:
            _WORKSPACE.give(b)
        self.blocks = []


def _forward_values(logp: torch.Tensor, goal: torch.Tensor, iterations: int, converge: bool,
                    max_iterations: int | None, keep_history: bool, hint: torch.Tensor | None = None,
                    estimate: bool = False):
    """Run the propagation chunk by chunk (each chunk runs all its steps while it sits in cache).

    Returns ``(w (N, *S), history or None, steps per chunk (C,) list, n per chunk, estimate, order)``. A
    chunk stops at a fixed point (``w_t == w_{t-1}``): every later step would keep every cell, so
    stopping changes neither the values nor the gradients.

    ``hint`` (N,): about how many steps each map needs (an earlier run's ``estimate`` for the same
    maps, e.g. the target planner's for the online planner's). The maps are then propagated in that
    order (a chunk runs as many steps as its slowest map, so maps that converge together are best
    neighbours; position ``c * n + j`` of ``order`` is map ``j`` of chunk ``c``), and a chunk looks for
    its fixed point only from a few steps before its largest hint. Neither changes any value.
    ``estimate=True`` also returns, per map (N,), about the step at which it stopped changing (the
    first check at which the sum of its candidate values was the same as at the previous check), else
    ``None``; ``order`` is ``None`` for the identity.
    """
    ndim = logp.dim() - 1
    N = logp.shape[0]
    S = tuple(logp.shape[1:])
    padS = tuple(s + 2 for s in S)
    C, n = _chunking(N, math.prod(padS))
    lp_in = logp.detach().float()
    order, check_from = None, [_CHECK_FROM] * C
    if hint is not None:
        hint = hint.long()
        order = torch.argsort(hint, stable=True)
        top = hint[order].tolist()
        check_from = [max(_CHECK_FROM, top[min(N, c * n + n) - 1] - _HINT_MARGIN) for c in range(C)]
    inner = tuple(slice(1, -1) for _ in range(ndim))
    limit = max_iterations if max_iterations is not None else max(iterations, math.prod(S))
    total = max(iterations, limit) if converge else iterations
    bufs = _scratch(padS + (n,), ndim)
    lpc = torch.zeros(S + (n,), dtype=torch.float32)  # one chunk's log p, channels-last (padding maps: 0)
    w = torch.empty((N,) + S, dtype=torch.float32)
    hist = _History((C,) + padS + (n,)) if keep_history else None
    if not keep_history:
        ping = [torch.full(padS + (n,), NEG_INF), torch.full(padS + (n,), NEG_INF)]
    est = torch.empty((C, n), dtype=torch.long) if estimate else None
    # One step on one chunk, channels-last: the padded (*(S+2), n) buffer ``cur`` holds w_{t-1} with a
    # -inf border; the 3 x 3 (x 3) max is separable (one 3-wide ``amax`` over an unfolded view per
    # axis, into ``bufs``), then + log p, then the maximum with w_{t-1} goes into the interior of the
    # next buffer. A step is only ~4 array operations, so every view that can be made once is made
    # once: a buffer's views are (buffer, interior, unfolded along axis 0).
    amax, maximum, equal = torch.amax, torch.maximum, torch.equal
    later = [b.unfold(ax + 1, 3, 1) for ax, b in enumerate(bufs[:-1])]  # pooling passes after the first
    last = bufs[-1]
    if not keep_history:
        ping_views = [(b, b[inner], b.unfold(0, 3, 1)) for b in ping]
    steps = []
    for c in range(C):
        k = min(n, N - c * n)
        rows = order[c * n:c * n + k] if order is not None else slice(c * n, c * n + k)
        if keep_history:
            def views(t, c=c):
                b = hist.view(t)[c]
                return b, b[inner], b.unfold(0, 3, 1)
        else:
            def views(t):
                return ping_views[t % 2]
        cur, cur_inner, cur_unf = views(0)
        lpc[..., :k] = lp_in[rows].movedim(0, -1)
        cur_inner[..., :k] = initial_values(goal[rows]).movedim(0, -1)
        if k < n:
            lpc[..., k:] = 0.0
            cur_inner[..., k:] = NEG_INF
        t = 0
        start = check_from[c]
        if estimate:
            sums, at = [], []
        while t < total:
            nxt, nxt_inner, nxt_unf = views(t + 1)
            amax(cur_unf, dim=-1, out=bufs[0])
            for ax in range(1, ndim):
                amax(later[ax - 1], dim=-1, out=bufs[ax])
            last.add_(lpc)
            maximum(cur_inner, last, out=nxt_inner)
            t += 1
            # whole padded buffers (contiguous; equal -inf borders) compare fastest
            if t >= iterations or (t >= start and t % 2 == 0):
                if equal(nxt, cur):
                    cur, cur_inner = nxt, nxt_inner
                    break
                if estimate:  # a hint only: sums of the candidate values (contiguous, cheap)
                    sums.append(last.view(-1, n).sum(0))
                    at.append(t)
            cur, cur_inner, cur_unf = nxt, nxt_inner, nxt_unf
        vals = cur_inner[..., :k].movedim(-1, 0)
        if order is not None:
            w.index_copy_(0, rows, vals)
        else:
            w[rows] = vals
        steps.append(t)
        if estimate:  # the first check whose sums are finite and equal to the previous check's
            est[c] = t
            if len(sums) > 1:
                sm = torch.stack(sums)
                same = (sm[1:] == sm[:-1]) & torch.isfinite(sm[1:])
                first = same.to(torch.uint8).argmax(dim=0)
                found = same.any(dim=0)
                est[c][found] = torch.tensor(at[1:])[first[found]]
    if estimate:
        est = est.view(-1)[:N]
        if order is not None:
            est = torch.empty_like(est).index_copy_(0, order, est)
        else:
            est = est.clone()
    return w, hist, steps, n, est, order


def count_iterations(logp: torch.Tensor, goal: torch.Tensor, iterations: int, converge: bool = True,
                     max_iterations: int | None = None) -> int:
    """The number of steps :func:`propagate` takes with these arguments (for matching the reference)."""
    with torch.no_grad():
        return max(_forward_values(logp, goal, iterations, converge, max_iterations, keep_history=False)[2])


class MaxPlusPropagation(torch.autograd.Function):
    """``w = propagate(logp)``; gradient with respect to ``logp`` only (``goal`` is data)."""

    @staticmethod
    def forward(ctx, logp, goal, iterations, converge, max_iterations, hint=None):
        with torch.no_grad():
            w, hist, steps, n, _, order = _forward_values(logp, goal, iterations, converge, max_iterations,
                                                          keep_history=ctx.needs_input_grad[0], hint=hint)
        ctx.hist, ctx.steps, ctx.n, ctx.order = hist, steps, n, order
        ctx.save_for_backward(logp, w)
        return w

    @staticmethod
    def backward(ctx, grad_w):
        logp, w = ctx.saved_tensors
        hist, ctx.hist = ctx.hist, None
        try:
            N = logp.shape[0]
            g = grad_w.reshape(N, -1)
            nz = torch.nonzero(g)
            grad = _trace_back(hist, logp.detach(), w, nz[:, 0], nz[:, 1], g[nz[:, 0], nz[:, 1]],
                               ctx.steps, ctx.n, ctx.order)
        finally:
            hist.release()
        return grad, None, None, None, None, None


class MaxPlusPropagationAt(torch.autograd.Function):
    """``(w, w.view(-1)[at])`` with the gradient through the second only (see :func:`propagate_at`)."""

    @staticmethod
    def forward(ctx, logp, goal, at, iterations, converge, max_iterations, hint=None):
        with torch.no_grad():
            w, hist, steps, n, _, order = _forward_values(logp, goal, iterations, converge, max_iterations,
                                                          keep_history=ctx.needs_input_grad[0], hint=hint)
        ctx.hist, ctx.steps, ctx.n, ctx.order = hist, steps, n, order
        ctx.save_for_backward(logp, w, at)
        ctx.mark_non_differentiable(w)
        return w, w.view(-1)[at]

    @staticmethod
    def backward(ctx, _grad_w, grad_at):
        logp, w, at = ctx.saved_tensors
        hist, ctx.hist = ctx.hist, None
        try:
            M = w[0].numel()
            keep = (grad_at != 0).nonzero().squeeze(1)
            grad = _trace_back(hist, logp.detach(), w, at[keep] // M, at[keep] % M, grad_at[keep],
                               ctx.steps, ctx.n, ctx.order)
        finally:
            hist.release()
        return grad, None, None, None, None, None, None


def _trace_back(hist: _History, logp, w, n_idx, cell, val, steps: list[int], n: int,
                order: torch.Tensor | None = None):
    """``d loss / d logp`` for upstream gradients ``val`` at the cells ``(n_idx, cell)`` (map, flat
    cell; repeats add up): each is followed back along its single winning path.

    Flat indices into one step's history ``(C, *(S+2), n)``: ``q = (c * P + padded_pos) * n + j`` for
    the map at position ``c * n + j`` of the propagation ``order``. Going back from step ``t`` to
    ``t - 1``, a path at ``q`` (value ``w_t(q)``, known) moves to the first maximum of the 3 x 3 (x 3)
    window of ``w_{t-1}`` around it iff the cell was updated at step ``t``, i.e. iff
    ``w_t(q) != w_{t-1}(q)`` (an update strictly increases the value, no update keeps it), and the
    update's ``log p`` term is that of ``q``. A path first moves at the step ``u`` where its start
    cell got its final value (values only grow: found by bisection in the history, when it is one
    block), so paths are sorted by ``u`` and at step ``t`` only those with ``u >= t`` are followed.
    The visited cells are mapped back to ``logp``'s layout once, at the end.
    """
    N = logp.shape[0]
    S = tuple(logp.shape[1:])
    ndim = len(S)
    M = math.prod(S)
    if n_idx.numel() == 0 or max(steps) == 0:
        return torch.zeros_like(logp)
    val = val.float()
    cur = w.reshape(N, M)[n_idx, cell]                               # final values at the start cells
    padS = tuple(s + 2 for s in S)
    P = math.prod(padS)
    pstride = [1] * ndim
    for ax in range(ndim - 2, -1, -1):
        pstride[ax] = pstride[ax + 1] * padS[ax + 1]
    ppos = torch.zeros_like(cell)
    rem = cell
    for ax in range(ndim - 1, -1, -1):
        ppos = ppos + (rem % S[ax] + 1) * pstride[ax]
        rem = rem // S[ax]
    if order is not None:
        rank = torch.empty_like(order)
        rank[order] = torch.arange(N)
        pos = rank[n_idx]
    else:
        pos = n_idx
    chunk, j = pos // n, pos % n
    q = (chunk * P + ppos) * n + j
    T, Q = max(steps), q.numel()
    first = torch.tensor(steps)[chunk]                               # the last step each path's chunk ran
    if T < _CHUNK:  # one history block: bisect for the step at which each start cell became final
        flat, L = hist.blocks[0].view(-1), hist.blocks[0][0].numel()
        lo = torch.zeros_like(first)
        for _ in range(max(1, int(T).bit_length())):
            mid = (lo + first) // 2
            final = flat[mid * L + q] == cur
            first = torch.where(final, mid, first)
            lo = torch.where(final, lo, mid + 1)
    srt = torch.argsort(first, descending=True, stable=True)
    q, val, cur = q[srt], val[srt], cur[srt]
    # active[t]: how many paths (a prefix) have started moving by step t (going back)
    active = torch.searchsorted(-first[srt], -torch.arange(T + 1), right=True).tolist()
    offs = _offsets(ndim)
    off_q = torch.tensor([sum(o * st for o, st in zip(off, pstride)) * n for off in offs])
    off_col = off_q.unsqueeze(1)
    where = torch.empty((T, Q), dtype=torch.long)   # the cell of each path before each step
    moved = torch.zeros((T, Q), dtype=torch.bool)
    for t in range(T, 0, -1):
        k = active[t]
        if k == 0:
            continue
        qk, ck = q[:k], cur[:k]
        hv = hist.view(t - 1).view(-1)
        upd = ck != hv[qk]
        where[t - 1, :k] = qk
        moved[t - 1, :k] = upd
        mv = upd.nonzero().squeeze(1)                               # the paths that move
        if mv.numel():
            qm = qk[mv]
            mx, arg = hv[off_col + qm].max(dim=0)                   # w_{t-1} around q: first max
            qk[mv] = qm + off_q[arg]
            ck[mv] = mx                                             # w_{t-1} at the new position
    # the cells where a path moved, history index -> logp index (map, cell)
    weight = val.expand(T, Q)[moved]
    where = where[moved]
    jj = where % n
    rest = where // n
    pp = rest % P
    pos = (rest // P) * n + jj
    maps = order[pos] if order is not None else pos
    cell = torch.zeros_like(pp)
    for ax in range(ndim):
        cell = cell * S[ax] + (pp // pstride[ax]) % padS[ax] - 1
    grad = torch.zeros(N * M, dtype=torch.float32)
    grad.index_add_(0, maps * M + cell, weight)
    return grad.view_as(logp).to(logp.dtype)


def propagate(logp: torch.Tensor, goal: torch.Tensor, iterations: int = 35, converge: bool = False,
              max_iterations: int | None = None, hint: torch.Tensor | None = None) -> torch.Tensor:
    """Fast max-plus propagation: ``logp``, ``goal`` (N, *S) -> ``w`` (N, *S) (log of 1 + value).

    Differentiable with respect to ``logp``. ``converge`` keeps stepping after ``iterations`` until
    nothing changes (bounded by ``max_iterations``, default the number of cells). ``hint`` (N,): about
    how many steps each map needs, e.g. :func:`propagate_values`'s estimate for the same maps (a speed
    hint, see :func:`_forward_values`; no value changes).
    """
    return MaxPlusPropagation.apply(logp, goal, int(iterations), bool(converge), max_iterations, hint)


def propagate_at(logp: torch.Tensor, goal: torch.Tensor, at: torch.Tensor, iterations: int = 35,
                 converge: bool = False, max_iterations: int | None = None,
                 hint: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """:func:`propagate` when only a few values need a gradient: ``(w, w.view(-1)[at])``, ``w``
    (N, *S) without gradient and the values at the flat indices ``at`` (B,) with it (the backward then
    starts from those cells, with no dense gradient of ``w`` to scan)."""
    return MaxPlusPropagationAt.apply(logp, goal, at.long(), int(iterations), bool(converge), max_iterations, hint)


@torch.no_grad()
def propagate_values(logp: torch.Tensor, goal: torch.Tensor, iterations: int = 35, converge: bool = False,
                     max_iterations: int | None = None, hint: torch.Tensor | None = None):
    """:func:`propagate` without gradient, also returning per map (N,) about the step at which its
    values stopped changing: the ``hint`` for a later propagation of the same maps (e.g. the online
    planner's after the target's)."""
    w, _, _, _, est, _ = _forward_values(logp, goal, int(iterations), bool(converge), max_iterations,
                                         keep_history=False, hint=hint, estimate=True)
    return w, est
