"""The learned attention window: covariance, mask semantics, gradient and training, any map size."""

import copy
import math

import numpy as np
import pytest
import torch

from hidecli.planning import Planner, PlannerConfig, PlannerLearner
from hidecli.planning.planner import agent_cells
from hidecli.planning.window import (_sigma_init_logit, cell_centres, correlations, covariance, log_density, log_mean_density,
                                     make_box, score_at, straight_through_mask, window_radii, window_scores)
from test_planning_helpers import maps_of, random_grid  # noqa: F401


def test_covariance_positive_definite_3d_and_rho_is_tanh_in_2d():
    torch.manual_seed(0)
    sigma = torch.nn.functional.softplus(torch.randn(500, 3) * 3) + 0.01
    corr = torch.tanh(torch.randn(500, 3) * 5).clamp(-0.99, 0.99)  # includes near +-1 extremes
    cov = covariance(sigma, corr)
    assert torch.allclose(cov, cov.transpose(1, 2))
    assert (torch.linalg.eigvalsh(cov.double())[:, 0] > 0).all()
    assert torch.allclose(torch.diagonal(cov, dim1=1, dim2=2), sigma ** 2, rtol=1e-5)
    r = correlations(sigma, corr)
    assert torch.allclose(r[:, :2], corr[:, :2], atol=1e-5)  # rho_12, rho_13 are the outputs
    s2, c2 = sigma[:, :2], corr[:, :1]
    assert torch.allclose(correlations(s2, c2), c2, atol=1e-6)  # 2-D: rho = tanh(o) exactly


def test_mask_keeps_cells_at_or_above_mean_density_and_box_is_exact():
    torch.manual_seed(1)
    shape = (24, 24)
    B = 64
    agent = torch.rand(B, 2) * 24
    sigma = torch.rand(B, 2) * 2 + 0.2
    corr = torch.rand(B, 1) * 1.6 - 0.8
    pdf = log_density(cell_centres(shape), agent, sigma, corr).exp()          # (B, M), normalised
    expected = pdf >= pdf.mean(dim=1, keepdim=True)
    full = window_scores(agent, shape, sigma, corr) >= 0
    assert torch.equal(full, expected)
    box = make_box(agent_cells(agent, shape), shape, window_radii(agent, shape, sigma, corr)[0])
    local = window_scores(agent, shape, sigma, corr, box) >= 0
    assert torch.equal(box.scatter(local, shape).reshape(B, -1), expected)
    assert expected.any(dim=1).all()
    # the window's cells listed on the tight block, with the threshold summed on the wide one
    tight = make_box(agent_cells(agent, shape), shape, window_radii(agent, shape, sigma, corr)[1])
    assert tight.cells < box.cells
    log_mean = log_mean_density(agent, shape, sigma, corr, box)
    cells = window_scores(agent, shape, sigma, corr, tight, log_mean) >= 0
    assert torch.equal(tight.scatter(cells, shape).reshape(B, -1), expected)
    # the score at any one cell, as the TD loss reads it, is the whole map's
    whole = window_scores(agent, shape, sigma, corr)
    cell = torch.randint(0, 24, (B, 2))
    at = score_at(agent, cell, sigma, corr, log_mean)
    assert torch.allclose(at, whole[torch.arange(B), cell[:, 0] * 24 + cell[:, 1]], atol=1e-4)


def test_straight_through_is_hard_forward_soft_backward():
    s = torch.tensor([-2.0, -0.1, 0.0, 0.3, 5.0], requires_grad=True)
    m = straight_through_mask(s, 1.0)
    assert m.tolist() == [0.0, 0.0, 1.0, 1.0, 1.0]
    m.sum().backward()
    sig = torch.sigmoid(s.detach())
    assert torch.allclose(s.grad, sig * (1 - sig))


def _batch(rng, B=128, size=16, pairs=8):
    frees = [random_grid(rng, (size, size), 0.2) for _ in range(pairs)]
    maps, agent, action, nxt = [], [], [], []
    for b in range(B):
        free = frees[b % pairs]
        cells = np.argwhere(free)
        goal = cells[rng.integers(len(cells))]
        a = cells[rng.integers(len(cells))] + rng.random(2)
        maps.append(maps_of(free, goal))
        agent.append(a)
        action.append(np.round(rng.normal(size=2) * 1.5) + 0.5 - a % 1)
        nxt.append(np.clip(a + rng.normal(size=2), 0, size - 1e-3))
    return {"maps": np.stack(maps), "agent": np.array(agent, np.float32),
            "action": np.array(action, np.float32), "reward": -np.ones(B, np.float32),
            "next_agent": np.array(nxt, np.float32), "done": np.zeros(B, np.float32)}


def test_td_gradient_reaches_window_net_and_weights_change():
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    learner = PlannerLearner(Planner(PlannerConfig()))
    batch = _batch(rng)
    loss, _ = learner.loss(batch)
    loss.backward()
    grads = {n: p.grad for n, p in learner.planner.window_net.named_parameters()}
    assert all(g is not None for g in grads.values())
    assert all(float(g.abs().sum()) > 0 for g in grads.values()), "every window-net tensor gets gradient"
    assert float(learner.planner.prop.conv1.weight.grad.abs().sum()) > 0
    before = copy.deepcopy(learner.planner.window_net.state_dict())
    for _ in range(5):
        learner.update(_batch(rng))
    after = learner.planner.window_net.state_dict()
    assert all(not torch.equal(before[k], after[k]) for k in before)
    # the target follows softly: moved, but not equal to the online weights
    tgt = learner.target.window_net.state_dict()
    assert any(not torch.equal(tgt[k], after[k]) for k in after)
    assert all(not torch.equal(tgt[k], before[k]) for k in before)


@pytest.mark.parametrize("shape", [(72, 72), (9, 9), (3, 4), (24, 24)])
def test_one_planner_runs_on_any_map_size(shape):
    torch.manual_seed(0)
    planner = Planner(PlannerConfig())
    rng = np.random.default_rng(5)
    free = random_grid(rng, shape, 0.2)
    cells = np.argwhere(free)
    maps = np.stack([maps_of(free, cells[-1]) for _ in range(3)])
    agent = cells[:3] + 0.5
    plan = planner.plan(maps, agent)
    assert plan.window.shape == (3, *shape)
    assert plan.sigma.shape == (3, 2) and plan.rho.shape == (3, 1)
    for c in plan.cell.tolist():
        assert free[tuple(c)]


def test_3d_planner_on_12_cubed_and_its_update():
    torch.manual_seed(0)
    rng = np.random.default_rng(2)
    planner = Planner(PlannerConfig(ndim=3))
    free = rng.random((12, 12, 12)) > 0.25
    cells = np.argwhere(free)
    B = 16
    maps = np.stack([maps_of(free, cells[rng.integers(len(cells))]) for _ in range(B)])
    agent = cells[rng.integers(len(cells), size=B)] + rng.random((B, 3))
    plan = planner.plan(maps, agent)
    assert plan.sigma.shape == (B, 3) and plan.rho.shape == (B, 3)
    for c in plan.cell.tolist():
        assert free[tuple(c)]
    learner = PlannerLearner(planner)
    info = learner.update({"maps": maps, "agent": agent, "action": rng.normal(size=(B, 3)),
                           "reward": -np.ones(B), "next_agent": agent, "done": np.zeros(B)})
    assert math.isfinite(info["loss"])
    assert planner.window_net.conv1.weight.grad is not None


def _plain_window_net(net, x):
    """The window network with the library's convolutions throughout (what window.WindowNet computes)."""
    pool = torch.nn.functional.max_pool2d if net.ndim == 2 else torch.nn.functional.max_pool3d
    h = pool(net.conv1(x), 2, ceil_mode=True).relu()
    h = pool(net.conv2(h), 2, ceil_mode=True).relu()
    h = net.conv3(h).flatten(2).amax(dim=2)
    out = net.head(torch.relu(net.fc2(torch.relu(net.fc1(h)))))
    sigma = net.sigma_max * torch.sigmoid(out[:, : net.ndim] + _sigma_init_logit(net.sigma_max)) + 0.01
    return sigma, torch.tanh(out[:, net.ndim:]).clamp(-0.99, 0.99)


@pytest.mark.parametrize("ndim, size, c_in", [(2, 5, 2), (2, 3, 32), (2, 2, 32), (3, 3, 32), (3, 2, 32)])
def test_dense_convolution_equals_the_convolution(ndim, size, c_in):
    """A convolution on a tiny image as one matrix product (window._dense_conv, which the network uses
    for its last convolution): values and gradients must be the convolution's (float64), and a wrong
    tap layout (the kernel flipped) must be caught."""
    from hidecli.planning.window import _dense_conv

    torch.manual_seed(ndim * 10 + size)
    conv = (torch.nn.Conv2d if ndim == 2 else torch.nn.Conv3d)(c_in, 32, 3, padding=1).double()
    h = torch.randn(37, c_in, *([size] * ndim), requires_grad=True, dtype=torch.float64)
    params = [h, conv.weight, conv.bias]
    ref = conv(h)
    fast = _dense_conv(conv, h).movedim(1, 2).reshape(ref.shape)
    assert torch.allclose(fast, ref, rtol=1e-12, atol=1e-12)
    up = torch.randn_like(ref)
    g_ref = torch.autograd.grad((ref * up).sum(), params)
    g_fast = torch.autograd.grad((fast * up).sum(), params)
    for a, b in zip(g_ref, g_fast):
        assert torch.allclose(a, b, rtol=1e-12, atol=1e-12)
    with torch.no_grad():
        conv.weight.copy_(conv.weight.flip(*range(2, 2 + ndim)))
    assert not torch.allclose(_dense_conv(conv, h).movedim(1, 2).reshape(ref.shape), ref, atol=1e-3)


@pytest.mark.parametrize("ndim, crop", [(2, 5), (3, 5), (2, 3), (3, 3)])
def test_window_network_equals_the_plain_convolutional_network(ndim, crop):
    from hidecli.planning.window import WindowNet

    torch.manual_seed(ndim)
    net = WindowNet(ndim=ndim, crop=crop).double()
    with torch.no_grad():
        net.head.weight.mul_(10)  # outputs away from their initial constants
    x = torch.randn(41, 2, *([crop] * ndim), dtype=torch.float64)
    x[:7, 0, crop // 2 + 1:] = -1.0  # part of the crop outside the map: equal inputs, ties in the pooling
    x[:, 1] = 0
    x[(slice(None), 1) + (crop // 2,) * ndim] = 1.0  # the agent's one-hot at the crop's centre
    params = list(net.parameters())
    fast, ref = net(x), _plain_window_net(net, x)
    up = [torch.randn_like(t) for t in ref]
    for a, b in zip(fast, ref):
        assert torch.allclose(a, b, rtol=1e-12, atol=1e-12)
    g_fast = torch.autograd.grad(sum((t * u).sum() for t, u in zip(fast, up)), params)
    g_ref = torch.autograd.grad(sum((t * u).sum() for t, u in zip(ref, up)), params)
    for a, b in zip(g_fast, g_ref):
        assert torch.allclose(a, b, rtol=1e-10, atol=1e-12)


def test_window_network_runs_once_per_pair_and_cell_with_the_same_outputs_and_gradients():
    from hidecli.planning.window import window_input

    torch.manual_seed(3)
    planner = Planner(PlannerConfig(window="learned"))
    N, B, shape = 4, 200, (9, 9)
    w = -torch.rand(N, *shape) * 5
    inverse = torch.randint(0, N, (B,))
    agent = torch.randint(0, 9, (B, 2)).float() + torch.rand(B, 2)   # many repeated (pair, cell)
    calls = []
    hook = planner.window_net.register_forward_hook(lambda m, i, o: calls.append(i[0].shape[0]))
    p = planner.window_params(w, inverse, agent)
    distinct = len(set(zip(inverse.tolist(), [tuple(c) for c in agent.floor().long().tolist()])))
    assert calls == [distinct] and distinct < B
    s_ref, c_ref = planner.window_net(window_input(w, inverse, agent_cells(agent, shape), planner.config.window_crop))
    assert torch.allclose(p.sigma, s_ref, atol=1e-6) and torch.allclose(p.corr, c_ref, atol=1e-6)
    up_s, up_c = torch.randn_like(s_ref), torch.randn_like(c_ref)
    params = list(planner.window_net.parameters())
    g = torch.autograd.grad((p.sigma * up_s).sum() + (p.corr * up_c).sum(), params)
    g_ref = torch.autograd.grad((s_ref * up_s).sum() + (c_ref * up_c).sum(), params)
    for a, b in zip(g, g_ref):
        assert torch.allclose(a, b, rtol=1e-4, atol=1e-6)
    # reuse for other positions on the same values: only the new (pair, cell) keys are computed
    agent2 = torch.cat([agent[:100], torch.randint(0, 9, (50, 2)).float() + 0.5])
    inverse2 = inverse[:150]
    calls.clear()
    with torch.no_grad():
        p2 = planner.window_params(w, inverse2, agent2, reuse=p)
        fresh = planner.window_params(w, inverse2, agent2)
    assert calls[0] < calls[1]
    assert torch.allclose(p2.sigma, fresh.sigma, atol=1e-6) and torch.allclose(p2.corr, fresh.corr, atol=1e-6)
    hook.remove()


@pytest.mark.parametrize("ndim", [2, 3])
def test_log_mean_density_fused_sum_has_exact_values_and_gradients(ndim):
    """log_mean_density sums on a block in one fused Function (window._LogSumExpQuad) with a
    hand-written backward: its values must be the log of the mean density over the map, and its
    gradients (to sigma and corr) those of finite differences, in float64; a box that leaves out
    cells with weight is visibly different."""
    torch.manual_seed(10 + ndim)
    shape = (11,) * ndim
    B = 6
    agent = (torch.rand(B, ndim) * 11).double()
    sigma = (torch.rand(B, ndim) * 1.5 + 0.3).double().requires_grad_()
    corr = ((torch.rand(B, ndim * (ndim - 1) // 2) - 0.5) * 1.4).double().requires_grad_()
    pts = cell_centres(shape).double()
    expected = log_density(pts, agent, sigma, corr).exp().mean(dim=1).log()
    logdet = torch.log(torch.linalg.det(covariance(sigma, corr)))
    got = log_mean_density(agent, shape, sigma, corr).view(-1) - 0.5 * (logdet + ndim * math.log(2 * math.pi))
    assert torch.allclose(got, expected, rtol=1e-10, atol=1e-10)
    box = make_box(agent_cells(agent, shape), shape, 3)
    assert torch.autograd.gradcheck(lambda s, c: log_mean_density(agent, shape, s, c), (sigma, corr))
    assert torch.autograd.gradcheck(lambda s, c: log_mean_density(agent, shape, s, c, box), (sigma, corr))
    small = make_box(agent_cells(agent, shape), shape, 0)  # the agent's cell alone
    assert not torch.allclose(log_mean_density(agent, shape, sigma, corr, small),
                              log_mean_density(agent, shape, sigma, corr), atol=1e-3)
    with pytest.raises(ValueError, match="agent"):
        log_mean_density(agent.clone().requires_grad_(), shape, sigma, corr)


@pytest.mark.parametrize("ndim, crop", [(2, 5), (2, 0), (3, 5), (3, 4)])
def test_window_input_is_the_crop_of_values_relative_to_the_agent(ndim, crop):
    """window_input, cell by cell: tanh(w - w_agent) on the crop around the agent's cell (-1 outside
    the map and where both are unreachable) and the agent's one-hot."""
    from hidecli.planning.window import window_input

    torch.manual_seed(20 + ndim + crop)
    shape = (7, 6, 5)[:ndim]
    w = -torch.rand(3, *shape) * 4
    w[w < -3.2] = float("-inf")
    inverse = torch.tensor([0, 2, 1, 2, 0])
    cell = torch.stack([torch.randint(0, s, (5,)) for s in shape], 1)
    cell[0] = 0  # a corner: the crop leaves the map
    x = window_input(w, inverse, cell, crop)
    size = (crop,) * ndim if crop else shape
    assert x.shape == (5, 2) + size
    r = crop // 2
    for b in range(5):
        wa = float(w[(inverse[b],) + tuple(cell[b].tolist())])
        for loc in np.ndindex(*size):
            g = tuple(c - r + o for c, o in zip(cell[b].tolist(), loc)) if crop else loc
            inside = all(0 <= gi < s for gi, s in zip(g, shape))
            v = float(w[(inverse[b],) + g]) if inside else float("-inf")
            expect = -1.0 if (v == float("-inf")) else math.tanh(v - wa)
            assert x[(b, 0) + loc].item() == pytest.approx(expect, abs=1e-6)
            assert x[(b, 1) + loc].item() == (1.0 if g == tuple(cell[b].tolist()) else 0.0)
