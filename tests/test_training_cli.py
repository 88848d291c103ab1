"""`hide train`: help from the config dataclasses, a tiny run, resume (both spellings), export, errors."""

import json

import pytest
import torch

from hidecli.cli import main




TINY = ["--steps", "120", "--horizon", "10", "--subgoals-per-episode", "3", "--batch-size", "32",
        "--updates-per-episode", "2", "--learning-starts", "16", "--buffer-episodes", "3", "--eval-every", "2",
        "--eval-episodes", "2", "--quiet"]


def test_help_lists_every_config_field(capsys, monkeypatch):
    from dataclasses import fields

    monkeypatch.setenv("COLUMNS", "250")  # rich shortens long option names on narrow terminals

    from hidecli.training.config import CONFIGS, field_docs

    for mode, cls in CONFIGS.items():
        assert main(["train", mode, "--help"]) == 0
        text = capsys.readouterr().out
        for f in fields(cls):
            assert "--" + f.name.replace("_", "-") in text, (mode, f.name)
        docs = field_docs(cls)
        assert all(docs.get(f.name) for f in fields(cls)), "every field has a one-line docstring"
    assert main(["train", "--help"]) == 0
    assert "resume" in capsys.readouterr().out


def test_cli_trains_resumes_and_exports(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["train", "controller", *TINY, "--out", str(out)]) == 0
    assert "finished" in capsys.readouterr().out
    assert main(["train", "controller", *TINY, "--out", str(out)]) == 2  # refuses to overwrite a run
    assert "already holds a run" in capsys.readouterr().err
    assert main(["train", "resume", str(out), "--steps", "200", "--quiet"]) == 0
    assert json.loads((out / "config.json").read_text())["config"]["steps"] == 200
    assert main(["train", "--resume", str(out)]) == 0  # budget used up: nothing to do
    assert "nothing to do" in (out / "log.txt").read_text()
    zoo = tmp_path / "zoo"
    assert main(["train", "export", str(out), "--zoo-dir", str(zoo)]) == 0
    files = list(zoo.rglob("*.safetensors"))
    assert [f.relative_to(zoo).as_posix() for f in files] == ["ball/controller/v1-seed1.safetensors"]
    from hidecli.zoo.artifact import load_artifact

    meta = load_artifact(files[0]).meta
    assert meta.version == 1 and meta.training_command.startswith("hide train controller")
    assert main(["train", "export", str(out), "--zoo-dir", str(zoo)]) == 0  # next version
    assert (zoo / "ball" / "controller" / "v2-seed1.safetensors").is_file()


def test_cli_user_errors_exit_2(tmp_path, capsys):
    assert main(["train", "controller", "--agent", "robot", "--out", str(tmp_path / "x"), "--quiet"]) == 2
    assert "not an agent" in capsys.readouterr().err
    assert main(["train", "planner", "--out", str(tmp_path / "y"), "--quiet"]) == 2
    assert "--controller is required" in capsys.readouterr().err
    assert main(["train", "planner", "--controller", str(tmp_path / "none.safetensors"), "--out",
                 str(tmp_path / "z"), "--quiet"]) == 2
    assert "no such file" in capsys.readouterr().err and not (tmp_path / "z").exists()  # nothing half-made
    assert main(["train", "hide", "--layout", "no-such-layout", "--out", str(tmp_path / "w"), "--quiet"]) == 2
    assert not (tmp_path / "w").exists()
    assert main(["train", "resume", str(tmp_path / "nothing")]) == 2
    assert "not a training run" in capsys.readouterr().err


def test_the_stored_command_reproduces_the_run(tmp_path):
    """config.json's command, run again, gives the same networks (a run is reproducible from its folder)."""
    import shlex

    import safetensors.torch

    a = tmp_path / "a"
    assert main(["train", "controller", *TINY, "--save-replay", "--out", str(a)]) == 0
    cmd = shlex.split(json.loads((a / "config.json").read_text())["command"])
    assert cmd[:3] == ["hide", "train", "controller"] and "--save-replay" in cmd
    b = tmp_path / "b"
    cmd[cmd.index("--out") + 1] = str(b)
    assert main(cmd[1:] + ["--quiet"]) == 0

    def final(run):
        name = json.loads((run / "checkpoints" / "latest.json").read_text())["name"]
        return safetensors.torch.load_file(str(run / "checkpoints" / name / "state.safetensors"))

    ta, tb = final(a), final(b)
    assert set(ta) == set(tb) and all(torch.equal(ta[k], tb[k]) for k in ta)


def test_planner_window_crop_reaches_the_planner_and_is_checked(tmp_path, capsys):
    from hidecli.errors import HideError
    from hidecli.training.config import HiDeTrainConfig
    from hidecli.training.planner_level import make_planner_level

    class Env:
        map_shape = (6, 6)

    assert make_planner_level(HiDeTrainConfig(planner_window_crop=3), Env()).planner.config.window_crop == 3
    assert make_planner_level(HiDeTrainConfig(), Env()).planner.config.window_crop == 3
    # a run saved before the option existed trained (and resumes with) a 5-cell crop
    old = {k: v for k, v in HiDeTrainConfig().to_dict().items() if k != "planner_window_crop"}
    assert HiDeTrainConfig.from_dict(old).planner_window_crop == 5
    assert HiDeTrainConfig.from_dict(HiDeTrainConfig().to_dict()).planner_window_crop == 3
    with pytest.raises(HideError, match="--planner-window-crop"):
        HiDeTrainConfig(planner_window_crop=-1).validate()
    assert main(["train", "hide", "--planner-window-crop", "-2", "--out", str(tmp_path / "v"), "--quiet"]) == 2
    assert "--planner-window-crop -2" in capsys.readouterr().err and not (tmp_path / "v").exists()
