"""`hide eval`: the command line over hidecli.evaluation (untrained but real ball layers, short layouts)."""

from __future__ import annotations

import csv
import dataclasses
import json

import pytest

from hidecli.cli import main
from hidecli.layouts import load_layouts, write_layouts
from test_evaluation import build_zoo


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    root = tmp_path_factory.mktemp("evalcli")
    zoo = build_zoo(root / "zoo")
    short = root / "short-random.jsonl"
    write_layouts(short, [dataclasses.replace(x, max_steps=12) for x in load_layouts("random-500")[:3]])
    one = root / "short-complex.json"
    write_layouts(one, [dataclasses.replace(load_layouts("complex-flipped")[0], max_steps=10)])
    return zoo, short, one


def _one_error_line(err: str) -> str:
    lines = [x for x in err.splitlines() if x.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("hide: error: ")
    return lines[0]


@pytest.mark.parametrize("ref", ["nope/thing@v9", "ant", "ball/controller", "/no/such.safetensors", "+x"])
def test_bad_agent_exits_2_with_one_line(setup, capsys, ref):
    zoo, short, _ = setup
    rc = main(["eval", ref, "--zoo", str(zoo), "--layouts", str(short), "--episodes", "2"])
    assert rc == 2
    _one_error_line(capsys.readouterr().err)


def test_bad_layout_and_outputs_exit_2_before_running(setup, capsys, tmp_path):
    zoo, short, _ = setup
    assert main(["eval", "ball", "--zoo", str(zoo), "--layouts", "no-such-layout", "--episodes", "2"]) == 2
    assert "no-such-layout" in _one_error_line(capsys.readouterr().err)
    bad = tmp_path / "missing" / "e.json"
    assert main(["eval", "ball", "--zoo", str(zoo), "--layouts", str(short), "--json", str(bad)]) == 2
    assert "does not exist" in _one_error_line(capsys.readouterr().err)
    assert main(["eval", "ball", "--zoo", str(zoo), "--layouts", str(short), "--episodes", "0"]) == 2
    _one_error_line(capsys.readouterr().err)


def test_eval_writes_table_json_and_csv(setup, capsys, tmp_path):
    zoo, short, one = setup
    j, c = tmp_path / "e.json", tmp_path / "e.csv"
    rc = main(["eval", "ball", "--zoo", str(zoo), "--layouts", f"{one},{short}", "--episodes", "4",
               "--seeds", "0,1", "--envs", "4", "--json", str(j), "--csv", str(c)])
    out = capsys.readouterr()
    assert rc == 0, out.err
    assert "short-complex" in out.out and "per seed" in out.out and "seeds 0, 1" in out.out
    assert "cycles" in out.err  # 3 mazes for 4 episodes
    doc = json.loads(j.read_text())
    assert set(doc) == {"agent", "results", "versions"}
    assert [r["layout"] for r in doc["results"]] == [str(one), str(short)]
    assert all(r["episodes"] == 8 and len(r["per_seed"]) == 2 and "std" in r for r in doc["results"])
    with open(c, newline="") as f:
        rows = list(csv.DictReader(f))
    assert [(r["layout"], r["seed"]) for r in rows] == [(str(one), "0"), (str(one), "1"), (str(short), "0"),
                                                       (str(short), "1")]
    assert all(r["episodes"] == "4" for r in rows)


def test_parallel_options_do_not_change_results(setup, capsys, tmp_path):
    zoo, short, _ = setup
    docs = []
    for opts in (["--envs", "1", "--threads", "1", "--processes", "1"], ["--envs", "4", "--processes", "2"]):
        j = tmp_path / f"e{len(docs)}.json"
        assert main(["eval", "ball", "--zoo", str(zoo), "--layouts", str(short), "--episodes", "5", "-q",
                     "--json", str(j), *opts]) == 0
        docs.append(json.loads(j.read_text())["results"])
    assert docs[0] == docs[1]


def test_video_one_episode_per_layout(setup, capsys, tmp_path):
    from hidecli.envs import make_env
    from hidecli.errors import EnvError

    env = make_env("ball")
    try:
        env.render_frame(32, 32)
    except EnvError as e:
        pytest.skip(str(e))
    finally:
        env.close()
    zoo, short, one = setup
    vids = tmp_path / "vids"
    rc = main(["eval", "ball", "--zoo", str(zoo), "--layouts", f"{one},{short}", "--episodes", "1", "-q",
               "--video", str(vids)])
    assert rc == 0, capsys.readouterr().err
    files = sorted(p.name for p in vids.iterdir())
    assert files == ["ball-planner-v1-seed0+ball-controller-v1-seed0-short-complex.json.mp4",
                     "ball-planner-v1-seed0+ball-controller-v1-seed0-short-random.jsonl.mp4"]
    assert all((vids / f).read_bytes()[4:8] == b"ftyp" for f in files)


def test_demo_composes_evaluates_and_writes(setup, capsys, tmp_path):
    zoo, _, _ = setup
    out = tmp_path / "demo"
    rc = main(["demo", "--zoo", str(zoo), "--out", str(out), "--episodes", "1", "--random", "2", "--no-video", "-q"])
    assert rc == 0, capsys.readouterr().err
    doc = json.loads((out / "eval.json").read_text())
    assert [r["layout"] for r in doc["results"]] == ["complex-training", "complex-backward", "complex-flipped",
                                                     "random-500"]
    assert [r["episodes"] for r in doc["results"]] == [1, 1, 1, 2]
    assert json.loads((out / "agent.json").read_text())["format"] == "hide-composed/1"
    assert doc["agent"]["seeds"][0]["source"] == "composed"


@pytest.mark.parametrize("cmd", ["eval", "demo"])
def test_help_renders(capsys, cmd):
    assert main([cmd, "--help"]) == 0
    assert "Usage" in capsys.readouterr().out
