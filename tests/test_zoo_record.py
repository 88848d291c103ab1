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
