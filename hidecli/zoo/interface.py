"""The seam between the layers, as it is written into every artifact's `interface` field.

A planner proposes a subgoal *relative to the agent, in map cells*; the environment of the controller's
agent converts it into its own world units (`proj_inv`); the controller receives it relative to its own
position together with its body state. These two dataclasses are what a layer declares about itself;
`hidecli.zoo.compose.check_fit` compares them.

Required fields are the dataclass fields; any other key is kept verbatim (layer owners may record more,
e.g. `goal_threshold` or the planner's `propagation_steps`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from hidecli.errors import ArtifactError

KINDS = ("planner", "controller")
PLANNER_UNITS = "map cells"


@dataclass
class ControllerInterface:
    """What a control layer takes and gives."""

    obs_size: int
    """Size of the controller observation (body state without global position)."""
    obs_layout: str
    """Human-readable layout of that observation, e.g. "qpos[2:15] (13), qvel[0:14] (14)"."""
    action_size: int
    """Number of motor commands."""
    action_low: float | list[float]
    """Lower bound of each action (one number for all, or one per action)."""
    action_high: float | list[float]
    """Upper bound of each action."""
    subgoal_dim: int
    """Dimension of the relative subgoal it takes (2 for the navigation agents and the arm, 3 for the reacher)."""
    subgoal_units: str
    """Units of that subgoal, e.g. "world units (maze, 4 per block)", "m", "rad"."""
    horizon: int
    """H: atomic steps the controller gets per subgoal."""
    subgoal_frame: str = "relative"
    """Always "relative": the subgoal is relative to the agent's own planning position."""
    extra: dict[str, Any] = field(default_factory=dict)

    kind = "controller"


@dataclass
class PlannerInterface:
    """What a planning layer takes and gives."""

    map_ndim: int
    """2 for mazes and the arm's table, 3 for the reacher's joint-space grid."""
    map_channels: int
    """Channels of the planning map it reads (3: occupancy, goal, agent)."""
    subgoal_dim: int
    """Dimension of the subgoal it outputs (= map_ndim)."""
    horizon: int
    """H the planner was trained with (steps its controller got per subgoal)."""
    window: str
    """"learned", or a fixed window such as "fixed-5x5" (ablations)."""
    relative: bool = True
    """True: subgoals relative to the agent (HiDe); False: absolute map positions (HiDe-A)."""
    subgoal_units: str = PLANNER_UNITS
    """Always "map cells"; the environment converts them into the agent's world units."""
    extra: dict[str, Any] = field(default_factory=dict)

    kind = "planner"


_TYPES = {"controller": ControllerInterface, "planner": PlannerInterface}


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def interface_to_dict(iface: ControllerInterface | PlannerInterface | dict) -> dict[str, Any]:
    """The JSON-ready dict stored in an artifact (extra keys flattened in)."""
    if isinstance(iface, dict):
        return dict(iface)
    d = {f.name: getattr(iface, f.name) for f in dataclasses.fields(iface) if f.name != "extra"}
    d.update(iface.extra)
    return d


def interface_from_dict(kind: str, d: dict[str, Any],
                        where: str = "interface") -> ControllerInterface | PlannerInterface:
    """Validate an `interface` dict for a layer kind; raise ArtifactError naming the bad field.

    `where` prefixes messages (e.g. "zoo/ant/planner/v1-seed0.safetensors: interface").
    """
    if kind not in _TYPES:
        raise ArtifactError(f"{where}: unknown layer kind {kind!r} (expected planner or controller)")
    if not isinstance(d, dict):
        raise ArtifactError(f"{where}: must be an object, got {type(d).__name__}")
    cls = _TYPES[kind]
    names = [f.name for f in dataclasses.fields(cls) if f.name != "extra"]
    required = [f.name for f in dataclasses.fields(cls)
                if f.name != "extra" and f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING]
    for name in required:
        if name not in d:
            raise ArtifactError(f"{where}: missing field '{name}' of the {kind} interface")
    kwargs = {k: d[k] for k in names if k in d}
    extra = {k: v for k, v in d.items() if k not in names}
    iface = cls(**kwargs, extra=extra)

    def bad(name: str, why: str) -> ArtifactError:
        return ArtifactError(f"{where}.{name}: {why} (got {d.get(name)!r})")

    for name in ("subgoal_dim", "horizon"):
        if not _is_int(getattr(iface, name)) or getattr(iface, name) <= 0:
            raise bad(name, "must be a positive integer")
    if not isinstance(iface.subgoal_units, str) or not iface.subgoal_units:
        raise bad("subgoal_units", "must be a non-empty string")
    if isinstance(iface, ControllerInterface):
        for name in ("obs_size", "action_size"):
            if not _is_int(getattr(iface, name)) or getattr(iface, name) <= 0:
                raise bad(name, "must be a positive integer")
        if not isinstance(iface.obs_layout, str):
            raise bad("obs_layout", "must be a string")
        for name in ("action_low", "action_high"):
            v = getattr(iface, name)
            if isinstance(v, list):
                if len(v) != iface.action_size or not all(_is_num(x) for x in v):
                    raise bad(name, f"must be a number or {iface.action_size} numbers")
            elif not _is_num(v):
                raise bad(name, "must be a number or a list of numbers")
        if iface.subgoal_frame != "relative":
            raise bad("subgoal_frame", 'must be "relative"')
    else:
        if not _is_int(iface.map_ndim) or iface.map_ndim not in (2, 3):
            raise bad("map_ndim", "must be 2 or 3")
        if not _is_int(iface.map_channels) or iface.map_channels <= 0:
            raise bad("map_channels", "must be a positive integer")
        if iface.subgoal_dim != iface.map_ndim:
            raise bad("subgoal_dim", f"must equal map_ndim ({iface.map_ndim})")
        if not isinstance(iface.relative, bool):
            raise bad("relative", "must be true or false")
        if not isinstance(iface.window, str) or not iface.window:
            raise bad("window", "must be a non-empty string")
    return iface


def describe(iface: ControllerInterface | PlannerInterface) -> str:
    """One line a person reads, e.g. "2-D map, 3 channels -> relative subgoal in map cells, H=40, window learned"."""
    if isinstance(iface, PlannerInterface):
        frame = "relative" if iface.relative else "absolute"
        return (f"{iface.map_ndim}-D map, {iface.map_channels} channels -> {frame} {iface.subgoal_dim}-D subgoal "
                f"in {iface.subgoal_units}, H={iface.horizon}, window {iface.window}")
    lo, hi = iface.action_low, iface.action_high
    rng = f"[{lo}, {hi}]" if not isinstance(lo, list) else "per-action bounds"
    return (f"obs {iface.obs_size} ({iface.obs_layout}) + {iface.subgoal_dim}-D relative subgoal in "
            f"{iface.subgoal_units} -> {iface.action_size} actions in {rng}, H={iface.horizon}")
