"""Planner update speed: the fast path against the plain-autograd reference, in the same run.

One update = TD loss (online propagation with gradient, target propagation, windows at s and s',
greedy a') + backward + Adam step + soft target update, at batch 1024 on 24 x 24 maps, K = 35
(exactly 35 steps: ``converge=False``). Two batches: every transition with its own (map, goal) pair,
and 200 distinct pairs. Batches carry ``pair`` ids, as the training loop's do (the replay buffer numbers
the distinct pairs); one more line times the 200-pair batch without them, when the learner hashes the
maps to find the pairs. A third batch is drawn from a real training replay (20 episodes of HiDe on the
ball, complex-training): positions repeat there, which the window network exploits (it runs once per
distinct (pair, agent cell)); random positions, as in the synthetic batches, are its worst case. The
fast path de-duplicates pairs and uses the custom propagation Function; the reference propagates every transition with plain autograd (``F.max_pool2d`` + ``torch.where``). Both
share the p-network, the window network and the loss code, and produce the same gradients
(``tests/test_planning_grad.py``).

Timings alternate fast / reference and report medians; the ratio is the median of the per-round
ratios. It runs twice: with the learned window (its CNN, identical and equally costly in both paths, runs
at s and s') and with a fixed 5 x 5 window, which isolates the value-propagation part. ``--window-crop``
sets the crop the window network sees (the planner's ``window_crop``; default: the planner's default).
Run: ``.venv/bin/python benchmarks/planner_update.py [--threads 1] [--rounds 7] [--window-crop C]``.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import torch

from hidecli.planning import Planner, PlannerConfig, PlannerLearner


def random_batch(rng: np.random.Generator, B: int, pairs: int, size: int = 24) -> dict:
    """B transitions over `pairs` distinct random (map, goal) pairs: 30 % walls, fenced."""
    occ = (rng.random((pairs, size, size)) > 0.3).astype(np.float32)
    occ[:, 0, :] = occ[:, -1, :] = occ[:, :, 0] = occ[:, :, -1] = 0
    goal = np.zeros_like(occ)
    for n in range(pairs):
        free = np.argwhere(occ[n] > 0)
        goal[n][tuple(free[rng.integers(len(free))])] = 1
    which = rng.integers(0, pairs, B)
    which[:pairs] = np.arange(pairs)
    agent = np.empty((B, 2))
    for b in range(B):
        free = np.argwhere(occ[which[b]] > 0)
        agent[b] = free[rng.integers(len(free))] + rng.random(2)
    action = np.round(rng.normal(size=(B, 2)) * 2) + 0.5 - (agent % 1)
    nxt = np.clip(agent + rng.normal(size=(B, 2)), 0, size - 1e-3)
    return {"maps": np.stack([occ[which], goal[which]], 1), "agent": agent.astype(np.float32),
            "action": action.astype(np.float32), "reward": -np.ones(B, np.float32),
            "next_agent": nxt.astype(np.float32), "done": (rng.random(B) < 0.1).astype(np.float32),
            "pair": which.astype(np.int64)}


def training_batch(B: int, episodes: int) -> dict:
    """A planner batch as training draws it: `episodes` episodes of `hide train hide --agent ball
    --layout complex-training --seed 0` (learning as it goes), then one sample of its planner replay."""
    from hidecli.seeding import seed_everything
    from hidecli.training.config import HiDeTrainConfig
    from hidecli.training.hierarchy import build_levels, learn, run_episode
    from hidecli.training.planner_level import learner_batch

    cfg = HiDeTrainConfig(agent="ball", layout="complex-training", seed=0, eval_every=0)
    lv = build_levels(cfg, seed_everything(cfg.seed))
    for _ in range(episodes):
        run_episode(lv, lv.env, train=True)
        learn(lv)
    return learner_batch(lv.planner_replay.sample(B, lv.rng))


def describe(batch: dict) -> str:
    """Distinct (map, goal) pairs and distinct (pair, agent cell) keys at s and s' (live) in a batch."""
    pair = np.asarray(batch["pair"])
    W = batch["maps"].shape[-1]
    def keys(pos):
        c = np.floor(pos).astype(np.int64)
        return pair * 10**6 + c[:, 0] * W + c[:, 1]
    live = np.asarray(batch["done"]) < 0.5
    k_s = keys(np.asarray(batch["agent"]))
    k_all = np.concatenate([k_s, keys(np.asarray(batch["next_agent"]))[live]])
    return (f"{len(np.unique(pair))} pairs; window network rows: {len(np.unique(k_s))} distinct (pair, cell) "
            f"of {len(k_s)} at s, {len(np.unique(k_all))} of {len(k_all)} with s'")


def measure(batch: dict, rounds: int, window: str, crop: int = PlannerConfig.window_crop) -> dict:
    torch.manual_seed(0)
    learner = PlannerLearner(Planner(PlannerConfig(K=35, converge=False, window=window, window_crop=crop)))
    fast_t, ref_t = [], []
    learner.update(batch, fast=True)   # warm-up (allocations, workspace)
    learner.update(batch, fast=False)
    for _ in range(rounds):
        t0 = time.perf_counter()
        learner.update(batch, fast=True)
        t1 = time.perf_counter()
        learner.update(batch, fast=False)
        t2 = time.perf_counter()
        fast_t.append(t1 - t0)
        ref_t.append(t2 - t1)
    return {"fast_ms": 1e3 * statistics.median(fast_t), "ref_ms": 1e3 * statistics.median(ref_t),
            "ratio": statistics.median(r / f for f, r in zip(fast_t, ref_t)),
            "ratio_of_medians": statistics.median(ref_t) / statistics.median(fast_t),
            "ratio_of_best": min(ref_t) / min(fast_t)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--batch", type=int, default=1024)
    ap.add_argument("--window-crop", type=int, default=PlannerConfig.window_crop,
                    help="side of the value-map crop the window network sees (the planner's window_crop)")
    ap.add_argument("--training-episodes", type=int, default=20,
                    help="episodes of ball training behind the training batch (0: leave that batch out)")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    rng = np.random.default_rng(0)
    print(f"planner update, batch {args.batch}, 24x24, K=35, torch {torch.__version__}, "
          f"{args.threads} thread(s), {args.rounds} rounds (medians), window crop {args.window_crop}")
    batches = {f"{pairs:5d} distinct pairs": random_batch(rng, args.batch, pairs) for pairs in (args.batch, 200)}
    hashed = {k: v for k, v in batches["  200 distinct pairs"].items() if k != "pair"}
    if args.training_episodes:
        batches["training batch (ball)"] = training_batch(args.batch, args.training_episodes)
    for name, batch in batches.items():
        print(f" batch {name.strip()}: {describe(batch)}")
    for window, label in (("learned", "learned window (HiDe)"), ("5", "fixed 5x5 window (no window CNN)")):
        print(f" {label}:")
        runs = dict(batches)
        if window == "learned":
            runs["  200 pairs, no ids (hashed)"] = hashed
        for name, batch in runs.items():
            r = measure(batch, args.rounds, window, args.window_crop)
            print(f"  {name}: fast {r['fast_ms']:7.1f} ms   reference {r['ref_ms']:7.1f} ms"
                  f"   speed-up {r['ratio']:5.1f}x (ratio of medians {r['ratio_of_medians']:.1f}x,"
                  f" of best rounds {r['ratio_of_best']:.1f}x)")


if __name__ == "__main__":
    main()
