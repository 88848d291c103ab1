"""Hierarchical training: the appendix's Algorithm 1 with k = 2 levels, one readable function per level.

    train()            the outer loop: episodes, learning, evaluation, checkpoints, stop on a signal
    run_episode()      level 1 (planning): propose a subgoal, let level 0 try it, store what happened
    control_level()    level 0 (control): up to H atomic steps towards one subgoal
    learn()            40 updates per learning level after each training episode
    evaluate()         greedy test episodes, no learning

Three modes share this one path; they differ only in who proposes subgoals and who learns:

| mode         | level 1 proposes                     | level 1 learns | level 0 learns          |
|--------------|--------------------------------------|----------------|-------------------------|
| `controller` | random relative subgoals (open arena)| –              | yes                     |
| `planner`    | the planner                          | yes            | only with `--finetune`  |
| `hide`       | the planner                          | yes            | yes                     |

The seam: level 1 proposes a subgoal relative to the agent **in map cells**; ``target = env.proj_inv(
env.proj(pos) + rel)`` is the world point it names; level 0 sees ``target − pos`` (world units),
recomputed after every atomic step, so the target stays fixed in the world. Level 0 succeeds when
``max_i |pos_i − target_i| < env.subgoal_threshold`` (half the goal threshold); its reward is −1 per
step, 0 (and done) when it succeeds.

Training episodes: level 1 has H attempts (`subgoals_per_episode` in controller mode), each of at most H
atomic steps, and the episode also ends when the goal is reached or the environment truncates. Test
episodes (planner modes) are not limited by attempts: they run until the goal is reached or the
layout's `max_steps`. In controller mode a test episode is one greedy attempt at one random subgoal
(success = reached within H steps); the evaluation environment is reset at the start of each
evaluation, so evaluations are reproducible and a checkpoint never needs mid-episode physics state.

Subgoal testing (planner modes): with probability λ a proposed subgoal is tested; the controller acts
greedily and, if it misses, a penalty transition (−H, done) is stored for level 1. Exploration: the
controller adds Gaussian noise of `control_noise` × action half-range (or, with `control_random_prob`,
acts uniformly at random) unless the subgoal is tested or the controller is frozen; the planner adds
Gaussian noise of `planner_noise` × half the map size in cells (or, with `planner_random_prob`, proposes
a uniformly random map position). Walls are not excluded from exploratory subgoals (penalties and
hindsight actions teach the planner about them).
"""

from __future__ import annotations

import math
import signal
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch

from hidecli.control import Controller, ControllerConfig
from hidecli.errors import HideError
from hidecli.seeding import capture_rng_state, restore_rng_state, seed_everything
from hidecli.training.config import TrainConfig
from hidecli.training.ddpg import DDPG
from hidecli.training.replay import ControllerReplay, PlannerReplay


# ---------------------------------------------------------------------------------------------------- state
@dataclass
class Counters:
    """Everything that counts; stored in every checkpoint."""

    steps: int = 0
    episodes: int = 0
    eval_steps: int = 0
    controller_updates: int = 0
    planner_updates: int = 0
    evaluations: int = 0
    best_eval: float = -1.0
    best_episode: int = -1
    last_eval: float = -1.0
    wall_s: float = 0.0


@dataclass
class Attempt:
    """What one subgoal attempt (level 0) did."""

    steps: int
    reached: bool
    goal_reached: bool
    terminated: bool
    truncated: bool


@dataclass
class EpisodeStats:
    steps: int = 0
    attempts: int = 0
    reached: int = 0
    penalties: int = 0
    success: float = 0.0


@dataclass
class Levels:
    """The two levels, their learners and buffers, the environments and the run's RNG."""

    cfg: TrainConfig
    env: Any
    eval_env: Any
    rng: np.random.Generator
    controller: Controller
    ddpg: DDPG | None
    controller_replay: ControllerReplay | None
    proposer: Any  # RandomSubgoals or a planner level (see hidecli.training.planner_level)
    planner_replay: PlannerReplay | None
    counters: Counters = field(default_factory=Counters)
    timers: dict[str, float] = field(default_factory=lambda: dict.fromkeys(
        ("env", "control_act", "control_update", "planner_act", "planner_update"), 0.0))

    @property
    def mode(self) -> str:
        return self.cfg.mode

    @property
    def planner_learns(self) -> bool:
        return self.planner_replay is not None

    @property
    def controller_learns(self) -> bool:
        return self.ddpg is not None


# ---------------------------------------------------------------------------------------------------- level 0
def control_level(lv: Levels, env, obs: dict, target: np.ndarray, *, explore: bool, store: bool,
                  stop_at_goal: bool) -> tuple[dict, Attempt]:
    """Up to H atomic steps towards the world point `target`; store the steps and close the HER window."""
    cfg, ctrl, rng, timers = lv.cfg, lv.controller, lv.rng, lv.timers
    thr = env.subgoal_threshold
    noise = cfg.control_noise if explore else 0.0
    rand_p = cfg.control_random_prob if explore else 0.0
    replay = lv.controller_replay if store else None
    pos = obs["achieved_goal"]
    body = env.controller_observation(obs["observation"])
    reached = goal = terminated = truncated = False
    steps = 0
    perf = time.perf_counter
    for _ in range(cfg.horizon):
        t0 = perf()
        action = ctrl.act(body, target - pos, noise, rng, rand_p)
        t1 = perf()
        obs, _, terminated, truncated, info = env.step(action)
        t2 = perf()
        timers["control_act"] += t1 - t0
        timers["env"] += t2 - t1
        steps += 1
        next_pos = obs["achieved_goal"]
        next_body = env.controller_observation(obs["observation"])
        if replay is not None:
            replay.add_step(body, action, next_body, pos, next_pos)
        pos, body = next_pos, next_body
        reached = bool(np.max(np.abs(pos - target)) < thr)
        goal = bool(info.get("is_success", False))
        if reached or terminated or truncated or (stop_at_goal and goal):
            break
    if replay is not None:
        replay.close_window(target, rng)
    return obs, Attempt(steps, reached, goal, bool(terminated), bool(truncated))


# ---------------------------------------------------------------------------------------------------- level 1
def run_episode(lv: Levels, env, *, train: bool) -> EpisodeStats:
    """One episode of the top level: subgoal attempts until the episode ends (Algorithm 1, level 1)."""
    cfg, rng = lv.cfg, lv.rng
    planner_mode = lv.mode != "controller"
    obs, _ = env.reset(options=_layout_option(env, lv.counters.episodes) if train else None)
    store_planner = train and lv.planner_learns
    map_id = lv.planner_replay.add_map(obs["map"][0]) if store_planner else -1
    if not train:
        limit = math.inf
    elif planner_mode:
        limit = cfg.horizon
    else:
        limit = cfg.subgoals_per_episode
    stats = EpisodeStats()
    while stats.attempts < limit:
        pos_w = obs["achieved_goal"]
        pos_m = env.proj(pos_w)
        rel = propose(lv, env, obs, explore=train)
        target = env.proj_inv(pos_m + rel)
        tested = train and planner_mode and rng.random() < cfg.subgoal_test_prob
        obs, att = control_level(lv, env, obs, target, explore=train and lv.controller_learns and not tested,
                                 store=train and lv.controller_learns, stop_at_goal=planner_mode)
        if store_planner:
            next_w = obs["achieved_goal"]
            goal_w = obs["desired_goal"]
            lv.planner_replay.add_attempt(map_id, pos_m, rel, env.proj(next_w), pos_w, next_w, env.proj(goal_w),
                                          goal_w, reached=att.reached, tested=tested)
        stats.attempts += 1
        stats.steps += att.steps
        stats.reached += int(att.reached)
        stats.penalties += int(tested and not att.reached)
        if att.terminated or att.truncated or (planner_mode and att.goal_reached):
            stats.success = float(att.goal_reached)
            break
    if store_planner:
        lv.planner_replay.close_episode(rng)
    if not planner_mode:
        stats.success = stats.reached / max(1, stats.attempts)
    return stats


def propose(lv: Levels, env, obs: dict, *, explore: bool) -> np.ndarray:
    """Level 1's action: a subgoal relative to the agent, in map cells (with exploration when training)."""
    cfg, rng = lv.cfg, lv.rng
    t0 = time.perf_counter()
    if lv.mode == "controller":
        rel = lv.proposer.propose(env, obs, rng)
    else:
        pos_m = env.proj(obs["achieved_goal"])
        rel = np.asarray(lv.proposer.propose(obs["map"][None], pos_m[None])[0], dtype=np.float64)
        if explore:
            shape = np.asarray(env.map_shape, dtype=np.float64)
            if rng.random() < cfg.planner_random_prob:
                rel = rng.uniform(0.0, shape) - pos_m
            else:
                rel = rel + rng.normal(0.0, 1.0, rel.shape) * (cfg.planner_noise * shape / 2.0)
                rel = np.clip(pos_m + rel, 0.0, shape - 1e-6) - pos_m
    lv.timers["planner_act"] += time.perf_counter() - t0
    return rel


class RandomSubgoals:
    """Controller mode's level 1: a uniformly random relative subgoal within ±`range` world units per axis,
    whose map cell keeps `margin` free cells to every wall (so a body of the agent's size can reach it)."""

    def __init__(self, world_range: float, margin: int = 1, tries: int = 100):
        self.world_range = float(world_range)
        self.margin = int(margin)
        self.tries = int(tries)
        self._safe: dict[bytes, np.ndarray] = {}

    def safe_cells(self, occupancy: np.ndarray) -> np.ndarray:
        key = occupancy.tobytes()
        if key not in self._safe:
            free = occupancy > 0.5
            safe = free.copy()
            m = self.margin
            if m > 0:
                padded = np.pad(free, m, constant_values=False)
                for offs in np.ndindex(*(2 * m + 1,) * free.ndim):
                    sl = tuple(slice(o, o + n) for o, n in zip(offs, free.shape))
                    safe &= padded[sl]
            self._safe[key] = safe
        return self._safe[key]

    def propose(self, env, obs: dict, rng: np.random.Generator) -> np.ndarray:
        safe = self.safe_cells(obs["map"][0])
        pos = obs["achieved_goal"]
        hi = np.asarray(safe.shape) - 1
        for _ in range(self.tries):
            d = rng.uniform(-self.world_range, self.world_range, pos.shape)
            cell = np.floor(env.proj(pos + d)).astype(np.int64)
            if np.all(cell >= 0) and np.all(cell <= hi) and safe[tuple(cell)]:
                return env.proj_vec(d)
        return np.zeros(len(safe.shape))


def _layout_option(env, episode: int) -> dict | None:
    """Training on a layout set: episode k uses layout k mod n (explicit, so resuming needs no env state)."""
    n = len(getattr(env, "layouts", ()))
    return {"layout": episode % n} if n > 1 else None


# ---------------------------------------------------------------------------------------------------- learning
def learn(lv: Levels) -> dict[str, float]:
    """After a training episode: `updates_per_episode` updates per learning level whose buffer is warm."""
    cfg, logs = lv.cfg, {}
    if lv.ddpg is not None and len(lv.controller_replay) >= cfg.learning_starts:
        t0 = time.perf_counter()
        logs.update({f"controller_{k}": v for k, v in
                     lv.ddpg.train(lv.controller_replay, lv.rng, cfg.updates_per_episode, cfg.batch_size).items()})
        lv.counters.controller_updates += cfg.updates_per_episode
        lv.timers["control_update"] += time.perf_counter() - t0
    if lv.planner_replay is not None and len(lv.planner_replay) >= cfg.learning_starts:
        t0 = time.perf_counter()
        logs.update({f"planner_{k}": v for k, v in
                     lv.proposer.train(lv.planner_replay, lv.rng, cfg.updates_per_episode, cfg.batch_size).items()})
        lv.counters.planner_updates += cfg.updates_per_episode
        lv.timers["planner_update"] += time.perf_counter() - t0
    return logs


def evaluate(lv: Levels, episodes: int) -> float:
    """Success rate of `episodes` greedy test episodes in the evaluation environment."""
    env = lv.eval_env
    if lv.mode != "controller":
        results = [run_episode(lv, env, train=False) for _ in range(episodes)]
        lv.counters.eval_steps += sum(r.steps for r in results)
        return float(np.mean([r.success for r in results])) if results else 0.0
    obs, _ = env.reset()
    reached = 0
    for _ in range(episodes):
        rel = lv.proposer.propose(env, obs, lv.rng)
        target = env.proj_inv(env.proj(obs["achieved_goal"]) + rel)
        obs, att = control_level(lv, env, obs, target, explore=False, store=False, stop_at_goal=False)
        lv.counters.eval_steps += att.steps
        reached += int(att.reached)
        if att.terminated or att.truncated:
            obs, _ = env.reset()
    return reached / max(1, episodes)


# ---------------------------------------------------------------------------------------------------- building
def make_training_env(cfg: TrainConfig):
    from hidecli.envs import make_env

    return make_env(cfg.agent, cfg.layout, terminate_on_success=cfg.mode != "controller")


def build_levels(cfg: TrainConfig, rng: np.random.Generator, *, env_factory: Callable | None = None,
                 planner_factory: Callable | None = None) -> Levels:
    """Environments, networks, learners and buffers for a config (call after seeding)."""
    cfg.validate()
    env = (env_factory or make_training_env)(cfg)
    eval_env = (env_factory or make_training_env)(cfg)
    env.reset(seed=cfg.seed)
    eval_env.reset(seed=cfg.seed + 1_000_003)
    max_steps = max(lay.max_steps for lay in getattr(env, "layouts", [env.layout]))
    planner_mode = cfg.mode != "controller"
    if cfg.mode == "planner":
        from hidecli.training.runs import load_controller

        controller = load_controller(cfg.controller)
        check_controller_fits(controller, env, cfg)
    else:
        controller = Controller(ControllerConfig.for_env(env, horizon=cfg.horizon))
    learns = cfg.mode != "planner" or cfg.finetune
    ddpg = DDPG(controller, lr=cfg.control_lr, gamma=cfg.gamma, tau=cfg.control_tau) if learns else None
    controller_replay = None
    if learns:
        attempts = cfg.horizon if planner_mode else cfg.subgoals_per_episode
        episode_steps = min(max_steps, attempts * cfg.horizon)
        controller_replay = ControllerReplay(
            controller.config.obs_dim, controller.config.action_dim, env.goal_dim,
            threshold=env.subgoal_threshold, episodes=cfg.buffer_episodes, max_steps=episode_steps,
            window=cfg.horizon, her_goals=cfg.her_goals, strategy=cfg.her_strategy)
    planner_replay = None
    if planner_mode:
        if planner_factory is None:
            from hidecli.training.planner_level import make_planner_level as planner_factory
        proposer = planner_factory(cfg, env)
        planner_replay = PlannerReplay(env.map_shape, env.goal_dim, threshold=env.success_threshold,
                                       penalty=-float(cfg.horizon), episodes=cfg.buffer_episodes,
                                       max_attempts=cfg.horizon, her_goals=cfg.her_goals,
                                       strategy=cfg.her_strategy)
    else:
        proposer = RandomSubgoals(cfg.subgoal_range, cfg.subgoal_margin)
    return Levels(cfg, env, eval_env, rng, controller, ddpg, controller_replay, proposer, planner_replay)


def check_controller_fits(controller: Controller, env, cfg: TrainConfig) -> None:
    c = controller.config
    want = (env.controller_observation_dim, env.action_space.shape[0], env.goal_dim)
    got = (c.obs_dim, c.action_dim, c.subgoal_dim)
    if want != got:
        raise HideError(f"--controller {cfg.controller}: it takes observations of {got[0]}, gives {got[1]} actions "
                        f"and {got[2]}-D subgoals; the {cfg.agent} needs {want[0]}, {want[1]} and {want[2]}-D")
    if c.horizon != cfg.horizon:
        raise HideError(f"--controller {cfg.controller}: trained with H={c.horizon}, this run uses "
                        f"--horizon {cfg.horizon}")


# ---------------------------------------------------------------------------------------------------- state I/O
def levels_state(lv: Levels, *, with_replay: bool) -> tuple[dict[str, torch.Tensor], dict[str, Any],
                                                             dict[str, torch.Tensor] | None]:
    """(tensors, JSON meta, replay tensors or None) of everything a resume needs."""
    rng_state, torch_rng = capture_rng_state(lv.rng)
    tensors: dict[str, torch.Tensor] = {f"controller.{k}": v for k, v in lv.controller.tensors().items()}
    tensors["rng.torch"] = torch_rng
    meta: dict[str, Any] = {"counters": asdict(lv.counters), "rng": rng_state,
                            "env_rng": [_env_rng(lv.env), _env_rng(lv.eval_env)],
                            "timers": dict(lv.timers)}
    if lv.ddpg is not None:
        t, m = lv.ddpg.state("ddpg")
        tensors.update(t)
        meta["ddpg"] = m
    if lv.mode != "controller":
        t, m = lv.proposer.state()
        tensors.update({f"planner.{k}": v for k, v in t.items()})
        meta["planner"] = m
    replay = None
    if with_replay:
        replay, rmeta = {}, {}
        if lv.controller_replay is not None:
            t, rmeta["controller"] = lv.controller_replay.state()
            replay.update(t)
        if lv.planner_replay is not None:
            t, rmeta["planner"] = lv.planner_replay.state()
            replay.update(t)
        meta["replay"] = rmeta
    return tensors, meta, replay


def load_levels_state(lv: Levels, tensors: dict[str, torch.Tensor], meta: dict[str, Any],
                      replay: dict[str, torch.Tensor] | None) -> bool:
    """Inverse of `levels_state`; returns whether the replay buffers were restored."""
    lv.controller.load_tensors({k[len("controller."):]: v for k, v in tensors.items() if k.startswith("controller.")})
    if lv.ddpg is not None:
        lv.ddpg.load_state(tensors, meta["ddpg"], "ddpg")
    if lv.mode != "controller":
        lv.proposer.load_state({k[len("planner."):]: v for k, v in tensors.items() if k.startswith("planner.")},
                               meta["planner"])
    lv.counters = Counters(**meta["counters"])
    lv.timers.update(meta.get("timers", {}))
    restore_rng_state(meta["rng"], tensors["rng.torch"], lv.rng)
    for env, st in zip((lv.env, lv.eval_env), meta["env_rng"]):
        env.np_random.bit_generator.state = st
    restored = False
    if replay is not None and "replay" in meta:
        if lv.controller_replay is not None and "controller" in meta["replay"]:
            lv.controller_replay.load_state(replay, meta["replay"]["controller"])
        if lv.planner_replay is not None and "planner" in meta["replay"]:
            lv.planner_replay.load_state(replay, meta["replay"]["planner"])
        restored = True
    return restored


def _env_rng(env) -> dict:
    from hidecli.seeding import generator_state

    return generator_state(env.np_random)


# ---------------------------------------------------------------------------------------------------- outer loop
@dataclass
class TrainResult:
    run_dir: Path
    counters: Counters
    finished: bool
    """True when the budget was used up; False when stopped early (signal, stop_after)."""
    stop_reason: str = ""


class _Stop:
    """Set by SIGINT/SIGTERM: the loop finishes its episode, checkpoints and returns. A second signal
    interrupts at once (the work since the last checkpoint is lost)."""

    def __init__(self):
        self.reason = ""
        self._old: dict[int, Any] = {}

    def __bool__(self) -> bool:
        return bool(self.reason)

    def _handle(self, signum, frame):
        if self.reason:
            raise KeyboardInterrupt
        self.reason = signal.Signals(signum).name

    def install(self) -> None:
        import threading

        if threading.current_thread() is not threading.main_thread():
            return
        for s in (signal.SIGINT, signal.SIGTERM):
            self._old[s] = signal.signal(s, self._handle)

    def uninstall(self) -> None:
        for s, h in self._old.items():
            signal.signal(s, h)
        self._old = {}


def train(cfg: TrainConfig, run, *, resume: bool = False, on_progress: Callable[[dict], None] | None = None,
          stop_after: int | None = None, env_factory: Callable | None = None,
          planner_factory: Callable | None = None) -> TrainResult:
    """Train `cfg` into the run folder `run` (a `hidecli.training.runs.Run`), or continue it (`resume`).

    `stop_after` stops (as a signal would: checkpoint, return) once that many episodes are done.
    `on_progress` receives a dict per episode (steps, episodes, success, eval, steps_per_s, ...).
    """
    threads_before = torch.get_num_threads()
    torch.set_num_threads(max(1, int(cfg.threads)))
    try:
        return _train(cfg, run, resume, on_progress, stop_after, env_factory, planner_factory)
    finally:
        torch.set_num_threads(threads_before)


def _train(cfg, run, resume, on_progress, stop_after, env_factory, planner_factory) -> TrainResult:
    rng = seed_everything(cfg.seed)
    lv = build_levels(cfg, rng, env_factory=env_factory, planner_factory=planner_factory)
    if resume:
        ck = run.load_checkpoint()
        if ck is None:
            run.log("resume: no checkpoint yet, starting from scratch")
        else:
            tensors, meta, replay = ck
            restored = load_levels_state(lv, tensors, meta, replay)
            run.truncate_progress(lv.counters.episodes)
            run.resume_events_after(lv.counters.steps)
            run.log(f"resumed from {run.last_checkpoint_name()} at episode {lv.counters.episodes}, "
                    f"step {lv.counters.steps}; replay buffers "
                    + ("restored from the checkpoint" if restored else "not saved: refilled from scratch"))
    else:
        run.log(f"started {cfg.mode} training: agent {cfg.agent}, layout {cfg.layout}, seed {cfg.seed}, "
                f"{cfg.steps} steps")
    c = lv.counters
    if resume and (c.steps >= cfg.steps or (cfg.max_episodes and c.episodes >= cfg.max_episodes)):
        run.log("resume: the budget is already used up; nothing to do (give a larger --steps)")
        return TrainResult(run.path, c, True, "budget already used up")
    stop = _Stop()
    stop.install()
    t_start = time.monotonic()
    wall_base = c.wall_s
    last_ckpt = t_start
    recent: list[float] = []
    steps_at_start = c.steps

    def wall() -> float:
        return wall_base + time.monotonic() - t_start

    try:
        while c.steps < cfg.steps and not (cfg.max_episodes and c.episodes >= cfg.max_episodes) and not stop:
            ep = run_episode(lv, lv.env, train=True)
            c.steps += ep.steps
            c.episodes += 1
            logs = learn(lv)
            recent = (recent + [ep.success])[-100:]
            row: dict[str, Any] = {"episode": c.episodes, "steps": c.steps, "wall_s": round(wall(), 2),
                                   "train_success": round(ep.success, 4), "episode_steps": ep.steps,
                                   "attempts": ep.attempts, "penalties": ep.penalties,
                                   "controller_updates": c.controller_updates, "planner_updates": c.planner_updates,
                                   **{k: round(v, 5) for k, v in logs.items()}}
            evaluated = False
            if cfg.eval_every and c.episodes % cfg.eval_every == 0:
                c.last_eval = evaluate(lv, cfg.eval_episodes)
                c.evaluations += 1
                row["eval_success"] = round(c.last_eval, 4)
                evaluated = True
                if c.last_eval >= c.best_eval:
                    c.best_eval, c.best_episode = c.last_eval, c.episodes
                    c.wall_s = wall()
                    run.save_best(lv)
            run.append_progress(row)
            if on_progress is not None:
                el = time.monotonic() - t_start
                on_progress({**row, "recent_success": float(np.mean(recent)), "eval_success": c.last_eval,
                             "evaluated": evaluated,
                             "best_eval": c.best_eval, "total_steps": cfg.steps,
                             "steps_per_s": (c.steps - steps_at_start) / el if el > 0 else 0.0})
            if stop_after is not None and c.episodes >= stop_after and not stop:
                stop.reason = f"stop_after={stop_after}"
            if evaluated or time.monotonic() - last_ckpt >= 60.0 * cfg.checkpoint_minutes:
                c.wall_s = wall()
                run.save_checkpoint(lv)
                last_ckpt = time.monotonic()
    finally:
        stop.uninstall()
    c.wall_s = wall()
    run.save_checkpoint(lv)
    run.close()
    finished = not stop
    if finished:
        run.save_final(lv)
        run.log(f"finished: {c.episodes} episodes, {c.steps} steps, {c.wall_s:.0f} s; best evaluation "
                f"{c.best_eval:.3f} at episode {c.best_episode}")
    else:
        run.log(f"stopped ({stop.reason}) at episode {c.episodes}, step {c.steps}; checkpoint written")
    return TrainResult(run.path, c, finished, stop.reason)
