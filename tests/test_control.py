"""The control layer: network shapes, action range, critic bound [-H, 0], fast path, artifacts."""

import numpy as np
import pytest
import torch

from hidecli.control import Controller, ControllerConfig
from hidecli.control.artifact import controller_from_artifact, controller_interface
from hidecli.errors import ArtifactError


def _cfg(**kw):
    return ControllerConfig(obs_dim=7, action_dim=2, action_low=[-1.0, -2.0], action_high=[1.0, 0.5], **kw)


def test_actor_is_three_relu_layers_of_64_and_stays_in_range():
    torch.manual_seed(0)
    c = Controller(_cfg())
    lins = [m for m in c.actor.net if isinstance(m, torch.nn.Linear)]
    assert [m.out_features for m in lins] == [64, 64, 64, 2]
    assert lins[0].in_features == 7 + 2
    assert sum(isinstance(m, torch.nn.ReLU) for m in c.actor.net) == 3
    rng = np.random.default_rng(0)
    x, g = rng.normal(0, 100, (500, 7)), rng.normal(0, 100, (500, 2))
    for bias, want in ((50.0, [1.0, 0.5]), (-50.0, [-1.0, -2.0])):  # tanh saturated: the range's ends
        with torch.no_grad():
            lins[-1].bias.fill_(bias)
            lins[-1].weight.zero_()
        c.refresh()
        assert np.allclose(c.act(x, g), want)
    with torch.no_grad():
        for m in lins:
            m.weight.mul_(100.0)
    c.refresh()
    a = c.act(x, g)
    assert a.shape == (500, 2)
    assert np.all(a[:, 0] >= -1) and np.all(a[:, 0] <= 1) and np.all(a[:, 1] >= -2) and np.all(a[:, 1] <= 0.5)


def test_critic_is_bounded_and_starts_optimistic():
    torch.manual_seed(0)
    cfg = _cfg(horizon=40)
    c = Controller(cfg)
    rng = np.random.default_rng(0)
    q0 = c.q_value(rng.normal(size=(64, 7)), rng.normal(size=(64, 2)), rng.uniform(-1, 0.5, (64, 2)))
    assert np.allclose(q0, -0.067, atol=0.01)  # the authors' optimistic initial Q
    with torch.no_grad():
        for p in c.critic.parameters():
            p.mul_(1000.0)
    q = c.q_value(rng.normal(0, 50, (2000, 7)), rng.normal(0, 50, (2000, 2)), rng.uniform(-1, 0.5, (2000, 2)))
    assert q.min() >= -40.0 and q.max() <= 0.0
    assert q.min() < -39.0 and q.max() > -1.0


def test_fast_path_matches_torch_and_exploration_stays_in_range():
    torch.manual_seed(0)
    c = Controller(_cfg())
    rng = np.random.default_rng(0)
    o, g = rng.normal(size=(9, 7)), rng.normal(size=(9, 2))
    t = c.act_torch(torch.tensor(o, dtype=torch.float32), torch.tensor(g, dtype=torch.float32)).detach().numpy()
    assert np.allclose(c.act(o, g), t, atol=1e-6)
    assert np.allclose(c.act(o[0], g[0]), t[0], atol=1e-6)  # unbatched
    a = c.act(o, g, noise=5.0, rng=rng, random_prob=0.5)
    assert np.all(a >= np.array([-1, -2])) and np.all(a <= np.array([1, 0.5]))
    with pytest.raises(ValueError):
        c.act(o, g, noise=0.1)


def test_config_round_trip_and_refusals():
    cfg = _cfg(agent="ball")
    assert ControllerConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ArtifactError):
        ControllerConfig.from_dict({**cfg.to_dict(), "bogus": 1})
    with pytest.raises(ArtifactError):
        ControllerConfig.from_dict({"obs_dim": 3})


def test_controller_artifact_round_trip(tmp_path):
    from hidecli.zoo.artifact import load_artifact, save_artifact

    c = Controller(_cfg(agent="ball"))
    meta = {"kind": "controller", "agent": "ball", "version": 1, "interface": controller_interface(c.config),
            "env_id": "hide/BallMaze-v0", "trained_on": "empty-maze", "training_command": "hide train controller",
            "config": {}, "seed": 1, "steps": 10, "episodes": 1, "wall_clock_s": 1.0}
    save_artifact(tmp_path / "c.safetensors", c.tensors(), meta)
    back = controller_from_artifact(load_artifact(tmp_path / "c.safetensors", kind="controller"))
    o, g = np.ones((3, 7)), np.ones((3, 2))
    assert np.array_equal(back.act(o, g), c.act(o, g))
    assert back.config.action_low == [-1.0, -2.0] and back.config.horizon == 40
