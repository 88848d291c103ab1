"""A trained HiDe agent at test time: a planner over a controller, greedy, batched over environments.

This is what `hide eval` and `hide render` use. Per environment it keeps the current subgoal as a
**world** target; a new subgoal is planned when there is none, when the agent reached it
(``max_i |pos_i − target_i| < env.subgoal_threshold``) or after H atomic steps, exactly as a test
episode of `hidecli.training.hierarchy` does (the top level is not limited in attempts: it plans until
the episode ends). The planner sees the environment's `map` observation and the agent's map position;
its subgoal (relative, in map cells) becomes ``target = env.proj_inv(env.proj(pos) + subgoal)``; the
controller sees ``env.controller_observation(obs)`` and ``target − pos`` every step.

    agent = HierarchicalAgent.from_run("runs/hide-ball-1")        # best layers of a training run
    agent = HierarchicalAgent.from_refs("ball", "ant")            # zoo: a ball planner, an ant controller
    agent.reset(len(envs))
    actions = agent.act(envs, observations)                       # (n, action_dim)
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from hidecli.control import Controller
from hidecli.errors import HideError


def needs_new_subgoal(target, age: int, pos: np.ndarray, threshold: float, horizon: int) -> bool:
    """The planner proposes again when there is no subgoal, the controller has spent its H steps on it,
    or it is reached (L-infinity within the subgoal threshold). One rule for HierarchicalAgent and the
    evaluation's HierarchicalPolicy."""
    return target is None or age >= horizon or float(np.max(np.abs(pos - target))) < threshold


class HierarchicalAgent:
    """A planner and a controller composed through the relative-subgoal seam (greedy)."""

    def __init__(self, planner: Any, controller: Controller, horizon: int | None = None):
        self.planner = planner
        self.controller = controller
        self.horizon = int(horizon if horizon is not None else controller.config.horizon)
        self.targets: list[np.ndarray | None] = []
        self.steps: np.ndarray = np.zeros(0, dtype=np.int64)
        self.subgoals_planned: np.ndarray = np.zeros(0, dtype=np.int64)

    # ------------------------------------------------------------------ loading
    @classmethod
    def from_run(cls, run_dir: str | os.PathLike, which: str = "best") -> "HierarchicalAgent":
        """The layers a training run wrote (`best/` or `final/`); a planner-mode run's controller is the
        one it was trained over (unless it fine-tuned its own)."""
        from hidecli.training.planner_level import planner_from_artifact
        from hidecli.training.runs import Run, load_controller
        from hidecli.zoo.artifact import load_artifact

        run = Run.open(run_dir)
        mode, cfg = run.read_config()
        folder = Path(run_dir) / which
        if mode == "controller":
            raise HideError(f"{run_dir}: a controller-only run has no planner; compose it with one "
                            "(HierarchicalAgent.from_refs(planner, controller))")
        pf = folder / "planner.safetensors"
        if not pf.is_file():
            raise HideError(f"{pf}: missing (the run has not written {which}/ yet)")
        planner = planner_from_artifact(load_artifact(pf, kind="planner"))
        cf = folder / "controller.safetensors"
        if cf.is_file():
            from hidecli.control.artifact import controller_from_artifact

            controller = controller_from_artifact(load_artifact(cf, kind="controller"))
        else:
            controller = load_controller(cfg.controller)
        return cls(planner, controller)

    @classmethod
    def from_refs(cls, planner_ref: str | os.PathLike, controller_ref: str | os.PathLike) -> "HierarchicalAgent":
        """A planner and a controller from zoo references, artifact files or run folders."""
        from hidecli.training.planner_level import planner_from_artifact
        from hidecli.training.runs import load_controller
        from hidecli.zoo.artifact import load_artifact

        p = Path(planner_ref)
        if p.is_dir() and (p / "config.json").is_file():
            for sub in ("best", "final"):
                if (p / sub / "planner.safetensors").is_file():
                    p = p / sub / "planner.safetensors"
                    break
            else:
                raise HideError(f"{planner_ref}: this run has no planner layer")
            planner = planner_from_artifact(load_artifact(p, kind="planner"))
        else:
            planner = planner_from_artifact(load_artifact(str(planner_ref), kind="planner"))
        return cls(planner, load_controller(controller_ref))

    # ------------------------------------------------------------------ acting
    def reset(self, n: int = 1) -> None:
        """Forget all subgoals; call at the start of every batch of episodes (or `reset_one` per env)."""
        self.targets = [None] * int(n)
        self.steps = np.zeros(int(n), dtype=np.int64)
        self.subgoals_planned = np.zeros(int(n), dtype=np.int64)

    def reset_one(self, i: int) -> None:
        """Forget environment i's subgoal (its episode restarted)."""
        self.targets[i] = None
        self.steps[i] = 0

    def _propose(self, maps: np.ndarray, pos: np.ndarray) -> np.ndarray:
        out = np.asarray(self.planner.act(maps, pos), dtype=np.float64)
        cfg = getattr(self.planner, "config", None)
        if cfg is not None and getattr(cfg, "relative", True) is False:
            out = out - pos
        return out

    def act(self, envs: Sequence[Any], observations: Sequence[dict]) -> np.ndarray:
        """Greedy actions (n, action_dim) for n environments and their current observations."""
        n = len(envs)
        if len(self.targets) != n:
            self.reset(n)
        pos = [np.asarray(o["achieved_goal"], dtype=np.float64) for o in observations]
        replan = [i for i in range(n) if needs_new_subgoal(self.targets[i], self.steps[i], pos[i],
                                                           envs[i].unwrapped.subgoal_threshold, self.horizon)]
        if replan:
            u = [envs[i].unwrapped for i in replan]
            maps = np.stack([observations[i]["map"] for i in replan])
            pos_m = np.stack([ui.proj(pos[i]) for ui, i in zip(u, replan)])
            rel = self._propose(maps, pos_m)
            for k, i in enumerate(replan):
                self.targets[i] = u[k].proj_inv(pos_m[k] + rel[k])
                self.steps[i] = 0
                self.subgoals_planned[i] += 1
        body = np.stack([envs[i].unwrapped.controller_observation(observations[i]["observation"]) for i in range(n)])
        rel_w = np.stack([self.targets[i] - pos[i] for i in range(n)])
        self.steps += 1
        return self.controller.act(body, rel_w)

    def subgoal(self, i: int = 0) -> np.ndarray | None:
        """Environment i's current subgoal (world units), e.g. for `env.set_subgoal` when rendering."""
        return None if not self.targets or self.targets[i] is None else self.targets[i].copy()

    def run_episode(self, env, *, seed: int | None = None, options: dict | None = None, show_subgoal: bool = False,
                    frames: list | None = None) -> dict[str, Any]:
        """One greedy episode in one environment: {"success", "steps", "subgoals"}; with `frames`, the
        rendered RGB frames are appended (needs render support)."""
        obs, _ = env.reset(seed=seed, options=options)
        self.reset(1)
        u = env.unwrapped
        steps, success = 0, False
        while True:
            a = self.act([env], [obs])[0]
            if show_subgoal:
                u.set_subgoal(self.targets[0])
            if frames is not None:
                frames.append(u.render_frame())
            obs, _, terminated, truncated, info = env.step(a)
            steps += 1
            success = bool(info.get("is_success", False))
            if terminated or truncated:
                break
        if frames is not None:
            frames.append(u.render_frame())
        return {"success": success, "steps": steps, "subgoals": int(self.subgoals_planned[0])}
