"""Write the results of `hide eval` into the evaluated zoo artifacts' cards (their `evaluation` field).

Only the metadata changes: the tensors, and so the artifact's checksum, stay as they were. Each layer
gets, per layout, its own seed's result (success rate, episodes, successes) with the protocol, the
evaluation seed and the layer it was composed with; the file is rewritten atomically.

A layer that takes part in several of the file's compositions (one planner over each seed's controller)
gets their sum, with the partners listed in ``composed_with``. A cross-agent composition's results (the
ball's planner on the ant's controller) are recorded in both cards under ``LAYOUT@PLANNER+CONTROLLER``
agents (``complex-training@ball+ant``), so they never replace a layer's results with its own agent.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

from hidecli.errors import ArtifactError
from hidecli.zoo.artifact import load_artifact, save_artifact
from hidecli.zoo.refs import resolve

PROTOCOL = "hide eval (SPEC §8): greedy test episodes, one maze per episode for a layout set"


def _read_results(path: Path) -> dict[str, Any]:
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ArtifactError(f"{path}: no such evaluation file") from None
    except (OSError, json.JSONDecodeError) as e:
        raise ArtifactError(f"{path}: not an evaluation JSON written by hide eval ({e})") from None
    if not isinstance(data, dict) or not isinstance(data.get("results"), list) or "agent" not in data:
        raise ArtifactError(f"{path}: field 'results': not an evaluation JSON written by hide eval")
    return data


def record_evaluation(results_path: str | Path, zoo_dir: str | Path | None = None) -> list[Path]:
    """Record every per-seed result of `results_path` in the zoo artifacts it names (by checksum).
    Returns the files rewritten. Layers that are not in the local zoo (paths, hub files) are skipped."""
    data = _read_results(Path(results_path))
    seeds = data["agent"].get("seeds", []) if isinstance(data["agent"], dict) else []
    layers: dict[str, dict[str, Any]] = {}  # checksum -> {"ref", "suffix"}
    refs: dict[str, str] = {}                # checksum -> reference, for every layer of the file
    for entry in seeds:
        p, c = entry.get("planner", {}), entry.get("controller", {})
        cross = p.get("agent") != c.get("agent")
        suffix = f"@{p.get('agent')}+{c.get('agent')}" if cross else ""
        for mine in (p, c):
            refs[mine.get("checksum")] = mine.get("ref")
            if mine.get("source") == "zoo" and mine.get("zoo"):
                layers[mine["checksum"]] = {"ref": mine["zoo"], "suffix": suffix}
    # A layer can take part in several of the file's compositions (one planner over each seed's
    # controller): its entry then sums them, and `composed_with` lists the partners.
    sums: dict[str, dict[str, dict[str, Any]]] = {k: {} for k in layers}
    for res in data["results"]:
        for ps in res.get("per_seed", []):
            for key, partner in (("planner", "controller"), ("controller", "planner")):
                checksum = ps.get(key)
                if checksum not in sums:
                    continue
                acc = sums[checksum].setdefault(res["layout"] + layers[checksum]["suffix"], {
                    "episodes": 0, "successes": 0, "steps": 0.0, "steps_known": True, "with": [],
                    "episode_seed": res.get("episode_seed")})
                acc["episodes"] += int(ps["episodes"])
                acc["successes"] += int(ps["successes"])
                if ps.get("mean_steps") is None:
                    acc["steps_known"] = False
                else:
                    acc["steps"] += float(ps["mean_steps"]) * int(ps["episodes"])
                other = refs.get(ps.get(partner))
                if other not in acc["with"]:
                    acc["with"].append(other)
    updates: dict[str, dict[str, Any]] = {}
    for checksum, per_key in sums.items():
        updates[checksum] = {
            key: {"success_rate": acc["successes"] / acc["episodes"] if acc["episodes"] else 0.0,
                  "episodes": acc["episodes"],
                  "successes": acc["successes"],
                  "mean_steps": acc["steps"] / acc["episodes"] if acc["steps_known"] and acc["episodes"] else None,
                  "episode_seed": acc["episode_seed"],
                  "composed_with": acc["with"][0] if len(acc["with"]) == 1 else acc["with"],
                  "protocol": PROTOCOL,
                  "versions": data.get("versions", {})}
            for key, acc in per_key.items()}
    written = []
    for checksum, evaluation in updates.items():
        if not evaluation:
            continue
        resolved = resolve(layers[checksum]["ref"], zoo_dir=zoo_dir)
        art = load_artifact(resolved)
        if art.checksum != checksum:
            raise ArtifactError(f"{art.path}: checksum {art.checksum} differs from the evaluated layer "
                                f"{checksum}; re-run hide eval")
        merged = dict(art.meta.evaluation)
        merged.update(evaluation)
        meta = dataclasses.replace(art.meta, evaluation=merged, created=art.meta.created)
        save_artifact(art.path, art.tensors, meta)
        written.append(Path(art.path))
    return written
