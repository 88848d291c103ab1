"""Evaluation results: the summary a script reads (JSON, CSV) and the table a person reads.

JSON (`to_json_dict`, `write_json`), schema `hide-eval/1`::

    {
      "agent": {
        "ref": str,                 AGENT as given on the command line
        "agent": str,               the body that acts (the controller's agent: "ball", "ant", ...)
        "env_id": str,              e.g. "hide/BallMaze-v0"
        "seeds": [                  one per training seed, as resolved
          {"seed": int, "source": "composed"|"zoo"|"pair"|"path"|"hub"|"run", "name": str,
           "run": str (runs only), "manifest": str (manifests only),
           "planner": LAYER, "controller": LAYER}
        ]
      },
      "results": [                  one per layout, in the order asked
        {"layout": str,             the layout or layout-set name as given ("random-500")
         "mazes": int,              layouts in the set (1 for a named layout)
         "episodes": int,           episodes over all seeds (= episodes_per_seed x number of seeds)
         "successes": int,          successful episodes over all seeds
         "success_rate": float,     successes / episodes (= the mean of the per-seed rates)
         "episodes_per_seed": int,  N of the protocol
         "episode_seed": int,       evaluation seed: episode i is reset with a seed derived from (it, i)
         "per_seed": [
           {"seed": int,            training seed
            "episodes": int, "successes": int, "success_rate": float,
            "mean_steps": float,    environment steps per episode
            "planner": str, "controller": str}     the layers' checksums ("sha256:...")
         ],
         "mean": float, "std": float, "seeds": int     only with several seeds: mean and population
                                                       standard deviation (ddof 0) of the per-seed rates
        }
      ],
      "versions": {"hide": str, "python": str, "torch": str, "mujoco": str, "numpy": str, ...,
                   "format": "hide-eval/1"}
    }

LAYER = {"ref", "source", "agent", "kind", "version", "seed", "checksum", "file_sha256", "env_id", and one
of "zoo" (canonical zoo name), "hub" ({"repo_id", "filename", "revision", "commit"}) or "path"}.

CSV (`write_csv`): one row per layout x training seed, columns `CSV_COLUMNS`.
Success rates are fractions in [0, 1] in the files and percentages in the table.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from typing import Any

from hidecli.fileio import atomic_write_text

FORMAT = "hide-eval/1"
CSV_COLUMNS = ("agent", "layout", "mazes", "seed", "episodes", "successes", "success_rate", "mean_steps",
               "episode_seed", "planner", "controller", "planner_checksum", "controller_checksum")


def mean_std(values) -> tuple[float, float]:
    """Mean and population standard deviation (ddof 0), as numpy's defaults."""
    vals = [float(v) for v in values]
    if not vals:
        return math.nan, math.nan
    m = sum(vals) / len(vals)
    return m, math.sqrt(sum((v - m) ** 2 for v in vals) / len(vals))


def _layer_checksums(ev, seed: int) -> tuple[str, str, str, str]:
    for a in ev.agents:
        if a.seed == seed:
            c = a.composed
            return c.planner.meta.name, c.controller.meta.name, c.planner.meta.checksum, c.controller.meta.checksum
    return "", "", "", ""


def layout_summary(ev, lr) -> dict[str, Any]:
    per_seed = []
    for seed, recs in lr.records.items():
        n = len(recs)
        k = sum(1 for r in recs if r.success)
        pname, cname, pck, cck = _layer_checksums(ev, seed)
        per_seed.append({"seed": int(seed), "episodes": n, "successes": k, "success_rate": k / n if n else 0.0,
                         "mean_steps": sum(r.steps for r in recs) / n if n else 0.0,
                         "planner": pck, "controller": cck})
    episodes = sum(p["episodes"] for p in per_seed)
    successes = sum(p["successes"] for p in per_seed)
    out: dict[str, Any] = {"layout": lr.layout, "mazes": lr.mazes, "episodes": episodes, "successes": successes,
                           "success_rate": successes / episodes if episodes else 0.0,
                           "episodes_per_seed": lr.episodes or ev.episodes, "episode_seed": ev.episode_seed, "per_seed": per_seed}
    if len(per_seed) > 1:
        m, s = mean_std(p["success_rate"] for p in per_seed)
        out.update(mean=m, std=s, seeds=len(per_seed))
    return out


def to_json_dict(ev) -> dict[str, Any]:
    from hidecli.zoo.artifact import software_versions

    agents = ev.agents
    agent = {"ref": ev.agent_ref, "agent": agents[0].agent if agents else "",
             "env_id": agents[0].env_id if agents else "", "seeds": [a.provenance() for a in agents]}
    return {"agent": agent, "results": [layout_summary(ev, lr) for lr in ev.layouts],
            "versions": {**software_versions(), "format": FORMAT}}


def write_json(ev, path: str | os.PathLike) -> dict[str, Any]:
    doc = to_json_dict(ev)
    atomic_write_text(path, json.dumps(doc, indent=2) + "\n")
    return doc


def csv_rows(ev) -> list[dict[str, Any]]:
    rows = []
    for lr in ev.layouts:
        s = layout_summary(ev, lr)
        for p in s["per_seed"]:
            pname, cname, pck, cck = _layer_checksums(ev, p["seed"])
            rows.append({"agent": ev.agent_ref, "layout": lr.layout, "mazes": lr.mazes, "seed": p["seed"],
                         "episodes": p["episodes"], "successes": p["successes"],
                         "success_rate": p["success_rate"], "mean_steps": round(p["mean_steps"], 3),
                         "episode_seed": ev.episode_seed, "planner": pname, "controller": cname,
                         "planner_checksum": pck, "controller_checksum": cck})
    return rows


def write_csv(ev, path: str | os.PathLike) -> list[dict[str, Any]]:
    rows = csv_rows(ev)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(CSV_COLUMNS), lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    atomic_write_text(path, buf.getvalue())
    return rows


def _display(layout: str) -> str:
    """A layout as the table shows it: a path by its file name (the files keep what was given)."""
    from pathlib import Path

    return Path(layout).name if ("/" in layout or os.sep in layout) else layout


def table(ev, title: str | None = None):
    """A rich Table: layout (a set: with its number of layouts), episodes (per seed x seeds), successes,
    success rate in % (mean ± std across seeds), and with several seeds each seed's rate, in the order of
    the caption's seed list."""
    from rich import box
    from rich.table import Table

    summaries = [layout_summary(ev, lr) for lr in ev.layouts]
    seeds = sorted({p["seed"] for s in summaries for p in s["per_seed"]})
    several = len(seeds) > 1
    t = Table(title=title, box=box.SIMPLE_HEAD, caption=(f"success %: mean ± std (ddof 0) across training seeds; per seed: seeds "
                                                  f"{', '.join(map(str, seeds))}") if several else None)
    t.add_column("layout", no_wrap=True)
    t.add_column("episodes", justify="right", no_wrap=True)
    t.add_column("successes", justify="right", no_wrap=True)
    t.add_column("success %", justify="right", no_wrap=True)
    if several:
        t.add_column("per seed", justify="left", no_wrap=True)
    for s in summaries:
        n_seeds = len(s["per_seed"])
        eps = f"{s['episodes_per_seed']}" + (f" × {n_seeds}" if n_seeds > 1 else "")
        rate = (f"{100 * s['mean']:.1f} ± {100 * s['std']:.1f}" if n_seeds > 1 else f"{100 * s['success_rate']:.1f}")
        row = [_display(s["layout"]) + (f" ({s['mazes']})" if s["mazes"] > 1 else ""), eps, str(s["successes"]), rate]
        if several:
            by = {p["seed"]: p for p in s["per_seed"]}
            row.append("  ".join(f"{100 * by[x]['success_rate']:.1f}" if x in by else "–" for x in seeds))
        t.add_row(*row)
    return t


__all__ = ["CSV_COLUMNS", "FORMAT", "csv_rows", "layout_summary", "mean_std", "table", "to_json_dict",
           "write_csv", "write_json"]
