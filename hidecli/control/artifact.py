"""A control layer as a zoo artifact (`hidecli.zoo.artifact`): tensors and interface.

Tensors: `actor.net.{0,2,4,6}.{weight,bias}`, `actor.scale`, `actor.offset`, `critic.net.{0,2,4,6}.*`
(the `Controller` state dict). The interface is a `ControllerInterface`; its extra key `network`
holds what rebuilds the networks (`hidden`, `layers`, `q_init`), so an artifact alone gives back the
`Controller`.
"""

from __future__ import annotations

from typing import Any

from hidecli.control.networks import Controller, ControllerConfig
from hidecli.errors import ArtifactError

SUBGOAL_UNITS = {"ball": "world units (maze, 4 per block)", "ant": "world units (maze, 4 per block)",
                 "arm": "m", "reacher": "rad"}


def controller_interface(cfg: ControllerConfig, obs_layout: str = "") -> dict[str, Any]:
    """The `interface` field of a controller artifact."""
    return {"obs_size": cfg.obs_dim, "obs_layout": obs_layout or f"controller_observation ({cfg.obs_dim})",
            "action_size": cfg.action_dim, "action_low": list(cfg.action_low), "action_high": list(cfg.action_high),
            "subgoal_dim": cfg.subgoal_dim, "subgoal_units": SUBGOAL_UNITS.get(cfg.agent, "world units"),
            "horizon": cfg.horizon, "subgoal_frame": "relative",
            "network": {"hidden": cfg.hidden, "layers": cfg.layers, "q_init": cfg.q_init}}


def config_from_interface(iface: dict[str, Any], agent: str = "") -> ControllerConfig:
    net = iface.get("network", {})
    n = int(iface["action_size"])

    def bounds(v):
        return [float(x) for x in v] if isinstance(v, list) else [float(v)] * n

    return ControllerConfig(obs_dim=int(iface["obs_size"]), action_dim=n, action_low=bounds(iface["action_low"]),
                            action_high=bounds(iface["action_high"]), subgoal_dim=int(iface["subgoal_dim"]),
                            hidden=int(net.get("hidden", 64)), layers=int(net.get("layers", 3)),
                            horizon=int(iface["horizon"]), q_init=float(net.get("q_init", 0.067)), agent=agent)


def expected_shapes(meta) -> dict[str, tuple[int, ...]]:
    """Tensor shapes a controller artifact must have (registered with the zoo)."""
    cfg = config_from_interface(meta.interface, meta.agent)
    return {k: tuple(v.shape) for k, v in Controller(cfg).state_dict().items()}


def controller_from_artifact(art) -> Controller:
    """The `Controller` of a loaded controller artifact."""
    if art.meta.kind != "controller":
        raise ArtifactError(f"{art.display}: is a {art.meta.kind}, not a controller")
    cfg = config_from_interface(art.meta.interface, art.meta.agent)
    return Controller.from_tensors(cfg, art.tensors)


def register() -> None:
    try:
        from hidecli.zoo.artifact import register_expected_shapes
    except ModuleNotFoundError:  # pragma: no cover - the zoo is not in this build
        return
    register_expected_shapes("controller", expected_shapes)
