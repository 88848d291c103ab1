"""Evaluation throughput: episodes per second of the parallel evaluation vs a one-environment loop.

The same episodes (same layouts, same reset seeds, same policy) run through `hidecli.evaluation.runner.
run_episodes` in three ways:

* ``one-env``   one environment, one thread, the policy called with a batch of 1 (the plain loop);
* ``threads``   ``--envs`` environments in one process, the policy batched over them, stepped by 2 threads
                (MuJoCo's mj_step releases the GIL);
* ``processes`` 2 spawned worker processes with ``--envs``/2 environments each (batched policy, 1 thread):
                also parallelises the GIL-held Python work; pays a start-up (imports, policy load) per run.

``cpu/wall`` is the CPU time used (this process and its workers) per second of wall time: about 2 means
both cores worked; on a machine others use too it stays lower, and so do the speed-ups. Rounds alternate the modes; each round's ratios to its own one-env run are taken and the median over
rounds is reported (a shared machine makes absolute times noisy; ratios within a round are steadier).
The script also says whether every mode produced identical episode records, and measures the ceiling:
what two threads of bare ``mj_step`` give over one at that moment (about 1.9 on an idle 2-core machine,
about 1 while another program keeps a core busy).

Policies: ``untrained`` (default) is the real test-time HiDe policy (`HierarchicalPolicy`: learned MVProp
planner + controller, greedy) with freshly initialised weights: no skill, exactly a trained agent's cost;
``scripted`` is the ball's BFS push policy (cheap: the environment dominates); ``random``.

    python benchmarks/eval_throughput.py [--agents ant ball] [--episodes 16] [--envs 8] [--max-steps 200]
                                         [--rounds 3] [--policy untrained|scripted|random] [--json FILE]
                                         [--agent-ref PLANNER+CONTROLLER --max-steps 0]

Target (issue 5): parallel >= 1.7x the one-environment loop on a 2-core machine.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import os
import statistics
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from hidecli.envs import make_env  # noqa: E402
from hidecli.evaluation import policies  # noqa: E402
from hidecli.evaluation.runner import run_episodes  # noqa: E402
from hidecli.layouts import load_layouts  # noqa: E402

MODES = {"one-env": dict(n_envs=1, threads=1, processes=1),
         "threads": dict(threads=2, processes=1),
         "processes": dict(threads=1, processes=2)}


def _cpu() -> float:
    """CPU seconds (user + system) of this process and its finished children."""
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def _load() -> str:
    try:
        return "load average %.2f %.2f %.2f" % os.getloadavg()
    except OSError:  # pragma: no cover
        return "load average unknown"


def ceiling(agent: str, seconds: float = 0.6) -> float:
    """What two threads of bare mj_step give over one on this machine right now (the most any parallel
    mode can reach while others use the cores): the median of 3 short trials."""
    import threading

    import mujoco

    envs = [make_env(agent) for _ in range(2)]
    for e in envs:
        e.reset(seed=0)
    fs = envs[0].frame_skip

    def run(e, n):
        for _ in range(n):
            mujoco.mj_step(e.model, e.data, nstep=fs)

    t0 = time.perf_counter()
    run(envs[0], 50)
    n = max(50, int(50 * seconds / max(1e-6, time.perf_counter() - t0) / 2))
    ratios = []
    for _ in range(3):
        t0 = time.perf_counter()
        run(envs[0], n)
        run(envs[1], n)
        serial = time.perf_counter() - t0
        th = [threading.Thread(target=run, args=(e, n)) for e in envs]
        t0 = time.perf_counter()
        for t in th:
            t.start()
        for t in th:
            t.join()
        ratios.append(serial / (time.perf_counter() - t0))
    for e in envs:
        e.close()
    return statistics.median(ratios)


def policy_factory(agent: str, kind: str):
    if kind.startswith("agent:"):
        from hidecli.evaluation.protocol import resolve_agent

        (a,) = resolve_agent(kind[len("agent:"):])
        if a.agent != agent:
            raise SystemExit(f"--agent-ref acts with the {a.agent}, not the {agent}")
        return a.policy_factory()
    if kind == "untrained":
        return functools.partial(policies.untrained_policy, agent, 0)
    if kind == "scripted":
        if agent != "ball":
            raise SystemExit("--policy scripted is for the ball only")
        return policies.scripted_ball_factory
    env = make_env(agent)
    lo, hi = env.action_space.low.tolist(), env.action_space.high.tolist()
    env.close()
    return functools.partial(policies.random_factory, lo, hi)


def bench(agent: str, layout: str, episodes: int, envs: int, max_steps: int | None, rounds: int, kind: str,
          modes: list[str]) -> dict:
    import torch

    torch.set_num_threads(1)
    lays = load_layouts(layout)
    if max_steps:
        lays = [dataclasses.replace(lay, max_steps=int(max_steps)) for lay in lays]
    make = functools.partial(make_env, agent)
    factory = policy_factory(agent, kind)
    run_episodes(make, lays, 2, factory, n_envs=2, threads=2)  # warm-up: torch's first calls, imports
    times: dict[str, list[float]] = {m: [] for m in modes}
    cpus: dict[str, list[float]] = {m: [] for m in modes}
    records: dict[str, list] = {}
    for r in range(rounds):
        order = modes if r % 2 == 0 else modes[::-1]
        for m in order:
            cfg = dict(MODES[m])
            cfg.setdefault("n_envs", envs)
            c0 = _cpu()
            t0 = time.perf_counter()
            recs = run_episodes(make, lays, episodes, factory, seed=0, **cfg)
            times[m].append(time.perf_counter() - t0)
            cpus[m].append((_cpu() - c0) / times[m][-1])
            key = [(x.episode, x.layout_index, x.seed, x.success, x.steps) for x in recs]
            records.setdefault(m, key)
    steps = sum(s for (_, _, _, _, s) in records[modes[0]])
    ceil = ceiling(agent)
    base = "one-env" if "one-env" in modes else modes[0]
    out = {"agent": agent, "layout": layout, "policy": kind, "episodes": episodes, "envs": envs,
           "max_steps": max_steps, "rounds": rounds, "env_steps": steps, "cpus": os.cpu_count(), "load": _load(),
           "two_thread_mj_step_ceiling": round(ceil, 2), "modes": {}}
    for m in modes:
        med = statistics.median(times[m])
        ratios = [b / t for b, t in zip(times[base], times[m])]
        out["modes"][m] = {"median_s": round(med, 3), "episodes_per_s": round(episodes / med, 3),
                           "env_steps_per_s": round(steps / med, 1),
                           "speedup_vs_one_env": round(statistics.median(ratios), 3),
                           "times_s": [round(t, 3) for t in times[m]],
                           "cpu_per_wall": round(statistics.median(cpus[m]), 2),
                           "identical_records": records[m] == records[base]}
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--agents", nargs="+", default=["ant", "ball"])
    ap.add_argument("--layout", default="complex-training")
    ap.add_argument("--episodes", type=int, default=16)
    ap.add_argument("--envs", type=int, default=8)
    ap.add_argument("--max-steps", type=int, default=200,
                    help="shorten the layouts' episodes to this many steps (0 = the layout's own)")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--policy", choices=["untrained", "scripted", "random"], default="untrained")
    ap.add_argument("--agent-ref", default=None,
                    help="benchmark a real agent instead (anything `hide eval` takes, e.g. PLANNER+CONTROLLER); "
                         "--agents must name its body")
    ap.add_argument("--modes", default="one-env,threads,processes")
    ap.add_argument("--json", default=None, help="also write the results to this JSON file")
    a = ap.parse_args(argv)
    modes = [m.strip() for m in a.modes.split(",") if m.strip()]
    for m in modes:
        if m not in MODES:
            ap.error(f"unknown mode {m!r} (modes: {', '.join(MODES)})")
    results = []
    for agent in a.agents:
        kind = f"agent:{a.agent_ref}" if a.agent_ref else a.policy
        res = bench(agent, a.layout, a.episodes, a.envs, a.max_steps or None, a.rounds, kind, modes)
        results.append(res)
        print(f"{agent} on {a.layout}, policy {kind}, {a.episodes} episodes ({res['env_steps']} env steps), "
              f"{a.envs} envs, {a.rounds} rounds, {res['cpus']} CPUs:")
        for m, v in res["modes"].items():
            print(f"  {m:<10} {v['episodes_per_s']:8.2f} episodes/s {v['env_steps_per_s']:9.0f} steps/s   "
                  f"x{v['speedup_vs_one_env']:.2f} vs one-env   cpu/wall {v['cpu_per_wall']:.2f}   "
                  f"identical records: {v['identical_records']}   times {v['times_s']}")
        print(f"  ceiling now: 2 threads of bare mj_step give x{res['two_thread_mj_step_ceiling']:.2f} over 1 "
              f"({res['load']}; other work on the machine lowers every parallel figure)")
    if a.json:
        with open(a.json, "w", encoding="utf-8") as f:
            json.dump(results, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
