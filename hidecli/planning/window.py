"""The attention window (SPEC §4): a Gaussian centred on the agent whose covariance a small CNN predicts.

Network (appendix B.4.1, made size-independent): the value map and the agent's one-hot image, cropped to
a ``crop``-cell cube around the agent's cell (0 = the whole map), go through three 32-channel 3 x 3 (x 3)
convolutions interleaved with 2 x 2 (x 2) max pooling (ceil mode, so any size works) and ReLU, then a
global max pooling, two fully connected layers of 64 with ReLU, and a linear head giving ``ndim`` scales
``sigma = softplus(.) + 0.01`` and ``ndim (ndim - 1) / 2`` correlation outputs (``tanh``).

* Value feature: ``tanh(w - w_agent)`` with ``w = log(1 + V)`` the log-domain value and ``w_agent`` the
  value of the agent's cell. It is the value map re-expressed relative to the agent, so it neither
  saturates nor changes meaning on big maps; cells outside the map count as -1. It is detached: the TD
  loss trains the window through the mask, not through its input.
* Crop: only the neighbourhood matters for a window a few cells wide, and the crop makes the network's
  cost independent of the map size (a full 24 x 24 map costs ~6x more per update). ``crop=0`` feeds the
  whole map (the paper's literal design; still any size thanks to the global pooling). The default is
  3 cells: cheaper than 5 and no worse on the HiDe-ball comparison in docs/ARCHITECTURE.md.
* Covariance: ``Sigma = D R D``, ``D = diag(sigma)``, with the correlation matrix built through its
  Cholesky factor ``R = L L^T`` (rows of ``L`` have unit norm; a C-vine / partial-correlation
  parameterisation). In 2-D that is exactly ``rho = tanh(o)``. In 3-D the outputs are ``rho_12``,
  ``rho_13`` (true correlations) and the partial correlation ``rho_23|1``, so ``Sigma`` is positive
  definite for any network output; all tanh outputs are clamped to +-0.99 to keep it well conditioned.
* Mask: cells whose density (at the cell centre) is at least the mean density over the map. The hard
  threshold has zero gradient, so :func:`straight_through_mask` uses the hard mask forward and the
  gradient of ``sigmoid((log pdf - log mean pdf) / temperature)`` backward.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import torch
import torch.nn as nn
import torch.nn.functional as F

RHO_MAX = 0.99


class WindowNet(nn.Module):
    """Predicts the Gaussian window's scales and correlations from a cropped value map."""

    def __init__(self, ndim: int = 2, crop: int = 3, channels: int = 32, hidden: int = 64,
                 sigma_max: float = 2.0):
        super().__init__()
        self.sigma_max = float(sigma_max)
        if ndim not in (2, 3):
            raise ValueError(f"ndim must be 2 or 3, got {ndim}")
        conv = nn.Conv2d if ndim == 2 else nn.Conv3d
        self.ndim = ndim
        self.crop = int(crop)
        self.conv1 = conv(2, channels, 3, padding=1)
        self.conv2 = conv(channels, channels, 3, padding=1)
        self.conv3 = conv(channels, channels, 3, padding=1)
        self.fc1 = nn.Linear(channels, hidden)
        self.fc2 = nn.Linear(hidden, hidden)
        self.n_rho = ndim * (ndim - 1) // 2
        self.head = nn.Linear(hidden, ndim + self.n_rho)
        with torch.no_grad():  # start near the authors' effective window: sigma ~ 0.7, rho ~ 0
            self.head.weight.mul_(0.1)
            self.head.bias.zero_()

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``x`` (B, 2, *C) -> ``sigma`` (B, ndim), ``corr`` (B, n_rho) in (-0.99, 0.99)."""
        pool = F.max_pool2d if self.ndim == 2 else F.max_pool3d
        h = x.contiguous(memory_format=torch.channels_last if self.ndim == 2 else torch.channels_last_3d)
        h = pool(self.conv1(h), 2, ceil_mode=True).relu_()
        h = pool(_conv(self.conv2, h), 2, ceil_mode=True).relu_()
        if h[0, 0].numel() <= DENSE_CELLS:  # small crops: a 1- to 2 x 2 (x 2)-cell image here
            h = _dense_conv(self.conv3, h).amax(dim=1)
        else:
            h = self.conv3(h).flatten(2).amax(dim=2)
        h = F.relu(self.fc2(F.relu(self.fc1(h))))
        out = self.head(h)
        # Bounded, smooth: sigma in (0.01, sigma_max + 0.01), about 0.7 at initialisation. Unbounded
        # (softplus) windows only ever grow under the TD loss (every hindsight action lies inside), until
        # the window covers the map and the arg-max jumps to the goal behind a wall.
        sigma = self.sigma_max * torch.sigmoid(out[:, : self.ndim] + _sigma_init_logit(self.sigma_max)) + 0.01
        corr = torch.tanh(out[:, self.ndim:]).clamp(-RHO_MAX, RHO_MAX)
        return sigma, corr


DENSE_CELLS = 8
"""Images of at most this many cells (the last convolution's 2 x 2 (x 2) image) go through
:func:`_dense_conv`."""


def _tap_index(size: tuple[int, ...]) -> torch.Tensor:
    """(cells, cells) long: the kernel tap linking input cell ``i`` to output cell ``o`` of a 3^ndim,
    padding-1 convolution on an image of ``size``, or ``3**ndim`` where they are not linked (row-major)."""
    ndim = len(size)
    cells = torch.stack(torch.meshgrid(*[torch.arange(s) for s in size], indexing="ij"), -1).reshape(-1, ndim)
    d = cells.unsqueeze(1) - cells.unsqueeze(0) + 1   # input minus output cell, + 1: (in, out, ndim)
    tap = torch.zeros(d.shape[:2], dtype=torch.long)
    for ax in range(ndim):
        tap = tap * 3 + d[..., ax].clamp(0, 2)
    linked = ((d >= 0) & (d <= 2)).all(-1)
    return torch.where(linked, tap, torch.full_like(tap, 3 ** ndim))


_TAPS: dict[tuple[int, ...], torch.Tensor] = {}


def _dense_conv(conv: nn.Module, h: torch.Tensor) -> torch.Tensor:
    """A 3^ndim, padding-1 convolution of a tiny image ``h`` (B, C_in, *size) as one matrix product:
    (B, cells, C_out), channels last.

    On a 2 x 2 image a padded 3 x 3 kernel touches each output through 4 of its 9 taps, but
    convolution routines still run all 9; the same linear map as a (cells * C_in, cells * C_out)
    matrix built from the kernel costs less than half, forward and backward. Same values and
    gradients to float rounding (``tests/test_planning_window.py``). (On the 5 x 5 and 3 x 3 images
    of the first two convolutions the matrices gain nothing over the convolution routines.)
    """
    B, c_in = h.shape[:2]
    size = tuple(h.shape[2:])
    if size not in _TAPS:
        _TAPS[size] = _tap_index(size)
    tap = _TAPS[size]
    cells = tap.shape[0]
    c_out = conv.out_channels
    k = conv.weight.reshape(c_out, c_in, -1)
    k = torch.cat([k, k.new_zeros(c_out, c_in, 1)], 2).permute(2, 1, 0)        # (taps + 1, C_in, C_out)
    m = k[tap].permute(0, 2, 1, 3).reshape(cells * c_in, cells * c_out)      # rows (cell, C_in)
    x = h.movedim(1, -1).reshape(B, cells * c_in)                             # channels-last rows
    return torch.addmm(conv.bias.repeat(cells), x, m).view(B, cells, c_out)  # columns (cell, C_out)


def _conv(conv: nn.Module, h: torch.Tensor) -> torch.Tensor:
    """``conv(h)`` (B, C_out, *size), channels-last memory; images of at most :data:`DENSE_CELLS` cells
    (the second convolution's 2 x 2 (x 2) image with a 3-cell crop) through :func:`_dense_conv`."""
    size = tuple(h.shape[2:])
    if math.prod(size) > DENSE_CELLS:
        return conv(h)
    return _dense_conv(conv, h).view(h.shape[0], *size, conv.out_channels).movedim(-1, 1)


def _sigma_init_logit(sigma_max: float, sigma0: float = 0.7) -> float:
    """Logit offset that makes the bounded sigma start at ``sigma0`` (the authors' effective window)."""
    q = min(max((sigma0 - 0.01) / sigma_max, 1e-3), 1 - 1e-3)
    return math.log(q / (1 - q))


def window_input(w_pairs: torch.Tensor, inverse: torch.Tensor, agent_cell: torch.Tensor,
                 crop: int) -> torch.Tensor:
    """Build the network input from log values.

    ``w_pairs`` (N, *S) log values per distinct pair (any ``-inf``), ``inverse`` (B,) the pair of each
    sample, ``agent_cell`` (B, ndim) long, inside the map. Returns (B, 2, *C) with ``C = crop`` (or
    ``S`` for ``crop=0``): ``tanh(w - w_agent)`` (-1 outside the map or where unreachable) and the
    agent's one-hot image.
    """
    B = inverse.shape[0]
    shape = tuple(w_pairs.shape[1:])
    ndim = len(shape)
    w_pairs = w_pairs.detach()
    if crop and crop > 0:
        r = crop // 2
        win = F.pad(w_pairs, (r, crop - 1 - r) * ndim, value=float("-inf"))
        for ax in range(ndim):
            win = win.unfold(ax + 1, crop, 1)  # (N, *S, crop, ..., crop): the crop around every cell
        w_c = win[(inverse,) + tuple(agent_cell[:, ax] for ax in range(ndim))]
        wa = w_c[(slice(None),) + (r,) * ndim].reshape(B, *([1] * ndim))
        x = w_c.new_zeros((B,) + w_c.shape[1:] + (2,))  # channels last: the CNN's memory layout
        x[(slice(None),) + (r,) * ndim + (1,)] = 1.0
    else:
        w_c = w_pairs[inverse]
        wa = w_c.reshape(B, -1).gather(1, flat_index(agent_cell, shape).unsqueeze(1)).view(B, *([1] * ndim))
        x = w_c.new_zeros((B,) + shape + (2,))
        x.view(B, -1, 2)[torch.arange(B), flat_index(agent_cell, shape), 1] = 1.0
    x[..., 0] = torch.nan_to_num(torch.tanh(w_c - wa), nan=-1.0)  # nan: -inf - (-inf)
    return x.movedim(-1, 1)


def flat_index(cell: torch.Tensor, shape: tuple[int, ...]) -> torch.Tensor:
    """Cells (B, ndim) long -> their row-major index in a map of ``shape`` (B,)."""
    idx = torch.zeros(cell.shape[0], dtype=torch.long)
    for ax, s in enumerate(shape):
        idx = idx * s + cell[:, ax]
    return idx


def cholesky_factor(sigma: torch.Tensor, corr: torch.Tensor) -> torch.Tensor:
    """The lower-triangular ``C`` with ``Sigma = C C^T`` (B, ndim, ndim); see the module docstring."""
    B, ndim = sigma.shape
    if ndim == 2:
        r12 = corr[:, 0]
        row0 = torch.stack([torch.ones_like(r12), torch.zeros_like(r12)], 1)
        row1 = torch.stack([r12, torch.sqrt(1 - r12 ** 2)], 1)
        L = torch.stack([row0, row1], 1)
    else:
        r12, r13, p23 = corr[:, 0], corr[:, 1], corr[:, 2]
        z = torch.zeros_like(r12)
        s12, s13 = torch.sqrt(1 - r12 ** 2), torch.sqrt(1 - r13 ** 2)
        row0 = torch.stack([torch.ones_like(r12), z, z], 1)
        row1 = torch.stack([r12, s12, z], 1)
        row2 = torch.stack([r13, p23 * s13, s13 * torch.sqrt(1 - p23 ** 2)], 1)
        L = torch.stack([row0, row1, row2], 1)
    return sigma.unsqueeze(2) * L


def covariance(sigma: torch.Tensor, corr: torch.Tensor) -> torch.Tensor:
    """``Sigma`` (B, ndim, ndim), symmetric positive definite."""
    C = cholesky_factor(sigma, corr)
    return C @ C.transpose(1, 2)


def correlations(sigma: torch.Tensor, corr: torch.Tensor) -> torch.Tensor:
    """The pairwise correlations of ``Sigma`` (B, n_rho), in (1,2), (1,3), (2,3) order."""
    cov = covariance(sigma, corr)
    ndim = sigma.shape[1]
    out = []
    for i in range(ndim):
        for j in range(i + 1, ndim):
            out.append(cov[:, i, j] / (sigma[:, i] * sigma[:, j]))
    return torch.stack(out, 1)


def log_density(points: torch.Tensor, mean: torch.Tensor, sigma: torch.Tensor,
                corr: torch.Tensor) -> torch.Tensor:
    """Gaussian log pdf at ``points`` (M, ndim) for each of B Gaussians (``mean`` (B, ndim)) -> (B, M)."""
    C = cholesky_factor(sigma, corr)
    d = points.unsqueeze(0) - mean.unsqueeze(1)
    quad = _quad([d[..., i] for i in range(sigma.shape[1])], C)
    logdet = 2 * torch.log(torch.diagonal(C, dim1=1, dim2=2)).sum(1)
    return -0.5 * quad - 0.5 * (logdet + sigma.shape[1] * math.log(2 * math.pi)).unsqueeze(1)


def _quad(d: list[torch.Tensor], C: torch.Tensor) -> torch.Tensor:
    """``d^T (C C^T)^-1 d`` by forward substitution; ``d`` per axis, broadcastable, batch first."""
    ys = []
    for i in range(len(d)):
        acc = d[i]
        for j in range(i):
            acc = acc - _bc(C[:, i, j], ys[j]) * ys[j]
        ys.append(acc / _bc(C[:, i, i], acc))
    quad = ys[0] * ys[0]
    for y in ys[1:]:
        quad = quad + y * y
    return quad


def _neg_half_quad(d: list[torch.Tensor], C: torch.Tensor) -> torch.Tensor:
    """``-quad / 2`` (:func:`_quad`); in 2-D with two full-size operations only (the offsets broadcast
    per axis: the second substitution row and the sum of squares are the only full-size results)."""
    if len(d) != 2:
        return -0.5 * _quad(d, C)
    y0 = d[0] / _bc(C[:, 0, 0], d[0])
    y1 = d[1] / _bc(C[:, 1, 1], d[1]) - y0 * _bc(C[:, 1, 0] / C[:, 1, 1], y0)
    return torch.addcmul(-0.5 * (y0 * y0), y1, y1, value=-0.5)


def _bc(v: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
    return v.view(-1, *([1] * (like.dim() - 1)))


def cell_centres(shape: tuple[int, ...]) -> torch.Tensor:
    """Centres of all cells (M, ndim) in flat (row-major) order."""
    axes = [torch.arange(s, dtype=torch.float32) + 0.5 for s in shape]
    return torch.stack(torch.meshgrid(*axes, indexing="ij"), -1).reshape(-1, len(shape))


def _axis_offsets(agent: torch.Tensor, shape: tuple[int, ...], box: "Box | None" = None) -> list[torch.Tensor]:
    """Per axis, cell centre minus agent coordinate over the map or over ``box``: (B, L_axis) each."""
    if box is None:
        return [torch.arange(s, dtype=torch.float32) + 0.5 - agent[:, ax].unsqueeze(1) for ax, s in enumerate(shape)]
    return [(box.origin[:, ax].unsqueeze(1) + torch.arange(L)).float() + 0.5 - agent[:, ax].unsqueeze(1)
            for ax, L in enumerate(box.size)]


class Box(NamedTuple):
    """A per-sample axis-aligned block of cells around the agent, inside the map (same size for all).

    ``origin`` (B, ndim) long: global index of the block's first cell; ``size``: cells per axis;
    ``coords``: per axis, global indices shaped to broadcast to (B, *size).
    """

    origin: torch.Tensor
    size: tuple[int, ...]
    coords: tuple[torch.Tensor, ...]
    base: torch.Tensor     # (B,) row-major index of the block's first cell in the map
    offsets: torch.Tensor  # (cells,) row-major index of each block cell relative to the first

    @property
    def flat(self) -> torch.Tensor:
        """(B, cells) row-major index of each block cell in the map (built when asked for)."""
        return self.base.unsqueeze(1) + self.offsets

    @property
    def cells(self) -> int:
        return math.prod(self.size)

    def local(self, cell: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Global cells (B, ndim) -> (flat index in the box (B,), whether inside the box (B,))."""
        loc = cell - self.origin
        size = torch.tensor(self.size)
        inside = ((loc >= 0) & (loc < size)).all(dim=1)
        loc = torch.minimum(loc.clamp(min=0), size - 1)
        idx = torch.zeros(cell.shape[0], dtype=torch.long)
        for ax, s in enumerate(self.size):
            idx = idx * s + loc[:, ax]
        return idx, inside

    def scatter(self, values: torch.Tensor, shape: tuple[int, ...], fill=False) -> torch.Tensor:
        """(B, cells) -> (B, *S), ``fill`` elsewhere."""
        B = self.origin.shape[0]
        out = torch.full((B, *shape), fill, dtype=values.dtype)
        rows = torch.arange(B).view(B, *([1] * len(shape)))
        out[(rows, *self.coords)] = values.view(B, *self.size)
        return out


def make_box(agent_cell: torch.Tensor, shape: tuple[int, ...], radius: int) -> Box:
    """The block covering every cell within ``radius`` (per axis) of the agent's cell, clipped to the
    map; where it would cross the map edge it is shifted inwards, so all its cells are map cells."""
    B, ndim = agent_cell.shape
    size = tuple(min(2 * radius + 1, s) for s in shape)
    hi = torch.tensor([s - L for s, L in zip(shape, size)])
    origin = torch.minimum((agent_cell - radius).clamp(min=0), hi)
    coords = []
    for ax, L in enumerate(size):
        view = [1] * ndim
        view[ax] = L
        coords.append(origin[:, ax].view(B, *([1] * ndim)) + torch.arange(L).view(1, *view))
    # flat index = flat index of the origin + the block's own (fixed) row-major offsets in the map
    base = origin[:, 0]
    offsets = torch.arange(size[0])
    for ax in range(1, ndim):
        base = base * shape[ax] + origin[:, ax]
        offsets = (offsets.unsqueeze(1) * shape[ax] + torch.arange(size[ax])).reshape(-1)
    return Box(origin, size, tuple(coords), base, offsets)


def window_radii(agent: torch.Tensor, shape: tuple[int, ...], sigma: torch.Tensor,
                 corr: torch.Tensor) -> tuple[int, int]:
    """Two radii (cells, for the whole batch) for the blocks (:func:`make_box`) a window needs:
    ``(wide, tight)``.

    Wide, the normaliser's: cells whose ``-quad/2`` is more than ``cut = log(M) + 18`` below that of the
    agent's own cell lie below the mean density and change the mean by less than float32 resolution,
    so they are left out of it. They satisfy ``|d|^2 > lambda_max * (quad_own + 2 cut)``.

    Tight: a block that holds every window cell, much smaller. A window cell has
    ``lq >= lse - log M >= lq_own - log M`` (``lq = -quad/2``; the sum ``lse`` includes the own cell),
    so ``|d|^2 <= lambda_max * (quad_own + 2 log M)``.
    """
    with torch.no_grad():
        log_m = math.log(math.prod(shape))
        C = cholesky_factor(sigma, corr)
        cov = C @ C.transpose(1, 2)
        if cov.shape[1] == 2:  # exact largest eigenvalue
            a, b, c = cov[:, 0, 0], cov[:, 0, 1], cov[:, 1, 1]
            lam = (a + c) / 2 + torch.sqrt(((a - c) / 2) ** 2 + b * b)
        else:  # Gershgorin bound
            lam = cov.abs().sum(dim=2).max(dim=1).values
        own = torch.floor(agent) + 0.5
        quad_own = _quad([(own - agent)[:, ax] for ax in range(agent.shape[1])], C)
        return tuple(int(math.ceil(float(torch.sqrt(lam * (quad_own + 2 * cut)).max()))) + 1
                     for cut in (log_m + 18.0, log_m))


def _lq_on(agent: torch.Tensor, shape: tuple[int, ...], C: torch.Tensor, box: Box | None) -> torch.Tensor:
    """``-quad/2`` at the cell centres of the map or of ``box``: (B, cells)."""
    d = _axis_offsets(agent, shape, box)
    d = [x.view(x.shape[0], *_axis_view(k, d)) for k, x in enumerate(d)]  # broadcast to (B, *block)
    return _neg_half_quad(d, C).reshape(agent.shape[0], -1)


def log_mean_density(agent: torch.Tensor, shape: tuple[int, ...], sigma: torch.Tensor,
                     corr: torch.Tensor, box: Box | None = None) -> torch.Tensor:
    """``log`` of the mean over the map's M cells of ``exp(-quad/2)`` (B, 1): the window's threshold.

    With a ``box`` (:func:`window_radii`) the cells outside it are left out of the sum, which changes
    it by less than float32 resolution. The sum runs in :class:`_LogSumExpQuad`; gradients reach
    ``sigma`` and ``corr`` (not ``agent``, which must not require one)."""
    if agent.requires_grad:
        raise ValueError("log_mean_density: agent positions must not require a gradient")
    d = _axis_offsets(agent, shape, box)
    return _LogSumExpQuad.apply(precision(sigma, corr), *d) - math.log(math.prod(shape))


def precision(sigma: torch.Tensor, corr: torch.Tensor) -> torch.Tensor:
    """``Sigma^-1`` (B, ndim, ndim) (:func:`covariance`)."""
    if sigma.shape[1] == 2:  # closed form: Sigma = [[s0^2, r s0 s1], [r s0 s1, s1^2]]
        r = corr[:, 0]
        inv0, inv1 = 1.0 / sigma[:, 0], 1.0 / sigma[:, 1]
        f = 1.0 / (1.0 - r * r)
        off = -r * f * inv0 * inv1
        return torch.stack([torch.stack([f * inv0 * inv0, off], 1), torch.stack([off, f * inv1 * inv1], 1)], 1)
    C = cholesky_factor(sigma, corr)
    n = C.shape[1]
    c_inv = torch.linalg.solve_triangular(C, torch.eye(n).expand_as(C), upper=False)
    return c_inv.transpose(1, 2) @ c_inv


class _LogSumExpQuad(torch.autograd.Function):
    """``log sum_cells exp(-d^T P d / 2)`` (B, 1) over a block of cells given by per-axis offsets
    ``d_k`` (B, L_k) (cell centre minus agent), for precisions ``P`` (B, ndim, ndim).

    One fused pass forward. Backward needs only the softmax-weighted second moments of the offsets,
    ``d lse / d P = -E_p[d d^T] / 2`` (``p`` the cells' softmax), built from marginals of the block:
    cheaper than autograd through the broadcast quadratic form.
    """

    @staticmethod
    def forward(ctx, P, *d):
        B, ndim = P.shape[0], len(d)
        lq = None
        for k in range(ndim):  # diagonal terms, broadcast per axis
            t = (-0.5 * P[:, k, k].unsqueeze(1) * d[k] * d[k]).view(B, *_axis_view(k, d))
            lq = t if lq is None else lq + t
        if ndim == 2:  # the cross term as a batched outer product, added in place
            lq = torch.addcmul(lq, (-P[:, 0, 1].unsqueeze(1) * d[0]).unsqueeze(2), d[1].unsqueeze(1))
        else:
            for k in range(ndim):
                for m in range(k + 1, ndim):
                    lq = lq + (-P[:, k, m].unsqueeze(1) * d[k]).view(B, *_axis_view(k, d)) * d[m].view(
                        B, *_axis_view(m, d))
        lq = lq.reshape(B, -1)
        top = lq.amax(dim=1, keepdim=True)
        # clamped: exp underflowing into denormals is ~50x slower on CPU (it changes the sum by < 1e-30)
        e = lq.sub_(top).clamp_(min=-80.0).exp_()
        total = e.sum(dim=1, keepdim=True)
        ctx.save_for_backward(e, total, *d)
        return top + torch.log(total)

    @staticmethod
    def backward(ctx, grad):
        e, total, *d = ctx.saved_tensors
        B, ndim = e.shape[0], len(d)
        e = e.view(B, *[x.shape[1] for x in d])
        g = (-0.5 * grad / total).view(B)  # d lse / d P = -E_p[d d^T] / 2, p = e / total
        moments = e.new_empty(B, ndim, ndim)
        for k in range(ndim):
            rest = tuple(a + 1 for a in range(ndim) if a != k)
            moments[:, k, k] = (e.sum(dim=rest) * d[k] * d[k]).sum(dim=1)
            for m in range(k + 1, ndim):
                rest2 = tuple(a + 1 for a in range(ndim) if a not in (k, m))
                marg = e.sum(dim=rest2) if rest2 else e                     # (B, L_k, L_m)
                cross = torch.bmm(marg, d[m].unsqueeze(2)).squeeze(2)       # (B, L_k)
                moments[:, k, m] = moments[:, m, k] = (cross * d[k]).sum(dim=1)
        return (g.view(B, 1, 1) * moments,) + (None,) * ndim


def _axis_view(k: int, d) -> list[int]:
    """Shape (without the batch) that lays axis ``k``'s offsets along axis ``k`` of the block."""
    view = [1] * len(d)
    view[k] = d[k].shape[1]
    return view


def window_scores(agent: torch.Tensor, shape: tuple[int, ...], sigma: torch.Tensor,
                  corr: torch.Tensor, box: Box | None = None,
                  log_mean: torch.Tensor | None = None) -> torch.Tensor:
    """``log pdf - log mean pdf`` at cell centres, (B, M) or (B, box cells); the window is ``>= 0``.

    The normalising constant cancels, so only the quadratic form is needed, built by broadcasting
    per-axis offsets. ``log_mean``: :func:`log_mean_density` (computed on ``box`` when not given).
    """
    if log_mean is None:
        log_mean = log_mean_density(agent, shape, sigma, corr, box)
    return _lq_on(agent, shape, cholesky_factor(sigma, corr), box) - log_mean


def score_at(agent: torch.Tensor, cell: torch.Tensor, sigma: torch.Tensor, corr: torch.Tensor,
             log_mean: torch.Tensor) -> torch.Tensor:
    """:func:`window_scores` at one cell per sample, ``cell`` (B, ndim) long: (B,)."""
    d = [(cell[:, ax].float() + 0.5) - agent[:, ax] for ax in range(agent.shape[1])]
    return _neg_half_quad(d, cholesky_factor(sigma, corr)) - log_mean.view(-1)


def straight_through_mask(scores: torch.Tensor, temperature: float = 1.0) -> torch.Tensor:
    """Hard ``scores >= 0`` forward, the gradient of ``sigmoid(scores / temperature)`` backward."""
    hard = (scores >= 0).to(scores.dtype)
    soft = torch.sigmoid(scores / temperature)
    return hard + (soft - soft.detach())


def square_mask(agent_cell: torch.Tensor, box: Box, size: int) -> torch.Tensor:
    """Fixed ``size``^ndim window around the agent's cell, on the box: (B, box cells) bool."""
    r = size // 2
    m = None
    for ax, c in enumerate(box.coords):
        inside = (c - agent_cell[:, ax].view(-1, *([1] * len(box.size)))).abs() <= r
        m = inside if m is None else m & inside
    return m.reshape(agent_cell.shape[0], -1)


def distances2(agent: torch.Tensor, box: Box) -> torch.Tensor:
    """Squared distance from each box cell's centre to the agent, (B, box cells)."""
    B, ndim = agent.shape
    out = None
    for ax, c in enumerate(box.coords):
        d = (c.float() + 0.5) - agent[:, ax].view(B, *([1] * ndim))
        out = d * d if out is None else out + d * d
    return out.reshape(B, -1)
