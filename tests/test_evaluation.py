"""The parallel episode runner, the test-time HiDe policy, the protocol's agent resolution and the results."""

from __future__ import annotations

import dataclasses
import functools
import json
import math

import numpy as np
import pytest

from hidecli.envs import make_env
from hidecli.errors import HideError
from hidecli.evaluation import policies
from hidecli.evaluation.protocol import (Evaluation, LayoutResult, cycling_note, evaluate, parse_seeds,
                                         resolve_agent)
from hidecli.evaluation.results import CSV_COLUMNS, csv_rows, layout_summary, mean_std, to_json_dict, write_csv
from hidecli.evaluation.runner import EpisodeRecord, episode_seed, episode_specs, run_episodes
from hidecli.layouts import load_layouts

BALL = functools.partial(make_env, "ball")


def _short(name: str, max_steps: int, n: int | None = None):
    lays = load_layouts(name)[:n] if n else load_layouts(name)
    return [dataclasses.replace(lay, max_steps=max_steps) for lay in lays]


def _key(records):
    return [(r.episode, r.layout, r.layout_index, r.seed, r.success, r.steps) for r in records]


# ---------------------------------------------------------------------------------------------- runner
@pytest.fixture(scope="module")
def mazes():
    # 6 random mazes, 70 steps: the scripted ball reaches some goals (62-64 steps) and misses others (77-80)
    return _short("random-500", 70, 6)


@pytest.fixture(scope="module")
def one_env_records(mazes):
    return run_episodes(BALL, mazes, 9, policies.scripted_ball_factory, seed=3, n_envs=1, threads=1)


def test_one_env_records_have_both_outcomes(one_env_records):
    outcomes = {r.success for r in one_env_records}
    assert outcomes == {True, False}
    assert all(r.steps == 70 for r in one_env_records if not r.success)


@pytest.mark.parametrize("n_envs,threads", [(3, 2), (4, 1), (9, 2)])
def test_parallel_equals_one_env(mazes, one_env_records, n_envs, threads):
    recs = run_episodes(BALL, mazes, 9, policies.scripted_ball_factory, seed=3, n_envs=n_envs, threads=threads)
    assert _key(recs) == _key(one_env_records)


def test_processes_equal_one_env(mazes, one_env_records):
    seen = []
    recs = run_episodes(BALL, mazes, 9, policies.scripted_ball_factory, seed=3, n_envs=4, threads=1, processes=2,
                        progress=seen.append)
    assert _key(recs) == _key(one_env_records)
    assert sorted(r.episode for r in seen) == list(range(9))


def test_other_seed_other_episodes(mazes, one_env_records):
    recs = run_episodes(BALL, mazes, 9, policies.scripted_ball_factory, seed=4, n_envs=3)
    assert [r.seed for r in recs] != [r.seed for r in one_env_records]
    assert [r.seed for r in recs] == [episode_seed(4, i) for i in range(9)]


def test_layouts_cycle_episode_i_is_maze_i(mazes):
    lays = mazes[:4]
    seen = {}

    class Probe(policies.RandomPolicy):
        def reset(self, slot, env, obs, episode=None):
            super().reset(slot, env, obs, episode)
            seen[episode.index] = (env.layout.name, tuple(np.asarray(obs["desired_goal"]).round(6)))

    low, high = [-1.0, -1.0], [1.0, 1.0]
    recs = run_episodes(BALL, [dataclasses.replace(x, max_steps=2) for x in lays], 10,
                        lambda: Probe(low, high), n_envs=3, threads=2)
    assert [r.layout_index for r in recs] == [i % 4 for i in range(10)]
    assert [r.layout for r in recs] == [lays[i % 4].name for i in range(10)]
    assert [seen[i][0] for i in range(10)] == [lays[i % 4].name for i in range(10)]
    env = BALL(lays)
    for i in range(10):  # the goal each episode saw is that maze's goal
        env.reset(options={"layout": i % 4})
        assert seen[i][1] == tuple(env.goal.round(6))
    assert episode_specs(7, 3, 0)[5].layout_index == 2


def test_single_named_layout_repeats():
    lays = _short("complex-training", 3)
    recs = run_episodes(BALL, lays, 5, lambda: policies.RandomPolicy([-1, -1], [1, 1]), n_envs=2)
    assert [r.layout for r in recs] == ["complex-training"] * 5
    assert len({r.seed for r in recs}) == 5


def test_bad_policy_rows_refused(mazes):
    class Bad(policies.RandomPolicy):
        def act(self, slots, envs, obs):
            return np.zeros((len(slots) + 1, 2), np.float32)

    with pytest.raises(HideError, match="actions for"):
        run_episodes(BALL, mazes, 2, lambda: Bad([-1, -1], [1, 1]), n_envs=2)


def test_zero_episodes_and_seed_checks(mazes):
    assert run_episodes(BALL, mazes, 0, policies.scripted_ball_factory) == []
    with pytest.raises(HideError):
        episode_seed(-1, 0)


# ---------------------------------------------------------------------------------------------- HiDe policy
@pytest.fixture(scope="module")
def untrained():
    import torch

    torch.set_num_threads(1)
    return policies.untrained_policy("ball", seed=1, horizon=4)


def test_cached_values_match_planner_act(untrained):
    """The policy's per-episode value cache proposes exactly what Planner.act proposes."""
    pol = untrained
    assert pol.cache_values  # Planner.plan(values=...) exists: the cached path is the one in use
    env = BALL(load_layouts("random-500")[:3])
    rng = np.random.default_rng(0)
    for i in range(3):
        obs, _ = env.reset(seed=i, options={"layout": i})
        pol.reset(0, env, obs)
        free = np.argwhere(obs["map"][0] > 0.5)
        pos_m = free[rng.choice(len(free), 5)] + rng.uniform(0.05, 0.95, (5, 2))
        maps = np.repeat(obs["map"][None], 5, axis=0)
        want = pol.planner.act(maps, pos_m)
        pol._w.update({k: pol._w[0] for k in range(5)})
        got = pol._propose(list(range(5)), [obs] * 5, pos_m)
        np.testing.assert_array_equal(got, np.asarray(want, dtype=np.float64))


def test_policy_acts_as_hierarchical_agent(untrained):
    """HierarchicalPolicy and the training engineer's HierarchicalAgent take the same actions."""
    from hidecli.agent import HierarchicalAgent

    pol = policies.HierarchicalPolicy(untrained.planner, untrained.controller, untrained.horizon, exact=False)
    adapter = policies.AgentPolicy(HierarchicalAgent(pol.planner, pol.controller, pol.horizon))
    lays = _short("complex-training", 60)
    e1, e2 = BALL(lays), BALL(lays)
    o1, _ = e1.reset(seed=5)
    o2, _ = e2.reset(seed=5)
    pol.reset(0, e1, o1)
    adapter.reset(0, e2, o2)
    for _ in range(60):
        a1 = pol.act([0], [e1], [o1])
        a2 = adapter.act([0], [e2], [o2])
        np.testing.assert_array_equal(a1, a2)
        o1, *_ = e1.step(a1[0])
        o2, *_ = e2.step(a2[0])
    assert pol.finish(0) == adapter.finish(0) and pol.finish(0)["subgoals"] > 1


def test_exact_actor_is_batch_invariant(untrained):
    """Each row of a batch is the float32 result of that row alone (BLAS is not: the reason for it)."""
    c = untrained.controller
    rng = np.random.default_rng(1)
    for n in (1, 2, 3, 5, 8, 13):
        body = rng.normal(size=(n, c.config.obs_dim))
        sub = rng.normal(size=(n, c.config.subgoal_dim)) * 4
        batch = policies.batch_invariant_actor(c, body, sub)
        alone = np.concatenate([policies.batch_invariant_actor(c, body[i:i + 1], sub[i:i + 1]) for i in range(n)])
        np.testing.assert_array_equal(batch, alone)
        np.testing.assert_allclose(batch, c.act(body, sub), atol=1e-5)
        assert batch.dtype == np.float32 and batch.shape == (n, c.config.action_dim)


def pd_controller(kp: float = 0.5, kd: float = 0.4):
    """A ball controller network with hand-set weights: action ~ tanh(kp * subgoal - kd * velocity), through
    the real float32 Actor (ReLU units carry the positive and negative parts), plus small dense noise. It
    reaches subgoals, so HiDe episodes with it end at different steps, some in success."""
    import torch

    from hidecli.control import Controller, ControllerConfig

    c = Controller(ControllerConfig.for_env(BALL()))
    lin = [m for m in c.actor.net if isinstance(m, torch.nn.Linear)]
    with torch.no_grad():
        for m in lin:
            m.weight.zero_()
            m.bias.zero_()
        # inputs: body (z, vx, vy, vz, wx, wy, wz) then the subgoal (dx, dy)
        for unit, (idx, sign) in enumerate([(7, 1), (7, -1), (8, 1), (8, -1), (1, 1), (1, -1), (2, 1), (2, -1)]):
            lin[0].weight[unit, idx] = sign
            lin[1].weight[unit, unit] = 1.0
            lin[2].weight[unit, unit] = 1.0
        out = lin[3].weight
        out[0, 0], out[0, 1], out[0, 4], out[0, 5] = kp, -kp, -kd, kd
        out[1, 2], out[1, 3], out[1, 6], out[1, 7] = kp, -kp, -kd, kd
        g = torch.Generator().manual_seed(0)
        for m in lin:  # dense small weights: every output is a sum of many rounded products, as in a trained net
            m.weight.add_(torch.randn(m.weight.shape, generator=g) * 0.01)
            m.bias.add_(torch.randn(m.bias.shape, generator=g) * 0.01)
    c.refresh()
    return c


def pd_hide_policy():
    import torch

    from hidecli.planning import Planner, PlannerConfig

    torch.manual_seed(0)
    return policies.HierarchicalPolicy(Planner(PlannerConfig(ndim=2)), pd_controller(), 40)


def test_hide_policy_parallel_equals_one_env():
    """The real test-time policy (learned-planner code path, float32 controller network) gives the same
    records batched, threaded, in processes or alone."""
    lays = _short("random-500", 200, 8)  # successes after 117 to 195 steps, one miss
    one = run_episodes(BALL, lays, 10, pd_hide_policy, n_envs=1, threads=1)
    assert {r.success for r in one} == {True, False} and len({r.steps for r in one}) > 3
    for kw in (dict(n_envs=5, threads=2), dict(n_envs=10, threads=1), dict(n_envs=4, threads=1, processes=2)):
        par = run_episodes(BALL, lays, 10, pd_hide_policy, **kw)
        assert _key(par) == _key(one), kw
        assert [r.extra for r in par] == [r.extra for r in one]


def test_hide_policy_records_subgoals(untrained):
    lays = _short("complex-training", 12)
    recs = run_episodes(BALL, lays, 3, lambda: policies.untrained_policy("ball", seed=1, horizon=4), n_envs=3)
    assert all(r.extra["subgoals"] >= 3 for r in recs) and all(r.steps == 12 for r in recs)


# ---------------------------------------------------------------------------------------------- results
def _rec(i, success, steps=10):
    return EpisodeRecord(i, "m", 0, i, success, steps)


def _evaluation(per_seed_successes, n=10):
    lr = LayoutResult(layout="complex-training", mazes=1)
    for seed, k in per_seed_successes.items():
        lr.records[seed] = [_rec(i, i < k, 10 + i) for i in range(n)]
    return Evaluation(agent_ref="x", agents=[], layouts=[lr], episodes=n, episode_seed=0)


def test_mean_std_across_seeds():
    ev = _evaluation({0: 9, 1: 5, 2: 7})
    s = layout_summary(ev, ev.layouts[0])
    rates = [0.9, 0.5, 0.7]
    assert s["mean"] == pytest.approx(np.mean(rates)) and s["std"] == pytest.approx(np.std(rates))
    assert s["episodes"] == 30 and s["successes"] == 21 and s["success_rate"] == pytest.approx(0.7)
    assert s["seeds"] == 3 and s["episodes_per_seed"] == 10
    assert [p["success_rate"] for p in s["per_seed"]] == pytest.approx(rates)
    assert s["per_seed"][0]["mean_steps"] == pytest.approx(14.5)
    one = layout_summary(_evaluation({4: 3}), _evaluation({4: 3}).layouts[0])
    assert "mean" not in one and "std" not in one and one["success_rate"] == pytest.approx(0.3)
    m, sd = mean_std([1.0])
    assert (m, sd) == (1.0, 0.0) and all(math.isnan(v) for v in mean_std([]))


def test_csv_one_row_per_layout_and_seed(tmp_path):
    ev = _evaluation({0: 9, 1: 5})
    ev.layouts.append(LayoutResult(layout="random-500", mazes=500, records={0: [_rec(0, True)], 1: [_rec(0, False)]}))
    rows = csv_rows(ev)
    assert [(r["layout"], r["seed"]) for r in rows] == [("complex-training", 0), ("complex-training", 1),
                                                       ("random-500", 0), ("random-500", 1)]
    path = tmp_path / "e.csv"
    write_csv(ev, path)
    import csv

    with open(path, newline="") as f:
        got = list(csv.DictReader(f))
    assert list(got[0]) == list(CSV_COLUMNS) and got[1]["success_rate"] == "0.5" and got[2]["mazes"] == "500"


def test_cycling_note():
    assert cycling_note("complex-training", 1, 500) is None
    assert cycling_note("random-500", 500, 500) is None
    assert "cycles" in cycling_note("few", 3, 10)
    assert "first 10" in cycling_note("random-500", 500, 10)


def test_parse_seeds():
    assert parse_seeds(None) is None and parse_seeds("all") == "all"
    assert parse_seeds("0,2, 5") == [0, 2, 5] and parse_seeds("1-3") == [1, 2, 3]
    for bad in ("x", "1,1", "3-1", "-2"):
        with pytest.raises(HideError):
            parse_seeds(bad)


# ---------------------------------------------------------------------------------------------- agents
def build_zoo(root):
    """A zoo of untrained (but real) ball layers: planners v1 seeds 0, 1, 2; controllers v1 seeds 0, 1."""
    import torch

    from hidecli.control import Controller, ControllerConfig
    from hidecli.control.artifact import controller_interface
    from hidecli.planning import Planner, PlannerConfig
    from hidecli.training.planner_level import planner_artifact
    from hidecli.zoo.artifact import save_artifact
    from hidecli.zoo.testing import make_meta

    env = BALL()
    for seed in (0, 1, 2):
        torch.manual_seed(seed)
        c = Controller(ControllerConfig.for_env(env))
        t, iface = planner_artifact(Planner(PlannerConfig(ndim=2)))
        save_artifact(root / "ball" / "planner" / f"v1-seed{seed}.safetensors", t,
                      make_meta("ball", "planner", 1, seed, interface=iface))
        if seed < 2:
            save_artifact(root / "ball" / "controller" / f"v1-seed{seed}.safetensors", c.tensors(),
                          make_meta("ball", "controller", 1, seed, interface=controller_interface(c.config)))
    return root


@pytest.fixture(scope="module")
def zoo(tmp_path_factory):
    return build_zoo(tmp_path_factory.mktemp("zoo"))


def test_resolve_zoo_default_and_seeds(zoo):
    (a,) = resolve_agent("ball", zoo_dir=zoo)
    assert a.seed == 0 and a.source == "zoo" and a.agent == "ball" and a.env_id == "hide/BallMaze-v0"
    agents = resolve_agent("ball", "all", zoo_dir=zoo)
    assert [x.seed for x in agents] == [0, 1, 2]
    # seed 2 has no controller of its own: the default (seed 0) one
    assert [x.composed.controller.meta.seed for x in agents] == [0, 1, 0]
    assert [x.seed for x in resolve_agent("ball/planner@v1", [2, 1], zoo_dir=zoo)] == [2, 1]
    with pytest.raises(HideError, match="seed 7"):
        resolve_agent("ball", [7], zoo_dir=zoo)
    prov = agents[1].provenance()
    assert prov["planner"]["zoo"] == "ball/planner@v1-seed1" and prov["planner"]["checksum"].startswith("sha256:")


def test_resolve_pair_manifest_path_and_placeholder(zoo, tmp_path):
    from hidecli.zoo.compose import compose, write_manifest

    (p,) = resolve_agent("ball/planner@v1-seed1+ball/controller@v1-seed0", zoo_dir=zoo)
    assert p.source == "pair" and (p.seed, p.composed.controller.meta.seed) == (1, 0)
    manifest = write_manifest(compose("ball/planner@v1-seed2", "ball", zoo_dir=zoo), tmp_path / "agent.json")
    (m,) = resolve_agent(str(manifest), zoo_dir=zoo)
    assert m.source == "composed" and m.seed == 2 and m.provenance()["manifest"] == str(manifest)
    f = zoo / "ball" / "planner" / "v1-seed1.safetensors"
    (fp,) = resolve_agent(str(f), zoo_dir=zoo)
    assert fp.source == "path" and fp.composed.controller.meta.seed == 1
    agents = resolve_agent(str(zoo / "ball" / "planner" / "v1-seed{seed}.safetensors"), [0, 2], zoo_dir=zoo)
    assert [a.seed for a in agents] == [0, 2]
    with pytest.raises(HideError, match="--seeds"):
        resolve_agent(str(zoo / "ball" / "planner" / "v1-seed{seed}.safetensors"), zoo_dir=zoo)


def _fake_run(root, zoo, seed, mode="hide"):
    import shutil

    run = root / f"run-seed{seed}"
    (run / "best").mkdir(parents=True)
    (run / "config.json").write_text(json.dumps({"mode": mode, "config": {"seed": seed}}))
    shutil.copy(zoo / "ball" / "planner" / f"v1-seed{seed}.safetensors", run / "best" / "planner.safetensors")
    shutil.copy(zoo / "ball" / "controller" / f"v1-seed{min(seed, 1)}.safetensors",
                run / "best" / "controller.safetensors")
    return run


def test_resolve_runs(zoo, tmp_path):
    runs = tmp_path / "runs"
    for s in (0, 1, 2):
        _fake_run(runs, zoo, s)
    (one,) = resolve_agent(str(runs / "run-seed1"), zoo_dir=zoo)
    assert one.source == "run" and one.seed == 1 and one.run.endswith("run-seed1")
    assert [a.seed for a in resolve_agent(str(runs), zoo_dir=zoo)] == [0, 1, 2]
    assert [a.seed for a in resolve_agent(str(runs), [2, 0], zoo_dir=zoo)] == [2, 0]
    assert [a.seed for a in resolve_agent(str(runs / "run-seed{seed}"), [1, 2], zoo_dir=zoo)] == [1, 2]
    ctrl = _fake_run(tmp_path / "c", zoo, 0, mode="controller")
    with pytest.raises(HideError, match="controller-only"):
        resolve_agent(str(ctrl), zoo_dir=zoo)
    (pair,) = resolve_agent(f"ball/planner@v1-seed2+{ctrl}", zoo_dir=zoo)
    assert pair.seed == 2 and pair.composed.controller.path == ctrl / "best" / "controller.safetensors"


@pytest.mark.parametrize("ref,match", [("ball/controller", "names a controller"), ("ant", "no agent 'ant'"),
                                       ("nope/thing@v9", "no such file or folder, and not a zoo name"),
                                       ("/no/such/file.safetensors", "no such file"),
                                       ("ball+", "both non-empty")])
def test_resolve_bad_refs(zoo, ref, match):
    with pytest.raises(HideError, match=match):
        resolve_agent(ref, zoo_dir=zoo)


def test_json_schema_of_a_real_evaluation(zoo, tmp_path):
    from hidecli.layouts import write_layouts

    short = tmp_path / "short.jsonl"
    write_layouts(short, [dataclasses.replace(x, max_steps=15) for x in load_layouts("random-500")[:2]])
    agents = resolve_agent("ball", [0, 1], zoo_dir=zoo)
    ev = evaluate(agents, [str(short)], episodes=3, n_envs=3, agent_ref="ball")
    doc = json.loads(json.dumps(to_json_dict(ev)))
    assert set(doc) == {"agent", "results", "versions"}
    assert doc["agent"]["ref"] == "ball" and doc["agent"]["agent"] == "ball"
    assert [s["seed"] for s in doc["agent"]["seeds"]] == [0, 1]
    for s in doc["agent"]["seeds"]:
        for side in ("planner", "controller"):
            layer = s[side]
            assert {"ref", "source", "agent", "kind", "version", "seed", "checksum", "file_sha256", "env_id"} <= set(layer)
            assert layer["kind"] == side and layer["checksum"].startswith("sha256:")
    (res,) = doc["results"]
    types = {"layout": str, "mazes": int, "episodes": int, "successes": int, "success_rate": float,
             "episodes_per_seed": int, "episode_seed": int, "per_seed": list, "mean": float, "std": float, "seeds": int}
    assert set(res) == set(types)
    for k, t in types.items():
        assert isinstance(res[k], t), k
    assert res["episodes"] == 6 and res["episodes_per_seed"] == 3 and res["mazes"] == 2 and res["seeds"] == 2
    for p in res["per_seed"]:
        assert set(p) == {"seed", "episodes", "successes", "success_rate", "mean_steps", "planner", "controller"}
        assert p["episodes"] == 3 and 0.0 <= p["success_rate"] <= 1.0 and p["planner"].startswith("sha256:")
    assert {"hide", "python", "torch", "mujoco", "numpy", "format"} <= set(doc["versions"])
