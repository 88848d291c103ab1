"""Model cards: the `README.md` pushed with layers to the hub, and what `hide zoo show` prints.

The card is the hub's format: a YAML metadata block (library_name, license, tags, pipeline_tag and a
`model-index` with one success rate per evaluation layout, in percent) followed by Markdown: the layers,
their interface, evaluation, training command, configuration, software and the paper reference.
It is generated from the artifacts' metadata only, so it always says what the files say.
"""

from __future__ import annotations

import json
from typing import Sequence

from hidecli.zoo.artifact import ArtifactMeta
from hidecli.zoo.interface import describe

PAPER_TITLE = "Learning Functionally Decomposed Hierarchies for Continuous Control Tasks with Path Planning"
PAPER_AUTHORS = "Sammy Christen, Lukas Jendele, Emre Aksan, Otmar Hilliges"
PAPER_VENUE = "IEEE Robotics and Automation Letters (RA-L), 2021"
PAPER_ARXIV = "2002.05954"
BIBTEX = f"""@article{{christen2021hide,
  title   = {{{PAPER_TITLE}}},
  author  = {{Christen, Sammy and Jendele, Lukas and Aksan, Emre and Hilliges, Otmar}},
  journal = {{IEEE Robotics and Automation Letters}},
  year    = {{2021}},
  eprint  = {{{PAPER_ARXIV}}},
  archivePrefix = {{arXiv}}
}}"""


def _pct(r: float) -> str:
    return f"{100.0 * r:.1f} %"


def card_data(metas: Sequence[ArtifactMeta], repo_id: str | None = None):
    """The hub metadata block as a `huggingface_hub.ModelCardData`."""
    from huggingface_hub import EvalResult, ModelCardData

    agents = sorted({m.agent for m in metas})
    kinds = sorted({m.kind for m in metas})
    name = repo_id.split("/")[-1] if repo_id else "hide-" + "-".join(agents + kinds)
    results = []
    for m in metas:
        for layout, res in sorted(m.evaluation.items()):
            results.append(EvalResult(
                task_type="reinforcement-learning", task_name=f"HiDe {m.kind} in {m.env_id}",
                dataset_type=layout, dataset_name=layout,
                metric_type="success_rate", metric_value=round(100.0 * float(res["success_rate"]), 2),
                metric_name=f"success rate % ({m.agent} {m.kind} v{m.version}, seed {m.seed})"))
    tags = ["hide", "hierarchical-reinforcement-learning", "reinforcement-learning", "robotics", "mujoco",
            "safetensors"] + agents + kinds
    return ModelCardData(library_name="hide", license="mit", tags=tags, pipeline_tag="reinforcement-learning",
                         model_name=name if results else None, eval_results=results or None)


def card_body(metas: Sequence[ArtifactMeta], repo_id: str | None = None,
              filenames: Sequence[str] | None = None) -> str:
    """The Markdown part of the card (what `hide zoo show` renders)."""
    filenames = list(filenames) if filenames else [f"{m.name}.safetensors" for m in metas]
    title = repo_id or ", ".join(f"{m.agent} {m.kind} v{m.version}" for m in metas)
    lines = [f"# {title}", "",
             f"Trained layers for **hide**, an implementation of HiDe, *{PAPER_TITLE}* "
             f"(Christen et al., RA-L 2021, [arXiv:{PAPER_ARXIV}](https://arxiv.org/abs/{PAPER_ARXIV})). "
             "A planning layer proposes subgoals relative to the agent in map cells; a control layer reaches "
             "them. Layers of different agents can be recombined with `hide compose`.", "",
             "| file | layer | agent | version | seed | trained on | environment | steps | episodes | wall-clock |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for fn, m in zip(filenames, metas):
        lines.append(f"| `{fn}` | {m.kind} | {m.agent} | v{m.version} | {m.seed} | {m.trained_on} | `{m.env_id}` | "
                     f"{m.steps:,} | {m.episodes:,} | {m.wall_clock_s / 60:.1f} min |")
    for fn, m in zip(filenames, metas):
        lines += ["", f"## {m.agent} {m.kind} v{m.version} (seed {m.seed})", "",
                  f"- **file**: `{fn}`",
                  f"- **checksum** (tensors): `{m.checksum}`",
                  f"- **format**: `{m.format}`",
                  f"- **created**: {m.created or 'unknown'}",
                  f"- **interface**: {describe(m.iface)}"]
        if m.description:
            lines.append(f"- **description**: {m.description}")
        lines += ["", "**Interface** (the seam `hide compose` checks):", "", "| field | value |", "|---|---|"]
        lines += [f"| {k} | `{json.dumps(v)}` |" for k, v in sorted(m.interface.items())]
        lines += ["", "**Evaluation**", ""]
        if m.evaluation:
            lines += ["| layout | success rate | ± std | episodes | notes |", "|---|---|---|---|---|"]
            for layout, res in sorted(m.evaluation.items()):
                std = _pct(res["std"]) if isinstance(res.get("std"), (int, float)) else ""
                notes = ", ".join(f"{k}: {v}" for k, v in sorted(res.items())
                                  if k not in ("success_rate", "std", "episodes", "successes", "per_seed"))
                rate = _pct(res["success_rate"])
                lines.append(f"| {layout} | {rate} | {std} | {res.get('episodes', '')} | {notes} |")
        else:
            lines.append("Not evaluated yet.")
        lines += ["", "**Training command**", "", "```bash", m.training_command, "```", "",
                  "<details><summary>Configuration</summary>", "", "```json",
                  json.dumps(m.config, indent=2, sort_keys=True), "```", "", "</details>", "",
                  "**Software**: " + ", ".join(f"{k} {v}" for k, v in sorted(m.software.items()))]
    use_ref = f"hf://{repo_id}" if repo_id else "REF"
    kinds = {m.kind for m in metas}
    lines += ["", "## Use", "", "```bash"]
    if "planner" in kinds:
        lines.append(f"hide compose --planner {use_ref} --controller ball")
    if "controller" in kinds:
        lines.append(f"hide compose --planner ant --controller {use_ref}")
    lines += [f"hide zoo pull {use_ref}", "```", "",
              "## Citation", "", f"{PAPER_AUTHORS}. *{PAPER_TITLE}*. {PAPER_VENUE}. arXiv:{PAPER_ARXIV}.", "",
              "```bibtex", BIBTEX, "```", ""]
    return "\n".join(lines)


def model_card(metas: Sequence[ArtifactMeta], repo_id: str | None = None,
               filenames: Sequence[str] | None = None) -> str:
    """The whole README.md: the hub metadata block, then the body."""
    data = card_data(metas, repo_id)
    return f"---\n{data.to_yaml()}\n---\n\n{card_body(metas, repo_id, filenames)}"
