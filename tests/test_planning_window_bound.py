"""The learned window stays bounded: an unbounded one grows under the TD loss until the arg-max jumps to
the goal behind a wall (seen on complex-backward with softplus sigmas of 80-140 cells)."""

import torch

from hidecli.planning.window import WindowNet


def test_sigma_is_bounded_and_starts_near_the_authors_window():
    torch.manual_seed(0)
    net = WindowNet(ndim=2, crop=5, sigma_max=2.0)
    x = torch.randn(64, 2, 5, 5)
    sigma, _ = net(x)
    assert torch.allclose(sigma, torch.full_like(sigma, 0.7), atol=0.25)
    # push the head hard towards large windows: sigma saturates below the bound, gradients stay finite
    with torch.no_grad():
        net.head.bias[:2] = 50.0
    with torch.no_grad():
        sigma, _ = net(x)
    assert float(sigma.max()) <= 2.0 + 0.01 + 1e-6
    assert float(sigma.min()) > 1.9


def test_bounded_sigma_can_still_shrink():
    torch.manual_seed(0)
    net = WindowNet(ndim=2, crop=5, sigma_max=2.0)
    with torch.no_grad():
        net.head.bias[:2] = 3.0  # near the bound, not saturated to zero gradient
    x = torch.randn(8, 2, 5, 5)
    sigma, _ = net(x)
    sigma.sum().backward()
    assert net.head.bias.grad[:2].abs().min() > 0
