"""Small synthetic artifacts (random tensors, plausible metadata) for tests and examples.

They carry real interfaces of hide's four agents, so `compose` treats them exactly like trained layers;
their tensors are random and their evaluation results made up (`description` says so).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from hidecli.envs.registration import ENV_IDS
from hidecli.zoo.artifact import ArtifactMeta, save_artifact
from hidecli.zoo.interface import ControllerInterface, PlannerInterface, interface_to_dict

H = 40

CONTROLLERS: dict[str, ControllerInterface] = {
    "ant": ControllerInterface(obs_size=27, obs_layout="qpos[2:15] (13), qvel[0:14] (14)", action_size=8,
                               action_low=-1.0, action_high=1.0, subgoal_dim=2,
                               subgoal_units="world units (maze, 4 per block)", horizon=H),
    "ball": ControllerInterface(obs_size=4, obs_layout="rot, vx, vy, omega", action_size=2, action_low=-1.0,
                                action_high=1.0, subgoal_dim=2, subgoal_units="world units (maze, 4 per block)",
                                horizon=H),
    "arm": ControllerInterface(obs_size=19, obs_layout="gripper and object state without object x, y",
                               action_size=7, action_low=-1.0, action_high=1.0, subgoal_dim=2, subgoal_units="m",
                               horizon=H),
    "reacher": ControllerInterface(obs_size=6, obs_layout="joint angles (3), joint velocities (3)", action_size=3,
                                   action_low=-1.0, action_high=1.0, subgoal_dim=3, subgoal_units="rad", horizon=H),
}
TRAINED_ON = {"ant": "complex-training", "ball": "complex-training", "arm": "arm-random", "reacher": "reacher-random"}


def planner_interface(agent: str, **overrides: Any) -> PlannerInterface:
    ndim = 3 if agent == "reacher" else 2
    kw: dict[str, Any] = dict(map_ndim=ndim, map_channels=3, subgoal_dim=ndim, horizon=H, window="learned")
    kw.update(overrides)
    return PlannerInterface(**kw)


def make_meta(agent: str = "ant", kind: str = "controller", version: int = 1, seed: int = 0,
              **overrides: Any) -> ArtifactMeta:
    """Plausible metadata for a layer of `agent`; `interface=` may be a dict of fields to override."""
    iface = interface_to_dict(CONTROLLERS[agent] if kind == "controller" else planner_interface(agent))
    iface.update(overrides.pop("interface", {}))
    fields: dict[str, Any] = dict(
        kind=kind, agent=agent, version=version, interface=iface, env_id=ENV_IDS[agent],
        trained_on=TRAINED_ON[agent],
        training_command=f"hide train {'hide' if kind == 'planner' else 'controller'} --agent {agent} --seed {seed}",
        config={"agent": agent, "seed": seed, "lr": 1e-3, "gamma": 0.98, "batch": 1024, "H": H},
        seed=seed, steps=1_000_000, episodes=2_000, wall_clock_s=3600.0,
        evaluation={"complex-training": {"success_rate": 0.9, "episodes": 500, "successes": 450},
                    "complex-flipped": {"success_rate": 0.8, "episodes": 500, "successes": 400}},
        description="synthetic test artifact: random tensors, made-up results")
    fields.update(overrides)
    return ArtifactMeta(**fields)


def make_tensors(meta: ArtifactMeta, generator_seed: int = 0) -> dict:
    """Random tensors shaped like that layer kind's network: as its owner registered
    (`register_expected_shapes`), else a small stand-in network."""
    import torch

    from hidecli.zoo.artifact import _EXPECTED_SHAPES
    from hidecli.zoo.zoo import _register_shape_hooks

    g = torch.Generator().manual_seed(generator_seed)
    _register_shape_hooks()
    if meta.kind in _EXPECTED_SHAPES:  # the layer's owner says what its tensors are: follow it
        spec = _EXPECTED_SHAPES[meta.kind](meta)
        return {name: torch.randn(*[4 if s is None else s for s in shape], generator=g) for name, shape in spec.items()}
    i = meta.interface
    if meta.kind == "controller":
        n_in = i["obs_size"] + i["subgoal_dim"]
        return {"actor.l1.weight": torch.randn(64, n_in, generator=g), "actor.l1.bias": torch.randn(64, generator=g),
                "actor.out.weight": torch.randn(i["action_size"], 64, generator=g),
                "actor.out.bias": torch.randn(i["action_size"], generator=g),
                "critic.l1.weight": torch.randn(64, n_in + i["action_size"], generator=g),
                "steps": torch.tensor(meta.steps, dtype=torch.int64)}
    k = (3,) * i["map_ndim"]
    return {"prop.conv1.weight": torch.randn(1, 1, *k, generator=g),
            "prop.conv2.weight": torch.randn(1, 1, *k, generator=g),
            "head.fc1.weight": torch.randn(64, 32, generator=g),
            "head.out.weight": torch.randn(i["map_ndim"] * 2, 64, generator=g).to(torch.float64)}


def make_artifact(path: str | Path, agent: str = "ant", kind: str = "controller", version: int = 1, seed: int = 0,
                  **overrides: Any) -> Path:
    meta = make_meta(agent, kind, version, seed, **overrides)
    return save_artifact(path, make_tensors(meta, generator_seed=version * 1000 + seed), meta)


def make_zoo(root: str | Path, layers: list[tuple[str, str, int, int]] | None = None) -> Path:
    """A zoo folder with synthetic layers [(agent, kind, version, seed), ...] (default: every agent's
    planner and controller v1 seed 0)."""
    root = Path(root)
    layers = layers or [(a, k, 1, 0) for a in CONTROLLERS for k in ("planner", "controller")]
    for agent, kind, version, seed in layers:
        make_artifact(root / agent / kind / f"v{version}-seed{seed}.safetensors", agent, kind, version, seed)
    return root
