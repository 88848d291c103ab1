"""`hide zoo record-eval` writes hide eval's results into the evaluated layers' cards, tensors untouched."""

import json
import shutil

from hidecli.cli import main
from hidecli.paths import ZOO_DIR
from hidecli.zoo.artifact import load_artifact


def test_record_eval_writes_per_seed_results_into_both_cards(tmp_path, capsys):
    zoo = tmp_path / "zoo"
    shutil.copytree(ZOO_DIR / "ball", zoo / "ball")
    before = {p: load_artifact(p) for p in zoo.rglob("v1-seed1.safetensors")}
    assert len(before) == 2
    out = tmp_path / "eval.json"
    assert main(["eval", "ball@v1-seed1", "--zoo", str(zoo), "--layouts", "complex-training",
                 "--episodes", "2", "--json", str(out), "-q"]) == 0
    res = json.loads(out.read_text())["results"][0]
    assert main(["zoo", "record-eval", str(out), "--zoo", str(zoo)]) == 0
    for path, old in before.items():
        new = load_artifact(path)
        assert new.checksum == old.checksum
        assert set(new.tensors) == set(old.tensors)
        card = new.meta.evaluation["complex-training"]
        assert card["episodes"] == 2
        assert card["successes"] == res["per_seed"][0]["successes"]
        assert card["composed_with"].startswith("ball/")


def test_record_eval_refuses_a_file_that_is_not_an_evaluation(tmp_path, capsys):
    bad = tmp_path / "x.json"
    bad.write_text('{"hello": 1}')
    assert main(["zoo", "record-eval", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "x.json" in err[0]


def test_cross_agent_results_go_under_their_own_key_in_both_cards(tmp_path):
    """The ball's planner on an ant's controller: both cards get `layout@ball+ant`, and keep their
    results with their own agent's partner for the layout."""
    from hidecli.training import ControllerTrainConfig, train_run

    zoo = tmp_path / "zoo"
    shutil.copytree(ZOO_DIR / "ball", zoo / "ball")
    run = tmp_path / "ctrl-ant"
    train_run(ControllerTrainConfig(agent="ant", layout="empty-maze", steps=120, subgoals_per_episode=2,
                                    batch_size=32, learning_starts=16, updates_per_episode=1,
                                    eval_every=0), run)
    assert main(["train", "export", str(run), "--which", "final", "--zoo-dir", str(zoo)]) == 0
    planner_path = zoo / "ball" / "planner" / "v1-seed1.safetensors"
    controller_path = zoo / "ant" / "controller" / "v1-seed1.safetensors"
    own = load_artifact(planner_path).meta.evaluation["complex-training"]
    out = tmp_path / "eval.json"
    assert main(["eval", "ball/planner@v1-seed{seed}+ant/controller@v1-seed1", "--seeds", "1", "--zoo", str(zoo),
                 "--layouts", "complex-training", "--episodes", "1", "--json", str(out), "-q"]) == 0
    assert main(["zoo", "record-eval", str(out), "--zoo", str(zoo)]) == 0
    planner = load_artifact(planner_path).meta.evaluation
    assert planner["complex-training"] == own                      # the ball's own result is kept
    assert planner["complex-training@ball+ant"]["episodes"] == 1
    assert planner["complex-training@ball+ant"]["composed_with"] == "ant/controller@v1-seed1"
    controller = load_artifact(controller_path).meta.evaluation
    assert "complex-training" not in controller
    assert controller["complex-training@ball+ant"]["composed_with"] == "ball/planner@v1-seed1"


def test_a_layer_in_several_compositions_gets_their_sum(tmp_path):
    """One controller under each seed's planner: its card sums the compositions and lists the partners."""
    zoo = tmp_path / "zoo"
    shutil.copytree(ZOO_DIR / "ball", zoo / "ball")
    out = tmp_path / "eval.json"
    assert main(["eval", "ball/planner@v1-seed{seed}+ball/controller@v1-seed1", "--seeds", "1,2", "--zoo", str(zoo),
                 "--layouts", "complex-training", "--episodes", "2", "--json", str(out), "-q"]) == 0
    per_seed = json.loads(out.read_text())["results"][0]["per_seed"]
    assert main(["zoo", "record-eval", str(out), "--zoo", str(zoo)]) == 0
    card = load_artifact(zoo / "ball" / "controller" / "v1-seed1.safetensors").meta.evaluation["complex-training"]
    assert card["episodes"] == 4
    assert card["successes"] == sum(ps["successes"] for ps in per_seed)
    assert card["composed_with"] == ["ball/planner@v1-seed1", "ball/planner@v1-seed2"]
    one = load_artifact(zoo / "ball" / "planner" / "v1-seed2.safetensors").meta.evaluation["complex-training"]
    assert one["episodes"] == 2 and one["composed_with"] == "ball/controller@v1-seed1"
