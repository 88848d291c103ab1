"""Every training mode on the real environments: a few hundred steps, checkpoint, resume, load.

Also: resume equivalence (interrupted + resumed == uninterrupted, bit for bit on CPU with the replay
saved), a signal stops a run cleanly with a checkpoint, and the test-time agent reproduces the
training loop's greedy test episodes.
"""

import json
import os
import signal

import numpy as np
import pytest
import torch

from hidecli.training import ControllerTrainConfig, HiDeTrainConfig, PlannerTrainConfig, resume, train_run
from hidecli.training.runs import Run, load_controller



TINY = dict(batch_size=64, updates_per_episode=3, learning_starts=32, buffer_episodes=4, eval_every=2,
            eval_episodes=2, horizon=10, checkpoint_minutes=60.0)


def _ctrl_cfg(**kw):
    return ControllerTrainConfig(**{**TINY, "steps": 300, "subgoals_per_episode": 4, "eval_episodes": 3, **kw})


def _hide_cfg(**kw):
    return HiDeTrainConfig(**{**TINY, "layout": "simple-training", "steps": 250, **kw})


@pytest.fixture(scope="module")
def controller_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "ctrl"
    res = train_run(_ctrl_cfg(), out)
    return out, res


def test_controller_mode_writes_a_complete_run(controller_run):
    out, res = controller_run
    assert res.finished and res.counters.steps >= 300 and res.counters.controller_updates > 0
    for f in ("config.json", "progress.csv", "log.txt", "checkpoints/latest.json", "best/controller.safetensors",
              "final/controller.safetensors"):
        assert (out / f).is_file(), f
    doc = json.loads((out / "config.json").read_text())
    assert doc["mode"] == "controller" and doc["config"]["steps"] == 300
    assert doc["command"].startswith("hide train controller --agent ball --layout empty-maze")
    rows = Run.open(out).read_progress()
    assert len(rows) == res.counters.episodes and any(r["eval_success"] for r in rows)
    ctrl = load_controller(out)  # loadable as a layer (zoo artifact)
    assert ctrl.config.obs_dim == 7 and ctrl.config.horizon == 10
    from hidecli.zoo.artifact import load_artifact

    meta = load_artifact(out / "best" / "controller.safetensors").meta
    assert meta.seed == 1 and meta.steps > 0 and meta.episodes > 0 and "empty-maze" in meta.evaluation


def test_resume_continues_a_finished_run_with_a_larger_budget(controller_run, tmp_path):
    import shutil

    out = tmp_path / "copy"
    shutil.copytree(controller_run[0], out)
    res = resume(out, steps=450)
    assert res.finished and res.counters.steps >= 450
    assert "not saved: refilled" in (out / "log.txt").read_text()
    assert json.loads((out / "config.json").read_text())["config"]["steps"] == 450


def _final_tensors(out):
    import safetensors.torch

    name = json.loads((out / "checkpoints" / "latest.json").read_text())["name"]
    return safetensors.torch.load_file(str(out / "checkpoints" / name / "state.safetensors")), \
        json.loads((out / "checkpoints" / name / "state.json").read_text())


def _assert_same_run(a, b):
    ta, ma = _final_tensors(a)
    tb, mb = _final_tensors(b)
    ca, cb = dict(ma["counters"]), dict(mb["counters"])
    ca.pop("wall_s"), cb.pop("wall_s")
    assert ca == cb
    assert ma["rng"] == mb["rng"] and ma["env_rng"] == mb["env_rng"]
    assert set(ta) == set(tb)
    for k in ta:
        assert torch.equal(ta[k], tb[k]), k
    rows_a = [{k: v for k, v in r.items() if k != "wall_s"} for r in Run.open(a).read_progress()]
    rows_b = [{k: v for k, v in r.items() if k != "wall_s"} for r in Run.open(b).read_progress()]
    assert rows_a == rows_b


@pytest.mark.parametrize("mode", ["controller", "hide"])
def test_interrupted_and_resumed_equals_uninterrupted(tmp_path, mode):
    make = _ctrl_cfg if mode == "controller" else _hide_cfg
    cfg = make(save_replay=True, steps=10**9, max_episodes=5)
    a = train_run(cfg, tmp_path / "a")
    b1 = train_run(make(save_replay=True, steps=10**9, max_episodes=5), tmp_path / "b", stop_after=2)
    assert not b1.finished and b1.counters.episodes == 2
    assert (tmp_path / "b" / "checkpoints" / "ep0000002" / "replay.safetensors").is_file()
    b = resume(tmp_path / "b")
    assert a.finished and b.finished and b.counters.episodes == a.counters.episodes == 5
    assert "replay buffers restored" in (tmp_path / "b" / "log.txt").read_text()
    _assert_same_run(tmp_path / "a", tmp_path / "b")


def test_hide_mode_smoke_checkpoints_resumes_and_loads(tmp_path):
    from hidecli.agent import HierarchicalAgent
    from hidecli.envs import make_env

    out = tmp_path / "hide"
    r1 = train_run(_hide_cfg(), out, stop_after=1)
    assert not r1.finished and r1.counters.episodes == 1
    r2 = resume(out)
    assert r2.finished and r2.counters.planner_updates > 0 and r2.counters.controller_updates > 0
    assert (out / "best" / "planner.safetensors").is_file() and (out / "best" / "controller.safetensors").is_file()
    agent = HierarchicalAgent.from_run(out)
    env = make_env("ball", "simple-training")
    ep = agent.run_episode(env, seed=0)
    assert ep["steps"] > 0 and ep["subgoals"] >= 1


def test_planner_mode_over_a_frozen_controller(controller_run, tmp_path):
    ctrl_dir, _ = controller_run
    frozen = load_controller(ctrl_dir)
    out = tmp_path / "planner"
    cfg = PlannerTrainConfig(**{**TINY, "layout": "simple-training", "steps": 200, "controller": str(ctrl_dir)})
    res = train_run(cfg, out, stop_after=1)
    res = resume(out)
    assert res.finished and res.counters.planner_updates > 0 and res.counters.controller_updates == 0
    assert (out / "best" / "planner.safetensors").is_file()
    assert not (out / "best" / "controller.safetensors").exists()  # frozen: nothing new to export
    after = load_controller(ctrl_dir)
    for k, v in frozen.tensors().items():
        assert torch.equal(v, after.tensors()[k])
    from hidecli.agent import HierarchicalAgent

    agent = HierarchicalAgent.from_run(out)  # the planner, over the controller it was trained with
    assert agent.controller.config.obs_dim == 7


def test_planner_mode_refuses_a_controller_of_another_horizon(controller_run, tmp_path):
    from hidecli.errors import HideError

    cfg = PlannerTrainConfig(**{**TINY, "horizon": 20, "layout": "simple-training", "steps": 100,
                                "controller": str(controller_run[0])})
    with pytest.raises(HideError, match="H=10"):
        train_run(cfg, tmp_path / "p")
    assert not (tmp_path / "p").exists()  # refused before any folder is made


def test_planner_mode_refuses_another_agents_controller_before_making_the_run(controller_run, tmp_path):
    from hidecli.cli import main

    out = tmp_path / "p"
    code = main(["train", "planner", "--agent", "ant", "--controller", str(controller_run[0]),
                 "--layout", "simple-training", "--steps", "100", "--out", str(out)])
    assert code == 2 and not out.exists()


def test_sigint_stops_after_the_episode_with_a_checkpoint(tmp_path):
    out = tmp_path / "sig"

    def on_progress(p):
        if p["episode"] == 2:
            os.kill(os.getpid(), signal.SIGINT)

    res = train_run(_ctrl_cfg(steps=10**6), out, on_progress=on_progress)
    assert not res.finished and res.stop_reason == "SIGINT" and res.counters.episodes == 2
    assert json.loads((out / "checkpoints" / "latest.json").read_text())["name"] == "ep0000002"
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # handlers restored


def test_agent_reproduces_the_training_loops_test_episodes(tmp_path):
    """HierarchicalAgent (hide eval/render) and the training loop's greedy episodes are the same policy."""
    from hidecli.agent import HierarchicalAgent
    from hidecli.envs import make_env
    from hidecli.seeding import seed_everything
    from hidecli.training.hierarchy import build_levels, run_episode

    cfg = _hide_cfg()
    lv = build_levels(cfg, seed_everything(3))
    agent = HierarchicalAgent(lv.proposer.planner, lv.controller, horizon=cfg.horizon)
    env = make_env("ball", "simple-training")
    env.reset(seed=11)
    lv.eval_env.reset(seed=11)
    for _ in range(2):
        ours = run_episode(lv, lv.eval_env, train=False)
        theirs = agent.run_episode(env)
        assert ours.steps == theirs["steps"] and ours.attempts == theirs["subgoals"]
        assert bool(ours.success) == theirs["success"]


def test_tensorboard_events_follow_progress_through_a_resume(tmp_path):
    """With tensorboard installed, tb/ holds every progress column as a scalar; a resume from an
    earlier checkpoint hides the interrupted run's later events, as it drops their progress rows."""
    pytest.importorskip("tensorboard")
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    out = tmp_path / "run"
    cfg = _hide_cfg(steps=10**9, max_episodes=5)
    r1 = train_run(cfg, out, stop_after=3)
    assert not r1.finished and r1.counters.episodes == 3
    # as if the run had been killed after episode 3's events but before its checkpoint
    assert (out / "checkpoints" / "ep0000002").is_dir()
    (out / "checkpoints" / "latest.json").write_text(json.dumps({"name": "ep0000002"}))
    res = resume(out)
    assert res.finished and res.counters.episodes == 5
    rows = Run.open(out).read_progress()
    assert [int(r["episode"]) for r in rows] == [1, 2, 3, 4, 5]
    acc = EventAccumulator(str(out / "tb"))
    acc.Reload()
    assert {"train_success", "episode_steps", "eval_success"} <= set(acc.Tags()["scalars"])
    events = acc.Scalars("episode_steps")
    assert [e.step for e in events] == [int(r["steps"]) for r in rows]  # no duplicate after the resume
    assert [e.value for e in events] == [float(r["episode_steps"]) for r in rows]
    evals = acc.Scalars("eval_success")
    assert [e.step for e in evals] == [int(r["steps"]) for r in rows if r.get("eval_success")]
