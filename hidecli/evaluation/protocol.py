"""The evaluation protocol of SPEC §8: N test episodes per layout and training seed, success rate per
layout, mean ± standard deviation across seeds.

    agents = resolve_agent("ball", seeds=[0, 1, 2])         # one `SeedAgent` per training seed
    result = evaluate(agents, ["complex-training", "random-500"], episodes=500)
    write_json(result, "eval.json"); write_csv(result, "eval.csv")     (hidecli.evaluation.results)

What AGENT may be (`resolve_agent`)
-----------------------------------
* a composed-agent manifest written by `hide compose` (a ``.json`` file, format ``hide-composed/1``);
* a zoo name or artifact reference: ``ball`` (the zoo's default ball planner with the default ball
  controller), ``ball/planner@v1`` or a planner ``.safetensors`` file or ``hf://OWNER/REPO[@REV]/FILE``
  (paired with the default controller of the planner's agent), ``hf://OWNER/REPO[@REV]`` (its
  ``planner.safetensors`` and ``controller.safetensors``);
* ``PLANNER+CONTROLLER``: two references, composed on the fly (``ant/planner@v1+ball``; a run folder on
  either side stands for its best layer);
* a training run folder (`hidecli.training.runs`): its ``best/`` layers (else ``final/``); a planner run
  with a frozen controller uses the controller its configuration names; a folder holding run folders
  (one per seed) evaluates each of them.

Seeds (``seeds=``): for zoo names, the training seeds of the default (or named) version to evaluate —
``[0, 1, 2]`` or ``"all"``; a layer kind with no artifact of that seed (say one controller shared by five
planner seeds) uses its default. Any reference may contain ``{seed}``, replaced by each seed
(``runs/ball-seed{seed}``). For a folder of runs, seeds select among them. Without seeds a zoo name
gives its default layer (one seed); a folder of runs gives all of its runs.

Every agent is checked with `hidecli.zoo.compose.check_fit`; it runs in the environments of its
controller's agent (`env_id`).
"""

from __future__ import annotations

import functools
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

from hidecli.errors import ArtifactError, HideError
from hidecli.evaluation.runner import EpisodeRecord, run_episodes

DEFAULT_EPISODES = 500
DEFAULT_LAYOUTS = {
    "maze": ["complex-training", "complex-backward", "complex-flipped", "random-500"],
    "arm": ["arm-maze", "arm-random-500"],
    "reacher": ["reacher-default", "reacher-random-500"],
}
_FAMILY = {"ant": "maze", "ball": "maze", "arm": "arm", "reacher": "reacher"}


# ---------------------------------------------------------------------------------------------- agents
@dataclass
class SeedAgent:
    """One training seed's planner + controller, ready to evaluate."""

    composed: Any
    """A `hidecli.zoo.compose.ComposedAgent` (planner and controller artifacts, verified and fitting)."""
    source: str
    """How it was named: "composed", "zoo", "pair", "path", "hub", "run"."""
    run: str | None = None
    """The training run folder, for runs."""

    @property
    def seed(self) -> int:
        """The training seed (the planner's; the controller's seed is in `provenance`)."""
        return int(self.composed.planner.meta.seed)

    @property
    def agent(self) -> str:
        return self.composed.agent

    @property
    def env_id(self) -> str:
        return self.composed.env_id

    @property
    def name(self) -> str:
        return self.composed.name

    def provenance(self) -> dict[str, Any]:
        """Seed, source and both layers as resolved (reference, checksum, file sha256, zoo name or hub repo
        and commit or path)."""
        d: dict[str, Any] = {"seed": self.seed, "source": self.source, "name": self.name}
        if self.run is not None:
            d["run"] = self.run
        if self.composed.manifest_path is not None:
            d["manifest"] = str(self.composed.manifest_path)
        d.update(self.composed.provenance())
        return d

    def policy_factory(self) -> Callable[[], Any]:
        """A picklable factory of this agent's `HierarchicalPolicy` (reloads and re-verifies the files)."""
        from hidecli.evaluation.policies import hierarchical_policy_from_files

        return functools.partial(hierarchical_policy_from_files, str(self.composed.planner.path),
                                 str(self.composed.controller.path), int(self.composed.horizon))

    def env_factory(self) -> Callable[[Any], Any]:
        from hidecli.envs import make_env

        return functools.partial(make_env, self.agent)


def parse_seeds(text: str | None) -> list[int] | str | None:
    """`--seeds` text: "0,1,2", "0-4", "all" or None."""
    if text is None or not str(text).strip():
        return None
    t = str(text).strip()
    if t == "all":
        return "all"
    out: list[int] = []
    for part in t.split(","):
        part = part.strip()
        try:
            if "-" in part:
                a, b = (int(x) for x in part.split("-", 1))
                if b < a:
                    raise ValueError
                out.extend(range(a, b + 1))
            else:
                out.append(int(part))
        except ValueError:
            raise HideError(f"--seeds: {part!r} is not a seed, a range (0-4) or 'all'") from None
    if any(s < 0 for s in out):
        raise HideError("--seeds: seeds are >= 0")
    if len(set(out)) != len(out):
        raise HideError(f"--seeds: {t} names a seed twice")
    return out


def _run_layer(ref, kind: str):
    """A run folder's best (else final) layer file of `kind`; other references unchanged."""
    p = Path(str(ref)).expanduser() if isinstance(ref, (str, Path)) else None
    if p is None or not _is_run(p):
        return ref
    for sub in ("best", "final"):
        f = p / sub / f"{kind}.safetensors"
        if f.is_file():
            return f
    raise HideError(f"{p}: this run has no {kind} layer (no best/ or final/{kind}.safetensors)")


def _compose(planner_ref, controller_ref, zoo_dir) -> Any:
    """compose() of two references; a run folder on either side stands for its best (else final) layer."""
    from hidecli.zoo.compose import compose

    return compose(_run_layer(planner_ref, "planner"), _run_layer(controller_ref, "controller"), zoo_dir=zoo_dir)


def _is_run(p: Path) -> bool:
    return p.is_dir() and (p / "config.json").is_file()


def _run_agent(path: Path, zoo_dir) -> SeedAgent:
    """A training run's best (else final) layers."""
    from hidecli.zoo.artifact import load_artifact
    from hidecli.zoo.compose import ComposedAgent, check_fit

    try:
        doc = json.loads((path / "config.json").read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as e:
        raise HideError(f"{path / 'config.json'}: unreadable run configuration ({e})") from None
    mode = doc.get("mode") if isinstance(doc, dict) else None
    if mode == "controller":
        raise HideError(f"{path}: is a controller-only run (no planner); evaluate it with a planner: "
                        f"hide eval PLANNER+{path}")
    for sub in ("best", "final"):
        folder = path / sub
        if (folder / "planner.safetensors").is_file():
            break
    else:
        raise HideError(f"{path}: this run has no planner layer yet (no best/ or final/planner.safetensors)")
    planner = load_artifact(folder / "planner.safetensors", kind="planner")
    if (folder / "controller.safetensors").is_file():
        controller = load_artifact(folder / "controller.safetensors", kind="controller")
    else:
        ref = (doc.get("config") or {}).get("controller")
        if not ref:
            raise HideError(f"{folder}: has no controller.safetensors and {path / 'config.json'} names no controller")
        ref = _run_layer(ref, "controller")
        controller = load_artifact(ref if isinstance(ref, Path) else str(ref), kind="controller", zoo_dir=zoo_dir)
    diffs = check_fit(planner.meta, controller.meta)
    if diffs:
        raise ArtifactError(f"{path}: " + "; ".join(diffs))
    return SeedAgent(ComposedAgent(planner=planner, controller=controller), "run", run=str(path))


def _split_pair(ref: str) -> tuple[str, str] | None:
    if "+" not in ref or os.path.exists(ref):
        return None
    p, _, c = ref.partition("+")
    if not p or not c:
        raise HideError(f"{ref}: a pair is PLANNER+CONTROLLER, both non-empty")
    return p, c


def _zoo_layers(ref: str, kind: str, zoo_dir) -> dict[int, str]:
    """{seed: canonical zoo name} of every seed a zoo reference's version offers."""
    from hidecli.zoo.refs import resolve_all

    return {int(r.zoo_name.rsplit("-seed", 1)[1]): r.zoo_name for r in resolve_all(ref, kind, zoo_dir)}


def _is_zoo_name(ref: str) -> bool:
    from hidecli.zoo.refs import _ZOO_RE, _looks_like_path, is_hub_ref

    return not is_hub_ref(ref) and not _looks_like_path(ref) and bool(_ZOO_RE.match(ref))


def _controllers_for(agent: str, tag: str | None, zoo_dir) -> dict[int, str]:
    """The controllers a zoo planner is paired with: those of the same version tag when the zoo has that
    version, else the default version's; {seed: zoo name}."""
    if tag:
        version = tag.split("-seed", 1)[0]
        try:
            return _zoo_layers(f"{agent}/controller@{version}", "controller", zoo_dir)
        except ArtifactError:
            pass
    return _zoo_layers(f"{agent}/controller", "controller", zoo_dir)


def _pick_controller(controllers: dict[int, str], seed: int) -> str:
    return controllers.get(seed, controllers[min(controllers)])


def _single(ref: str, zoo_dir, seeds) -> list[SeedAgent]:
    """A zoo name, artifact path or hub reference (no {seed}, not a pair, not a run)."""
    from hidecli.zoo.artifact import read_meta
    from hidecli.zoo.refs import _ZOO_RE, is_hub_ref, resolve

    if is_hub_ref(ref) and not parse_hf_has_file(ref):
        if seeds is not None:
            raise HideError(f"{ref}: --seeds needs {{seed}} in a hub reference")
        return [SeedAgent(_compose(ref, ref, zoo_dir), "hub")]
    if _is_zoo_name(ref):
        m = _ZOO_RE.match(ref)
        agent, kind, tag = m.group("agent"), m.group("kind"), m.group("tag")
        if kind == "controller":
            raise HideError(f"{ref}: names a controller; evaluate a planner with it: hide eval PLANNER+{ref}")
        if seeds is not None and tag and "-seed" in tag:
            raise HideError(f"{ref}: names one seed already; drop --seeds or the -seedS tag")
        planners = _zoo_layers(f"{agent}/planner" + (f"@{tag}" if tag else ""), "planner", zoo_dir)
        if seeds is None:
            from hidecli.zoo.refs import resolve as _resolve

            first = _resolve(f"{agent}/planner" + (f"@{tag}" if tag else ""), "planner", zoo_dir).zoo_name
            want = [int(first.rsplit("-seed", 1)[1])]
        elif seeds == "all":
            want = sorted(planners)
        else:
            want = list(seeds)
            missing = [s for s in want if s not in planners]
            if missing:
                have = ", ".join(str(s) for s in sorted(planners))
                raise HideError(f"{ref}: the zoo has no {agent} planner of seed {missing[0]} in "
                                f"{planners[min(planners)].split('-seed')[0]} (seeds: {have})")
        controllers = _controllers_for(agent, tag, zoo_dir)
        return [SeedAgent(_compose(planners[s], _pick_controller(controllers, s), zoo_dir), "zoo") for s in want]
    # a file (path or hub): a planner, paired with its agent's default zoo controller
    if seeds is not None:
        raise HideError(f"{ref}: --seeds needs {{seed}} in a file reference (e.g. runs/seed{{seed}}/planner.safetensors)")
    if not is_hub_ref(ref) and not Path(ref).expanduser().exists():
        from hidecli.zoo.refs import ZOO_GRAMMAR

        raise HideError(f"{ref}: no such file or folder, and not a zoo name ({ZOO_GRAMMAR}); AGENT is a "
                        "composed-agent .json, a zoo name, PLANNER+CONTROLLER, a planner file, hf://..., or a "
                        "training run folder")
    res = resolve(ref, kind="planner" if is_hub_ref(ref) else None, zoo_dir=zoo_dir)
    meta = read_meta(res.path, where=res.display)
    if meta.kind == "controller":
        raise HideError(f"{ref}: is a controller; evaluate a planner with it: hide eval PLANNER+{ref}")
    controllers = _controllers_for(meta.agent, None, zoo_dir)
    return [SeedAgent(_compose(res, _pick_controller(controllers, meta.seed), zoo_dir), "hub" if is_hub_ref(ref) else "path")]


def parse_hf_has_file(ref: str) -> bool:
    """Whether a hub reference names its file (`hf://o/r/planner.safetensors`), not just a repository."""
    from hidecli.zoo.refs import parse_hf

    try:
        parse_hf(ref, None)
        return True
    except ArtifactError:
        return False


def resolve_agent(ref: str, seeds: "Sequence[int] | str | None" = None, *,
                  zoo_dir: str | os.PathLike | None = None) -> list[SeedAgent]:
    """What AGENT names, one `SeedAgent` per training seed (see the module docstring). HideError when it
    names nothing loadable, with a one-line reason."""
    ref = str(ref).strip()
    if not ref:
        raise HideError("AGENT is empty")
    if "{seed}" in ref:
        if seeds is None or seeds == "all":
            raise HideError(f"{ref}: contains {{seed}}; say which seeds with --seeds 0,1,2")
        out: list[SeedAgent] = []
        for s in seeds:
            out.extend(resolve_agent(ref.replace("{seed}", str(s)), None, zoo_dir=zoo_dir))
        return out
    from hidecli.zoo.compose import is_manifest, load_composed

    p = Path(ref).expanduser()
    if p.suffix == ".json" and p.is_file():
        if not is_manifest(p):
            raise HideError(f"{ref}: not a composed-agent manifest (write one with hide compose)")
        if seeds is not None:
            raise HideError(f"{ref}: a composed agent has one planner and one controller; put {{seed}} in its "
                            "path to evaluate several")
        return [SeedAgent(load_composed(p, zoo_dir=zoo_dir), "composed")]
    if _is_run(p):
        if seeds is not None:
            raise HideError(f"{ref}: is one run; put {{seed}} in its path, or name the folder that holds the runs")
        return [_run_agent(p, zoo_dir)]
    if p.is_dir():
        runs = sorted(q for q in p.iterdir() if _is_run(q))
        if not runs:
            raise HideError(f"{ref}: a folder, but neither a training run (no config.json) nor a folder of runs")
        agents = [_run_agent(q, zoo_dir) for q in runs]
        if seeds not in (None, "all"):
            by_seed = {a.seed: a for a in agents}
            missing = [s for s in seeds if s not in by_seed]
            if missing:
                raise HideError(f"{ref}: no run of seed {missing[0]} (seeds: {', '.join(map(str, sorted(by_seed)))})")
            agents = [by_seed[s] for s in seeds]
        seen: dict[int, str] = {}
        for a in agents:
            if a.seed in seen:
                raise HideError(f"{ref}: runs {seen[a.seed]} and {a.run} have the same seed {a.seed}")
            seen[a.seed] = a.run or ""
        return agents
    pair = _split_pair(ref)
    if pair is not None:
        if seeds is not None:
            raise HideError(f"{ref}: --seeds with a pair needs {{seed}} in it (e.g. ball/planner@v1-seed{{seed}}+ball)")
        return [SeedAgent(_compose(pair[0], pair[1], zoo_dir), "pair")]
    return _single(ref, zoo_dir, seeds)


# ---------------------------------------------------------------------------------------------- evaluation
@dataclass
class LayoutResult:
    """One layout (or layout set) evaluated for every seed."""

    layout: str
    mazes: int
    """How many layouts the set holds (1 for a named layout)."""
    episodes: int = 0
    """Episodes per seed."""
    records: dict[int, list[EpisodeRecord]] = field(default_factory=dict)
    """{training seed: the episodes' records}."""


@dataclass
class Evaluation:
    """What `evaluate` returns; `hidecli.evaluation.results` summarises and writes it."""

    agent_ref: str
    agents: list[SeedAgent]
    layouts: list[LayoutResult]
    episodes: int
    """Episodes per seed (the largest, when layouts got different counts; each LayoutResult has its own)."""
    episode_seed: int
    wall_s: float = 0.0


def default_layouts(agents: Sequence[SeedAgent]) -> list[str]:
    fam = _FAMILY.get(agents[0].agent, "maze") if agents else "maze"
    return list(DEFAULT_LAYOUTS[fam])


def cycling_note(layout: str, mazes: int, episodes: int) -> str | None:
    """A line saying how a layout set meets the episode count, or None when nothing needs saying."""
    if mazes <= 1 or mazes == episodes:
        return None
    if mazes > episodes:
        return f"{layout}: {episodes} episodes use the first {episodes} of its {mazes} layouts"
    return (f"{layout}: {mazes} layouts for {episodes} episodes, so the set cycles (episode i uses layout "
            f"i mod {mazes})")


def evaluate(agents: Sequence[SeedAgent], layouts: Sequence[str], *,
             episodes: "int | Mapping[str, int]" = DEFAULT_EPISODES,
             episode_seed: int = 0, n_envs: int = 8, threads: int = 2, processes: int = 1,
             progress: Callable[[EpisodeRecord], None] | None = None,
             on_phase: Callable[[str, int, int], None] | None = None, agent_ref: str = "",
             make_env: Callable | None = None, policy_factories: Sequence[Callable] | None = None) -> Evaluation:
    """Evaluate every agent (seed) on every layout with `episodes` episodes each (SPEC §8); `episodes` may
    also map layout names to counts (a layout it does not name gets DEFAULT_EPISODES).

    Episode i of a layout uses layout i mod set-size and reset seed episode_seed(episode_seed, i), the
    same for every training seed. `progress(record)` is called after every episode, `on_phase(layout,
    seed, mazes)` before each layout x seed. `make_env` / `policy_factories` override the agents' own
    (tests, benchmarks). The parallelism (`n_envs`, `threads`, `processes`) does not change the results
    (see `hidecli.evaluation.runner`).
    """
    import time

    from hidecli.layouts import load_layouts

    if not agents and policy_factories is None:
        raise HideError("nothing to evaluate")
    counts = {str(n): int(episodes.get(n, DEFAULT_EPISODES)) if isinstance(episodes, Mapping) else int(episodes)
              for n in layouts}
    for n, c in counts.items():
        if c < 1:
            raise HideError(f"--episodes must be >= 1, not {c}" + (f" ({n})" if isinstance(episodes, Mapping) else ""))
    t0 = time.monotonic()
    sets = [(name, load_layouts(name)) for name in layouts]
    results = []
    factories = list(policy_factories) if policy_factories is not None else [a.policy_factory() for a in agents]
    seeds = [a.seed for a in agents] if agents else list(range(len(factories)))
    if len(set(seeds)) != len(seeds):
        raise HideError(f"two agents have the same training seed ({', '.join(map(str, seeds))}); "
                        "evaluate them separately")
    for name, lays in sets:
        lr = LayoutResult(layout=str(name), mazes=len(lays), episodes=counts[str(name)])
        for i, factory in enumerate(factories):
            env_fn = make_env if make_env is not None else agents[i].env_factory()
            if on_phase is not None:
                on_phase(str(name), seeds[i], len(lays))
            lr.records[seeds[i]] = run_episodes(env_fn, lays, lr.episodes, factory, seed=episode_seed, n_envs=n_envs,
                                                threads=threads, processes=processes, progress=progress)
        results.append(lr)
    return Evaluation(agent_ref=agent_ref, agents=list(agents), layouts=results,
                      episodes=max(counts.values()) if counts else 0,
                      episode_seed=int(episode_seed), wall_s=time.monotonic() - t0)


# ---------------------------------------------------------------------------------------------- videos
def _safe(name: str) -> str:
    import re

    return re.sub(r"[^A-Za-z0-9._+-]+", "_", Path(str(name)).name if os.sep in str(name) else str(name)).strip("_")


def write_videos(agent: SeedAgent | None, layouts: Sequence[str], out_dir: str | os.PathLike, *,
                 episode_seed: int = 0, max_frames: int = 300, size: int = 320,
                 make_env: Callable | None = None, policy_factory: Callable | None = None) -> list[tuple[Path, EpisodeRecord]]:
    """One rendered episode per layout: episode 0 of the evaluation (same layout, same reset seed), as
    DIR/<agent name>-<layout>.mp4, with the subgoal marker where the planner put it.

    The episode is first run without pictures (recording actions and subgoals), then replayed — exactly,
    the environment being deterministic given its seed and actions — drawing every k-th step so that the
    video has at most `max_frames` frames (the frame rate is divided by k, so it plays in real time).
    """
    import math

    from hidecli.envs.video import Mp4Writer
    from hidecli.evaluation.runner import episode_specs
    from hidecli.layouts import load_layouts

    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise HideError(f"{out}: --video needs a folder, this is a file")
    out.mkdir(parents=True, exist_ok=True)
    env_fn = make_env if make_env is not None else agent.env_factory()
    policy = (policy_factory if policy_factory is not None else agent.policy_factory())()
    label = _safe(agent.name) if agent is not None else "policy"
    written = []
    for name in layouts:
        lays = load_layouts(name)
        env = env_fn(lays)
        try:
            spec = episode_specs(1, len(lays), episode_seed)[0]
            obs, info = env.reset(seed=spec.seed, options={"layout": spec.layout_index})
            policy.reset(0, env, obs, spec)
            actions, subgoals = [], []
            success = bool(info.get("is_success", False))
            while True:
                a = policy.act([0], [env], [obs])[0]
                actions.append(a)
                subgoals.append(None if env.subgoal is None else env.subgoal.copy())
                obs, _, term, trunc, info = env.step(a)
                success = success or bool(info.get("is_success", False))
                if term or trunc:
                    break
            rec = EpisodeRecord(spec.index, env.layout.name, spec.layout_index, spec.seed, success, len(actions))
            stride = max(1, math.ceil((len(actions) + 1) / max(1, int(max_frames))))
            fps = max(1.0, env.metadata.get("render_fps", 10) / stride)
            path = out / f"{label}-{_safe(name)}.mp4"
            env.reset(seed=spec.seed, options={"layout": spec.layout_index})
            with Mp4Writer(path, fps) as video:
                env.set_subgoal(subgoals[0])
                video.append(env.render_frame(size, size))
                for t, a in enumerate(actions):
                    env.set_subgoal(subgoals[t])
                    env.step(a)
                    if (t + 1) % stride == 0 or t + 1 == len(actions):
                        video.append(env.render_frame(size, size))
            written.append((path, rec))
        finally:
            env.close()
    return written


__all__ = ["DEFAULT_EPISODES", "DEFAULT_LAYOUTS", "Evaluation", "LayoutResult", "SeedAgent", "cycling_note",
           "default_layouts", "evaluate", "parse_seeds", "resolve_agent", "write_videos"]
