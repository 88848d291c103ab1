"""Training configurations: one dataclass per mode, every field with a one-line docstring (SPEC §6).

* `ControllerTrainConfig`: the control layer alone, on random relative subgoals in an open arena.
* `PlannerTrainConfig`: the planning layer over a given controller (frozen, or fine-tuned).
* `HiDeTrainConfig`: both layers end to end, as in the paper.

The defaults are the paper's (appendix B.4.3) where it says, the authors' code's (reference facts §3–5)
where it is silent. The CLI builds its options from these fields (`hide train MODE --help` shows the
docstrings) and every run folder stores its config as JSON (`config.json`), so a run can be reproduced
from its folder alone.

Exploration, as the authors did it (facts §3.3, §4): with probability `*_random_prob` an action (or a
subgoal) is drawn uniformly from its range; otherwise Gaussian noise is added to the greedy output with
std = noise × half-range: the action half-range for the controller (±1 → std 0.1), and **half the map
size in map cells** per axis for the planner (a 24 × 24 map → std 0.05 × 12 = 0.6 cells; the authors used
0.05 × their subgoal half-range, 0.5 world units on the complex maze).
"""

from __future__ import annotations

import ast
import inspect
import textwrap
from dataclasses import asdict, dataclass
from typing import Any

from hidecli.errors import HideError, refuse_unknown_fields

MODES = ("controller", "planner", "hide")


@dataclass
class _CommonConfig:
    agent: str = "ball"
    """Agent whose environment to train in: ball or ant."""
    layout: str = "empty-maze"
    """Layout to train on: a named layout or a path to a layout file."""
    seed: int = 1
    """Seed of everything (python, numpy, torch, the environments)."""
    steps: int = 500_000
    """Training budget in atomic environment steps (evaluation steps are not counted)."""
    max_episodes: int = 0
    """Stop after this many training episodes as well (0: no limit)."""
    horizon: int = 40
    """H: atomic steps per subgoal attempt, and the top level's attempts per training episode."""
    gamma: float = 0.98
    """Discount of every level."""
    batch_size: int = 1024
    """Transitions per gradient update."""
    updates_per_episode: int = 40
    """Gradient updates per level after each training episode."""
    learning_starts: int = 256
    """A level starts learning once its buffer holds this many transitions."""
    buffer_episodes: int = 500
    """Replay buffers are sized to hold this many episodes."""
    her_goals: int = 2
    """HER: relabelled copies stored per transition."""
    her_strategy: str = "future"
    """HER goal choice: 'future' (uniform over later achieved positions) or 'future-final' (one future, one final, as the authors' code)."""
    control_lr: float = 1e-3
    """Adam learning rate of the controller's actor and critic."""
    control_tau: float = 0.05
    """Soft target update rate of the controller (targets start as copies)."""
    control_noise: float = 0.1
    """Controller exploration: Gaussian std as a fraction of the action half-range."""
    control_random_prob: float = 0.2
    """Controller exploration: probability of a uniformly random action instead."""
    eval_every: int = 100
    """Evaluate after every this many training episodes (0: never)."""
    eval_episodes: int = 100
    """Test episodes per evaluation (greedy, no learning)."""
    checkpoint_minutes: float = 5.0
    """Write a checkpoint at least this often (also at each evaluation and on SIGINT/SIGTERM)."""
    save_replay: bool = False
    """Store the replay buffers in checkpoints (exact resume; larger files). Otherwise they are refilled."""
    threads: int = 1
    """Torch CPU threads (1 is fastest when the simulation shares the cores)."""

    @property
    def mode(self) -> str:
        raise NotImplementedError

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]):
        refuse_unknown_fields(cls, d, f"{cls.__name__}: unknown fields")
        return cls(**d)

    def validate(self) -> None:
        if self.agent not in ("ball", "ant", "arm", "reacher"):
            raise HideError(f"--agent {self.agent}: not an agent (ball, ant, arm, reacher)")
        if self.steps <= 0:
            raise HideError(f"--steps {self.steps}: must be positive")
        if self.horizon < 1:
            raise HideError(f"--horizon {self.horizon}: must be at least 1")
        if self.her_strategy not in ("future", "future-final"):
            raise HideError(f"--her-strategy {self.her_strategy}: 'future' or 'future-final'")
        if self.her_goals < 0:
            raise HideError(f"--her-goals {self.her_goals}: must be >= 0")
        if self.batch_size < 1 or self.buffer_episodes < 1:
            raise HideError("--batch-size and --buffer-episodes must be positive")


@dataclass
class ControllerTrainConfig(_CommonConfig):
    """Train the control layer alone on random relative subgoals in an open arena."""

    subgoal_range: float = 4.0
    """Random subgoals are drawn uniformly within ± this many world units of the agent, per axis."""
    subgoal_margin: int = 1
    """Random subgoals keep this many map cells between their cell and any wall."""
    subgoals_per_episode: int = 10
    """Subgoal attempts per training episode (also capped by the layout's episode length)."""

    @property
    def mode(self) -> str:
        return "controller"


@dataclass
class _PlannerParams(_CommonConfig):
    layout: str = "complex-training"
    """Layout to train on: a named layout or a path to a layout file."""
    planner_lr: float = 1e-3
    """Adam learning rate of the planner's value propagation and window networks."""
    planner_tau: float = 0.05
    """Soft target update rate of the planner (targets start as copies)."""
    planner_noise: float = 0.05
    """Planner exploration: Gaussian std as a fraction of half the map size, in map cells."""
    planner_random_prob: float = 0.2
    """Planner exploration: probability of a uniformly random subgoal on the map instead."""
    subgoal_test_prob: float = 0.3
    """λ: probability that a subgoal is tested (controller greedy; a miss is penalised by −H)."""
    planner_k: int = 35
    """Value propagation iterations (K)."""
    planner_window: str = "learned"
    """Attention window: 'learned' (HiDe), or a fixed '3', '5', '9' (ablations)."""
    planner_window_crop: int = 3
    """Side of the value-map crop the learned window's network sees (0: the whole map)."""
    planner_absolute: bool = False
    """Use absolute instead of relative positions (the HiDe-A ablation)."""

    @classmethod
    def from_dict(cls, d: dict[str, Any]):
        # runs and layers saved before the field existed trained a 5-cell crop, the default then
        return super().from_dict({"planner_window_crop": 5, **d})

    def validate(self) -> None:
        super().validate()
        if not 0.0 <= self.subgoal_test_prob <= 1.0:
            raise HideError(f"--subgoal-test-prob {self.subgoal_test_prob}: must be in [0, 1]")
        if self.planner_window not in ("learned", "3", "5", "9"):
            raise HideError(f"--planner-window {self.planner_window}: 'learned', '3', '5' or '9'")
        if self.planner_window_crop < 0:
            raise HideError(f"--planner-window-crop {self.planner_window_crop}: must be >= 0")


@dataclass
class PlannerTrainConfig(_PlannerParams):
    """Train the planning layer over a given controller (frozen, or fine-tuned with --finetune)."""

    controller: str = ""
    """The controller to plan for: a zoo reference, a controller .safetensors file or a training run."""
    finetune: bool = False
    """Keep training the controller too (with exploration), instead of keeping it frozen and greedy."""

    @property
    def mode(self) -> str:
        return "planner"

    def validate(self) -> None:
        super().validate()
        if not self.controller:
            raise HideError("--controller is required: a zoo reference, a .safetensors file or a run folder")


@dataclass
class HiDeTrainConfig(_PlannerParams):
    """Train both layers end to end (HiDe, Algorithm 1 with k = 2)."""

    @property
    def mode(self) -> str:
        return "hide"


CONFIGS = {"controller": ControllerTrainConfig, "planner": PlannerTrainConfig, "hide": HiDeTrainConfig}
TrainConfig = ControllerTrainConfig | PlannerTrainConfig | HiDeTrainConfig


def config_from_dict(mode: str, d: dict[str, Any]) -> TrainConfig:
    if mode not in CONFIGS:
        raise HideError(f"unknown training mode {mode!r} (one of {', '.join(MODES)})")
    return CONFIGS[mode].from_dict(d)


def field_docs(cls: type) -> dict[str, str]:
    """The one-line docstring under each dataclass field (subclasses override their bases)."""
    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if klass is object or not hasattr(klass, "__dataclass_fields__"):
            continue
        try:
            src = textwrap.dedent(inspect.getsource(klass))
        except (OSError, TypeError):
            continue
        body = ast.parse(src).body[0].body  # type: ignore[attr-defined]
        for a, b in zip(body, body[1:]):
            if isinstance(a, ast.AnnAssign) and isinstance(a.target, ast.Name) and \
                    isinstance(b, ast.Expr) and isinstance(b.value, ast.Constant) and isinstance(b.value.value, str):
                docs[a.target.id] = b.value.value.strip()
    return docs
