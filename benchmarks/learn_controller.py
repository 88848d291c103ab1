"""Learning benchmark: the ball's controller alone reaches >= 95 % of random relative subgoals within H.

    .venv/bin/python benchmarks/learn_controller.py [--seeds 1,2,3] [--steps 100000] [--root runs]
    .venv/bin/python benchmarks/learn_controller.py --summarise      (only read the run folders)

Runs `hide train controller --agent ball --layout empty-maze --steps N --seed S --out ROOT/ctrl-ball-sS`
for each seed (the real command, so the runs can go to the zoo), then prints per run the steps and
wall-clock at which the continuous evaluation (100 greedy attempts at random subgoals within ±4 world
units, H = 40 steps each) first reached 95 %, and the best evaluation.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from _learning import hide_exe, run_seeds, summarise


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="1,2,3")
    ap.add_argument("--steps", type=int, default=100_000)
    ap.add_argument("--agent", default="ball")
    ap.add_argument("--root", default="runs")
    ap.add_argument("--summarise", action="store_true", help="do not train, only summarise existing runs")
    args = ap.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    dirs = [Path(args.root) / f"ctrl-{args.agent}-s{s}" for s in seeds]
    if not args.summarise:
        run_seeds([[hide_exe(), "train", "controller", "--agent", args.agent, "--layout", "empty-maze",
                    "--steps", str(args.steps), "--seed", str(s), "--out", str(d), "--quiet"]
                   for s, d in zip(seeds, dirs)])
    return summarise(dirs, 0.95)


if __name__ == "__main__":
    raise SystemExit(main())
