"""Training throughput: environment steps per second *including* the updates, and where the time goes.

    .venv/bin/python benchmarks/train_throughput.py [--agents ball,ant] [--modes controller,hide]
                                                    [--episodes 6] [--warmup 2] [--threads 1]

For each agent and mode it builds the real training loop (`hidecli.training.hierarchy`), runs `--warmup`
training episodes (fills the buffers past `learning_starts`), then `--episodes` timed training episodes,
each followed by its 40 updates per learning level at batch 1024, and prints steps/s and the split:
env (MuJoCo + observation), controller act (NumPy actor), controller update (DDPG), planner act
(value propagation at batch 1), planner update (TD learner), other (the loop, buffers, HER).
"""

from __future__ import annotations

import argparse
import time

import torch

from hidecli.seeding import seed_everything
from hidecli.training.config import ControllerTrainConfig, HiDeTrainConfig
from hidecli.training.hierarchy import build_levels, learn, run_episode

PARTS = ("env", "control_act", "control_update", "planner_act", "planner_update")


def measure(agent: str, mode: str, episodes: int, warmup: int) -> dict:
    if mode == "controller":
        cfg = ControllerTrainConfig(agent=agent, layout="empty-maze", eval_every=0)
    else:
        cfg = HiDeTrainConfig(agent=agent, layout="complex-training", eval_every=0)
    lv = build_levels(cfg, seed_everything(0))
    for _ in range(warmup):
        run_episode(lv, lv.env, train=True)
        learn(lv)
    for k in lv.timers:
        lv.timers[k] = 0.0
    steps = 0
    t0 = time.perf_counter()
    for _ in range(episodes):
        steps += run_episode(lv, lv.env, train=True).steps
        learn(lv)
    total = time.perf_counter() - t0
    parts = {k: lv.timers[k] for k in PARTS}
    parts["other"] = total - sum(parts.values())
    return {"agent": agent, "mode": mode, "steps": steps, "seconds": total, "steps_per_s": steps / total,
            "parts": parts, "updates": (episodes * cfg.updates_per_episode)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--agents", default="ball,ant")
    ap.add_argument("--modes", default="controller,hide")
    ap.add_argument("--episodes", type=int, default=6)
    ap.add_argument("--warmup", type=int, default=2)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    print(f"torch threads: {torch.get_num_threads()}; batch 1024, 40 updates per level per episode")
    print(f"{'agent':6} {'mode':10} {'steps':>6} {'s':>7} {'steps/s':>8}   " +
          "  ".join(f"{p:>14}" for p in (*PARTS, "other")))
    for agent in args.agents.split(","):
        for mode in args.modes.split(","):
            r = measure(agent, mode, args.episodes, args.warmup)
            split = "  ".join(f"{r['parts'][p]:6.2f}s {100 * r['parts'][p] / r['seconds']:4.0f}%"
                              for p in (*PARTS, "other"))
            print(f"{agent:6} {mode:10} {r['steps']:6d} {r['seconds']:7.2f} {r['steps_per_s']:8.0f}   {split}",
                  flush=True)


if __name__ == "__main__":
    main()
