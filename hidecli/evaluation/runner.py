"""The parallel episode runner: several environments stepped together, the policy batched over them.

    run_episodes(make_env, layouts, n_episodes, policy_factory, *, seed=0, n_envs=8, threads=2,
                 processes=1, progress=None) -> list[EpisodeRecord]

What an episode is (and why the results do not depend on the parallelism)
-------------------------------------------------------------------------
Episode ``i`` (0-based) runs on ``layouts[i % len(layouts)]``: for a single named layout every episode
uses it; for a layout set (``random-500``) episode ``i`` is maze ``i`` (the set cycles when there are
more episodes than mazes). It starts with ``env.reset(seed=episode_seed(seed, i), options={"layout":
i % len(layouts)})``, so its mazes, start noise and (for a deterministic policy) its outcome are a function
of ``(seed, i)`` alone. Episodes are handed to environment slots in whatever order slots become free;
records come back sorted by episode. Hence the one-environment loop (``n_envs=1, threads=1``) and any
parallel configuration give the same records *provided the policy computes each row of a batch
independently of the other rows* (see the caveat below).

Parallelism
-----------
* ``n_envs`` environments per process; each step the policy gets **one** batched call for all active
  slots (``policy.act``), then the environments are stepped (and, when an episode ends, reset onto the next
  episode) by ``threads`` threads. MuJoCo's ``mj_step`` releases the GIL, so two threads use both cores
  where the physics dominates (the ant: RK4, frame skip 10).
* ``processes > 1`` runs that many worker processes, each with ``n_envs // processes`` environments and
  its own policy (``policy_factory()`` is called in each, with torch limited to one thread), taking
  episodes from one shared counter. This also parallelises the GIL-held Python work of cheap
  environments (the ball) and the per-maze model compilation of layout sets. Workers are forked where
  the platform can (Linux: no start-up cost beyond the policy and the environments); with
  ``start_method="spawn"`` (the only choice on macOS/Windows) each worker imports hide again (seconds) and
  ``make_env``, ``layouts`` and ``policy_factory`` must be picklable (module-level functions,
  ``functools.partial`` of them, plain data).

The policy protocol (`BatchPolicy`)
-----------------------------------
``policy_factory()`` returns an object with

* ``reset(slot, env, obs, episode)`` — an episode (`EpisodeSpec`) starts in environment slot ``slot``
  (``env`` is that slot's environment, ``obs`` its first observation); forget that slot's state;
* ``act(slots, envs, obs) -> actions`` — one action row per listed slot, shape ``(len(slots), act_dim)``;
* optionally ``finish(slot) -> dict`` — extra JSON-able per-episode numbers (e.g. subgoals proposed),
  stored in `EpisodeRecord.extra`.

Caveat (floating point): batched float32 matrix products (BLAS) round a row differently from the
same row computed alone, and a trained agent's episodes are chaotic enough for such last-bit differences
to change them (measured: the same 40 random-maze episodes of a trained ball gave 32, 32 and 31 successes
with 1 environment, 8 environments and 2 processes). `hidecli.evaluation.policies.HierarchicalPolicy`
therefore runs its controller through a batch-invariant forward (each row bit-identical to that row
alone; with it the three runs agree exactly). Its planner's window network stays batched in torch: its
last bits can differ with the batch, which changed none of 2,560 proposals of a trained planner checked
(a change needs a cell exactly on the window's edge). The scripted policies compute per row. The tests
check bit-identical records.
"""

from __future__ import annotations

import threading
import traceback
from dataclasses import asdict, dataclass, field
from typing import Any, Callable, Iterator, Protocol, Sequence

import numpy as np

from hidecli.errors import HideError


# ---------------------------------------------------------------------------------------------- records
@dataclass(frozen=True)
class EpisodeSpec:
    """Which episode a slot runs: its number, the layout index in the set, and its reset seed."""

    index: int
    layout_index: int
    seed: int


@dataclass
class EpisodeRecord:
    """The outcome of one test episode."""

    episode: int
    """Episode number i (0-based) within this evaluation."""
    layout: str
    """Name of the layout (the maze's own name for a layout set)."""
    layout_index: int
    """Index of that layout in the set (i mod set size)."""
    seed: int
    """The seed the environment was reset with (`episode_seed(seed, i)`)."""
    success: bool
    """Whether the goal was reached."""
    steps: int
    """Environment steps taken (until success, or the layout's max_steps)."""
    extra: dict[str, Any] = field(default_factory=dict)
    """Per-episode numbers the policy reported (`policy.finish`), e.g. {"subgoals": 12}."""

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


class BatchPolicy(Protocol):
    def reset(self, slot: int, env, obs: dict, episode: EpisodeSpec) -> None: ...

    def act(self, slots: Sequence[int], envs: Sequence, obs: Sequence[dict]) -> np.ndarray: ...


def episode_seed(seed: int, index: int) -> int:
    """The reset seed of episode `index` under evaluation seed `seed` (a 32-bit integer)."""
    if seed < 0 or index < 0:
        raise HideError(f"seeds must be >= 0 (got seed {seed}, episode {index})")
    return int(np.random.SeedSequence([int(seed), int(index)]).generate_state(1, dtype=np.uint32)[0])


def episode_specs(n_episodes: int, n_layouts: int, seed: int) -> list[EpisodeSpec]:
    """Episode i -> layout i mod n_layouts, seed episode_seed(seed, i)."""
    if n_layouts < 1:
        raise HideError("no layouts to evaluate on")
    return [EpisodeSpec(i, i % n_layouts, episode_seed(seed, i)) for i in range(int(n_episodes))]


# ---------------------------------------------------------------------------------------------- the loop
class _Slot:
    __slots__ = ("env", "spec", "obs", "steps", "success", "record")

    def __init__(self, env):
        self.env = env
        self.spec: EpisodeSpec | None = None
        self.obs: dict | None = None
        self.steps = 0
        self.success = False
        self.record: EpisodeRecord | None = None


def _start(slot: _Slot, spec: EpisodeSpec) -> None:
    obs, info = slot.env.reset(seed=spec.seed, options={"layout": spec.layout_index})
    slot.spec, slot.obs, slot.steps = spec, obs, 0
    slot.success = bool(info.get("is_success", False))


def _run_local(make_env: Callable, layouts, take: Callable[[], EpisodeSpec | None], policy, n_envs: int,
               threads: int, emit: Callable[[EpisodeRecord], None]) -> None:
    """The batched loop of one process: `take()` hands out episodes until it returns None."""
    threads = max(1, int(threads))
    slots: list[_Slot] = []
    for _ in range(max(1, int(n_envs))):
        spec = take()
        if spec is None:
            break
        slot = _Slot(make_env(layouts))
        slots.append(slot)
        _start(slot, spec)
    if not slots:
        return
    for k, slot in enumerate(slots):
        policy.reset(k, slot.env, slot.obs, slot.spec)
    finish = getattr(policy, "finish", None)
    lock = threading.Lock()

    def step_one(k: int, action) -> None:
        """Step slot k; when its episode ends, record it and reset onto the next episode (or retire it)."""
        slot = slots[k]
        obs, _, terminated, truncated, info = slot.env.step(action)
        slot.obs = obs
        slot.steps += 1
        slot.success = slot.success or bool(info.get("is_success", False))
        if terminated or truncated:
            spec = slot.spec
            layout = slot.env.layouts[spec.layout_index].name
            slot.record = EpisodeRecord(spec.index, layout, spec.layout_index, spec.seed, bool(slot.success),
                                        slot.steps)
            with lock:
                nxt = take()
            if nxt is None:
                slot.spec = None
            else:
                _start(slot, nxt)

    pool = None
    if threads > 1:
        from concurrent.futures import ThreadPoolExecutor

        pool = ThreadPoolExecutor(max_workers=threads - 1, thread_name_prefix="hide-eval")
    try:
        while True:
            active = [k for k, s in enumerate(slots) if s.spec is not None]
            if not active:
                break
            actions = np.asarray(policy.act(active, [slots[k].env for k in active], [slots[k].obs for k in active]))
            if actions.shape[0] != len(active):
                raise HideError(f"policy returned {actions.shape[0]} actions for {len(active)} environments")
            if pool is None or len(active) == 1:
                for j, k in enumerate(active):
                    step_one(k, actions[j])
            else:
                jobs = iter(range(len(active)))
                jobs_lock = threading.Lock()

                def worker() -> None:
                    while True:
                        with jobs_lock:
                            j = next(jobs, None)
                        if j is None:
                            return
                        step_one(active[j], actions[j])

                futures = [pool.submit(worker) for _ in range(min(threads - 1, len(active) - 1))]
                worker()
                for f in futures:
                    f.result()
            for k in active:
                slot = slots[k]
                rec = slot.record
                if rec is None:
                    continue
                slot.record = None
                if finish is not None:
                    rec.extra = dict(finish(k) or {})
                emit(rec)
                if slot.spec is not None:
                    policy.reset(k, slot.env, slot.obs, slot.spec)
    finally:
        if pool is not None:
            pool.shutdown(wait=True)
        for s in slots:
            try:
                s.env.close()
            except Exception:  # pragma: no cover - closing is best effort
                pass


# ---------------------------------------------------------------------------------------------- processes
def _process_main(make_env, layouts, specs, policy_factory, n_envs, threads, counter, out_q) -> None:
    """A worker process: its own policy and environments, episodes from the shared counter."""
    try:
        try:
            import torch

            torch.set_num_threads(1)
        except ImportError:  # pragma: no cover
            pass
        policy = policy_factory()

        def take() -> EpisodeSpec | None:
            with counter.get_lock():
                i = counter.value
                if i >= len(specs):
                    return None
                counter.value = i + 1
            return specs[i]

        _run_local(make_env, layouts, take, policy, n_envs, threads, lambda r: out_q.put(("record", r)))
        out_q.put(("end", None))
    except HideError as e:
        out_q.put(("hide_error", str(e)))
    except BaseException:  # noqa: BLE001 - reported to the parent, which raises
        out_q.put(("error", traceback.format_exc()))


def _start_method(requested: str | None) -> str:
    import multiprocessing as mp

    methods = mp.get_all_start_methods()
    if requested:
        if requested not in methods:
            raise HideError(f"start method {requested!r} is not available here ({', '.join(methods)})")
        return requested
    return "fork" if "fork" in methods else "spawn"


def _run_processes(make_env, layouts, specs, policy_factory, n_envs, threads, processes, emit,
                   start_method: str | None = None) -> None:
    import multiprocessing as mp
    import queue as _queue

    ctx = mp.get_context(_start_method(start_method))
    counter = ctx.Value("q", 0)
    out_q = ctx.Queue()
    per = max(1, int(n_envs) // processes)
    procs = [ctx.Process(target=_process_main, name=f"hide-eval-{p}", daemon=True,
                         args=(make_env, layouts, specs, policy_factory, per, threads, counter, out_q))
             for p in range(processes)]
    for p in procs:
        p.start()
    ended = 0
    try:
        while ended < len(procs):
            try:
                kind, payload = out_q.get(timeout=1.0)
            except _queue.Empty:
                dead = [p for p in procs if not p.is_alive() and p.exitcode not in (0, None)]
                if dead:
                    raise RuntimeError(f"evaluation worker {dead[0].name} died (exit code {dead[0].exitcode})")
                continue
            if kind == "record":
                emit(payload)
            elif kind == "end":
                ended += 1
            elif kind == "hide_error":
                raise HideError(payload)
            else:
                raise RuntimeError(f"evaluation worker failed:\n{payload}")
    finally:
        for p in procs:
            if p.is_alive() and ended < len(procs):
                p.terminate()
        for p in procs:
            p.join(timeout=10)


# ---------------------------------------------------------------------------------------------- entry point
def run_episodes(make_env: Callable[[Any], Any], layouts, n_episodes: int, policy_factory: Callable[[], Any], *,
                 seed: int = 0, n_envs: int = 8, threads: int = 2, processes: int = 1,
                 progress: Callable[[EpisodeRecord], None] | None = None,
                 start_method: str | None = None) -> list[EpisodeRecord]:
    """Run `n_episodes` test episodes and return their records, sorted by episode number.

    make_env(layouts) -> a hide environment holding that layout set (e.g. ``functools.partial(
        hidecli.envs.make_env, "ball")``); called once per environment slot.
    layouts: what make_env accepts — a list of `Layout` (its length decides the cycling) or a reference.
    policy_factory() -> a `BatchPolicy` (see the module docstring); called once per process.
    seed: the evaluation seed; episode i is reset with `episode_seed(seed, i)`.
    n_envs: environments in total (split over processes); threads: stepping threads per process;
    processes: worker processes (1 = run in this process); start_method: "fork" (default where available)
    or "spawn". progress(record) is called, in this process, as each episode finishes (in completion
    order).
    """
    from hidecli.layouts import load_layouts

    lays = load_layouts(layouts) if not isinstance(layouts, list) else layouts
    n_episodes = int(n_episodes)
    if n_episodes < 0:
        raise HideError(f"episodes must be >= 0, not {n_episodes}")
    specs = episode_specs(n_episodes, len(lays), seed)
    records: list[EpisodeRecord] = []

    def emit(rec: EpisodeRecord) -> None:
        records.append(rec)
        if progress is not None:
            progress(rec)

    if n_episodes == 0:
        return records
    processes = max(1, min(int(processes), n_episodes))
    n_envs = max(1, min(int(n_envs), n_episodes))
    if processes == 1:
        it: Iterator[EpisodeSpec] = iter(specs)
        _run_local(make_env, lays, lambda: next(it, None), policy_factory(), n_envs, threads, emit)
    else:
        _run_processes(make_env, lays, specs, policy_factory, max(n_envs, processes), threads, processes, emit,
                       start_method)
    records.sort(key=lambda r: r.episode)
    if len(records) != n_episodes or any(r.episode != i for i, r in enumerate(records)):  # pragma: no cover
        raise RuntimeError(f"internal: {len(records)} records for {n_episodes} episodes")
    return records


__all__ = ["BatchPolicy", "EpisodeRecord", "EpisodeSpec", "episode_seed", "episode_specs", "run_episodes"]
