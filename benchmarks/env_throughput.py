"""Environment throughput: env steps/s of each agent vs the raw `mj_step` rate of the same compiled model.

Single-threaded. For each agent the same pre-drawn random action sequence drives (a) the environment
(`env.step`, resetting at the end of an episode) and (b) a bare loop on the environment's compiled
model: `data.ctrl[:] = a; mujoco.mj_step(model, data, nstep=frame_skip)`, replaying exactly the states the
environment visits (copied in every 25 steps; the copy is not timed). The ratio (b)/(a) in time, i.e.
env steps/s over raw steps/s, is the share of the time spent in physics; the target for the ant is >= 0.85
(the environment's own Python work costs at most 15 % on top of the physics). Short alternating chunks
and the median over rounds keep the ratio stable on a shared machine.

    python benchmarks/env_throughput.py [--agents ant ball arm reacher] [--seconds 1.5] [--rounds 5]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from hidecli.envs import env_class, make_env  # noqa: E402
from hidecli.errors import HideError  # noqa: E402

DEFAULT_LAYOUTS = {"ant": "complex-training", "ball": "complex-training", "arm": None, "reacher": None}


def _time_env(env, actions) -> float:
    step, reset = env.step, env.reset
    t0 = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = step(a)
        if terminated or truncated:
            reset()
    return time.perf_counter() - t0


def _time_raw(model, data, actions, frame_skip) -> float:
    ctrl, step = data.ctrl, mujoco.mj_step
    t0 = time.perf_counter()
    for a in actions:
        ctrl[:] = a
        step(model, data, nstep=frame_skip)
    return time.perf_counter() - t0


def bench(agent: str, layout: str | None, seconds: float, rounds: int, seed: int = 0, chunk: int = 25) -> dict:
    env = make_env(agent, layout) if layout else env_class(agent)()  # arm/reacher: their own default layout
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    fs = env.frame_skip
    lo, hi, dim = env.action_space.low, env.action_space.high, env.action_space.shape[0]
    # size the run from a short probe so that each round takes about `seconds`
    probe = rng.uniform(lo, hi, size=(50, dim))
    dt = _time_env(env, probe) / len(probe)
    n = max(10 * chunk, int(seconds / max(dt, 1e-7) / chunk) * chunk)
    actions = rng.uniform(lo, hi, size=(n, dim)).astype(np.float32)
    env_rates, raw_rates, ratios = [], [], []
    for _ in range(rounds):
        env.reset(seed=seed)
        t_env = t_raw = 0.0
        twin = {}
        for k in range(0, n, chunk):
            # the raw loop replays exactly the states the environment visits, chunk by chunk, alternating
            # with it so that machine noise hits both alike
            model = env.model
            data = twin.get(id(model))
            if data is None:
                data = twin[id(model)] = mujoco.MjData(model)
            mujoco.mj_copyData(data, model, env.data)
            block = actions[k:k + chunk]
            t_env += _time_env(env, block)
            t_raw += _time_raw(model, data, block, fs)
        env_rates.append(n / t_env)
        raw_rates.append(n / t_raw)
        ratios.append(t_raw / t_env)
    env.close()
    raw = statistics.median(raw_rates)
    return {"agent": agent, "layout": env.layout.name, "frame_skip": fs, "timestep": float(env.model.opt.timestep),
            "mj_step_per_s": raw * fs, "raw_env_steps_per_s": raw, "env_steps_per_s": statistics.median(env_rates),
            "ratio": statistics.median(ratios), "steps_per_round": n, "rounds": rounds}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--agents", nargs="+", default=["ant", "ball", "arm", "reacher"])
    ap.add_argument("--seconds", type=float, default=1.5, help="target duration of one timed loop")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--json", help="also write the results here")
    args = ap.parse_args(argv)
    rows = []
    print(f"{'agent':8} {'layout':18} {'mj_step/s':>10} {'raw env/s':>10} {'env steps/s':>12} {'ratio':>6}")
    for agent in args.agents:
        try:
            r = bench(agent, DEFAULT_LAYOUTS.get(agent), args.seconds, args.rounds)
        except HideError as e:
            print(f"{agent:8} skipped: {e}")
            continue
        rows.append(r)
        print(f"{agent:8} {r['layout']:18} {r['mj_step_per_s']:10.0f} {r['raw_env_steps_per_s']:10.0f} "
              f"{r['env_steps_per_s']:12.0f} {r['ratio']:6.3f}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)
    ant = [r for r in rows if r["agent"] == "ant"]
    if ant:
        print(f"ant ratio {ant[0]['ratio']:.3f} (target >= 0.85): {'ok' if ant[0]['ratio'] >= 0.85 else 'BELOW TARGET'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
