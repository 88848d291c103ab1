"""Shared by the learning benchmarks: run `hide train` per seed, then summarise the run folders."""

from __future__ import annotations

import csv
import shlex
import subprocess
import sys
from pathlib import Path


def run_seeds(commands: list[list[str]]) -> None:
    for cmd in commands:
        print("$", shlex.join(cmd), flush=True)
        subprocess.run(cmd, check=False)


def summarise(run_dirs: list[Path], target: float) -> int:
    """Print steps/wall-clock at which each run's evaluation first reached `target`, and its best."""
    print(f"{'run':34} {'status':9} {'steps':>8} {'wall':>7} {'best':>6} {'at step':>8} "
          f"{'first >= ' + format(target, '.0%'):>14} {'(wall)':>8}")
    ok = 0
    for d in run_dirs:
        p = d / "progress.csv"
        if not p.exists():
            print(f"{str(d):34} {'missing':9}")
            continue
        rows = list(csv.DictReader(open(p, encoding="utf-8", newline="")))
        evals = [r for r in rows if r.get("eval_success")]
        last = rows[-1] if rows else {}
        log = (d / "log.txt").read_text(encoding="utf-8") if (d / "log.txt").exists() else ""
        status = "finished" if "finished:" in log.splitlines()[-1:][0] else "running" if rows else "started"
        best = max(evals, key=lambda r: float(r["eval_success"])) if evals else None
        first = next((r for r in evals if float(r["eval_success"]) >= target), None)
        if first:
            ok += 1
        print(f"{str(d):34} {status:9} {last.get('steps', '-'):>8} {float(last.get('wall_s', 0)):6.0f}s "
              f"{(float(best['eval_success']) if best else 0):6.0%} {best['steps'] if best else '-':>8} "
              f"{first['steps'] if first else 'not yet':>14} "
              f"{(format(float(first['wall_s']), '.0f') + 's') if first else '':>8}")
    print(f"{ok}/{len(run_dirs)} runs reached {target:.0%}")
    return 0 if ok == len(run_dirs) else 1


def hide_exe() -> str:
    exe = Path(sys.executable).with_name("hide")
    return str(exe) if exe.exists() else "hide"


