"""Time `hide gen-mazes --n 500` (the issue asks for under 10 s), end to end as a user runs it.

Run: .venv/bin/python benchmarks/gen_mazes.py [--n 500] [--seed 2026]
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=500)
    ap.add_argument("--seed", type=int, default=2026)
    args = ap.parse_args()
    hide = shutil.which("hide", path=str(Path(sys.executable).parent)) or "hide"
    with tempfile.TemporaryDirectory() as tmp:
        rows = []
        for cmd in ("gen-mazes", "gen-arm", "gen-reacher"):
            out = Path(tmp) / f"{cmd}.jsonl"
            t0 = time.perf_counter()
            subprocess.run([hide, cmd, "--n", str(args.n), "--seed", str(args.seed), "--out", str(out)],
                           check=True, stdout=subprocess.DEVNULL)
            rows.append((cmd, time.perf_counter() - t0, out.stat().st_size))
    for cmd, seconds, size in rows:
        print(f"hide {cmd} --n {args.n} --seed {args.seed}: {seconds:.2f} s (process start included), "
              f"{size / 1024:.0f} KiB")
    limit_ok = rows[0][1] < 10
    print("gen-mazes under 10 s:", "yes" if limit_ok else "NO")
    return 0 if limit_ok else 1


if __name__ == "__main__":
    sys.exit(main())
