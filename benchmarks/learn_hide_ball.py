"""Learning benchmark: HiDe on the ball (both layers end to end) reaches >= 90 % on complex-training.

    .venv/bin/python benchmarks/learn_hide_ball.py [--seeds 1,2,3] [--steps 150000] [--root runs]
                                                   [--window-crop C]
    .venv/bin/python benchmarks/learn_hide_ball.py --summarise      (only read the run folders)

Runs `hide train hide --agent ball --layout complex-training --steps N --seed S --eval-every 25
--out ROOT/hide-ball-sS` for each seed, then prints per run the steps and wall-clock at which the
continuous evaluation (100 greedy test episodes, the top level unlimited in attempts, 800 steps at most)
first reached 90 %, and the best evaluation.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from _learning import hide_exe, run_seeds, summarise


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="1,2,3")
    ap.add_argument("--steps", type=int, default=150_000)
    ap.add_argument("--eval-every", type=int, default=25)
    ap.add_argument("--root", default="runs")
    ap.add_argument("--window-crop", type=int, default=None,
                    help="passed on as --planner-window-crop (default: the trainer's)")
    ap.add_argument("--summarise", action="store_true", help="do not train, only summarise existing runs")
    args = ap.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    dirs = [Path(args.root) / f"hide-ball-s{s}" for s in seeds]
    if not args.summarise:
        run_seeds([[hide_exe(), "train", "hide", "--agent", "ball", "--layout", "complex-training",
                    "--steps", str(args.steps), "--seed", str(s), "--eval-every", str(args.eval_every),
                    "--out", str(d), "--quiet"]
                   + ([] if args.window_crop is None else ["--planner-window-crop", str(args.window_crop)])
                   for s, d in zip(seeds, dirs)])
    return summarise(dirs, 0.90)


if __name__ == "__main__":
    raise SystemExit(main())
