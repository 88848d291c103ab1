"""The zoo: references, listing, verification, adding; `hide compose` and composed-agent manifests."""

from __future__ import annotations

import json
import shutil

import pytest

from hidecli.cli import main
from hidecli.errors import ArtifactError
from hidecli.zoo.artifact import load_artifact, read_meta
from hidecli.zoo.compose import check_fit, compose, load_composed, write_manifest
from hidecli.zoo.refs import parse_hf, resolve, resolve_all
from hidecli.zoo.testing import make_artifact, make_meta, make_tensors, make_zoo
from hidecli.zoo.zoo import add_to_zoo, list_zoo, next_version, verify_zoo, zoo_path


@pytest.fixture
def zoo(tmp_path):
    return make_zoo(tmp_path / "zoo", [
        ("ant", "planner", 1, 0), ("ant", "planner", 2, 0), ("ant", "planner", 2, 1), ("ant", "planner", 2, 2),
        ("ant", "controller", 1, 0), ("ball", "planner", 1, 0), ("ball", "controller", 1, 0),
        ("arm", "controller", 1, 0), ("reacher", "planner", 1, 0), ("reacher", "controller", 1, 0)])


# -- references -----------------------------------------------------------------------------------

def test_bare_agent_takes_the_kind_asked_and_the_highest_version(zoo):
    r = resolve("ant", kind="planner", zoo_dir=zoo)
    assert r.source == "zoo" and r.zoo_name == "ant/planner@v2-seed0"
    assert r.path == zoo / "ant" / "planner" / "v2-seed0.safetensors"
    assert resolve("ant", kind="controller", zoo_dir=zoo).zoo_name == "ant/controller@v1-seed0"


def test_explicit_versions_seeds_and_every_seed(zoo):
    assert resolve("ant/planner@v1", zoo_dir=zoo).zoo_name == "ant/planner@v1-seed0"
    assert resolve("ant/planner@v2-seed2", zoo_dir=zoo).path.name == "v2-seed2.safetensors"
    assert [r.zoo_name for r in resolve_all("ant/planner@v2", zoo_dir=zoo)] == [
        "ant/planner@v2-seed0", "ant/planner@v2-seed1", "ant/planner@v2-seed2"]
    assert [r.zoo_name for r in resolve_all("ant", kind="planner", zoo_dir=zoo)][-1] == "ant/planner@v2-seed2"


def test_default_marker_overrides_the_highest_version(zoo):
    (zoo / "ant" / "planner" / "default").write_text("v1\n")
    assert resolve("ant", kind="planner", zoo_dir=zoo).zoo_name == "ant/planner@v1-seed0"
    (zoo / "ant" / "planner" / "default").write_text("v2-seed1\n")
    assert resolve("ant/planner", zoo_dir=zoo).zoo_name == "ant/planner@v2-seed1"
    (zoo / "ant" / "planner" / "default").write_text("latest\n")
    with pytest.raises(ArtifactError, match="default: 'latest' is not a version tag"):
        resolve("ant/planner", zoo_dir=zoo)


@pytest.mark.parametrize("ref, kind, message", [
    ("ant", None, "say which layer: ant/planner or ant/controller"),
    ("ant/planner", "controller", "names a planner, but a controller is asked for"),
    ("dog", "planner", r"no agent 'dog' in the zoo .*it has ant, arm, ball, reacher"),
    ("arm", "planner", "the zoo has no arm planner"),
    ("ant/planner@v7", None, r"no ant planner v7 \(it has v1-seed0, v2-seed0"),
    ("ant/planner@v2-seed9", None, "no ant planner v2-seed9"),
    ("Ant Planner!", None, "not a zoo name"),
    ("missing.safetensors", None, "missing.safetensors: no such file"),
])
def test_bad_references_say_why(zoo, ref, kind, message):
    with pytest.raises(ArtifactError, match=message):
        resolve(ref, kind=kind, zoo_dir=zoo)


def test_paths_are_references_too(zoo, tmp_path, monkeypatch):
    p = make_artifact(tmp_path / "elsewhere" / "mine.safetensors", "ball", "planner")
    assert resolve(str(p)).source == "path"
    monkeypatch.chdir(tmp_path / "elsewhere")
    assert resolve("mine.safetensors").path.name == "mine.safetensors"
    shutil.copy(p, tmp_path / "elsewhere" / "my-layer.st")
    assert resolve("my-layer.st").source == "path"  # an existing file that is not a zoo name
    shutil.copy(p, tmp_path / "elsewhere" / "ball")
    with pytest.raises(ArtifactError, match="say which layer"):
        resolve("ball", zoo_dir=zoo)  # a zoo name wins over a file of that name ...
    assert load_artifact("./ball").meta.agent == "ball"  # ... unless written as a path


def test_hub_reference_grammar():
    loc = parse_hf("hf://someone/hide-ant@v1", kind="planner")
    assert (loc.repo_id, loc.revision, loc.filename) == ("someone/hide-ant", "v1", "planner.safetensors")
    loc = parse_hf("hf://someone/hide-ant/seeds/s1/controller.safetensors")
    assert (loc.revision, loc.filename) == (None, "seeds/s1/controller.safetensors")
    loc = parse_hf("hf://o/r@refs/pr/3/seed1", kind="controller")
    assert (loc.revision, loc.filename) == ("refs/pr/3", "seed1/controller.safetensors")
    with pytest.raises(ArtifactError, match="name the file"):
        parse_hf("hf://o/r")
    with pytest.raises(ArtifactError, match="not a hub reference"):
        parse_hf("hf://no-slash")


# -- the zoo folder -------------------------------------------------------------------------------

def test_list_reads_headers_and_marks_defaults(zoo):
    entries = list_zoo(zoo)
    assert len(entries) == 10
    by_ref = {e.ref: e for e in entries}
    assert by_ref["ant/planner@v2-seed0"].is_default and not by_ref["ant/planner@v1-seed0"].is_default
    assert by_ref["ball/controller@v1-seed0"].meta.trained_on == "complex-training"
    assert next_version("ant", "planner", zoo) == 3 and next_version("arm", "planner", zoo) == 1


def test_verify_passes_a_good_zoo_and_flags_every_problem(zoo):
    assert all(r.ok for r in verify_zoo(zoo))
    # tampered tensor bytes
    p = zoo / "ball" / "planner" / "v1-seed0.safetensors"
    data = bytearray(p.read_bytes())
    data[-3] ^= 0x55
    p.write_bytes(bytes(data))
    # a file whose metadata disagrees with its name
    shutil.copy(zoo / "ant" / "planner" / "v1-seed0.safetensors", zoo / "ant" / "planner" / "v5-seed0.safetensors")
    # a stray file and a marker pointing nowhere
    (zoo / "ant" / "controller" / "notes.txt").write_text("hi")
    (zoo / "reacher" / "planner" / "default").write_text("v9")
    bad = {r.path.name: r.message for r in verify_zoo(zoo) if not r.ok}
    assert "checksum mismatch" in bad["v1-seed0.safetensors"]
    assert "version 1 (its folder/name says 5)" in bad["v5-seed0.safetensors"]
    assert "unexpected file" in bad["notes.txt"]
    assert "not here" in bad["default"]


def test_add_to_zoo_names_by_metadata_and_refuses_a_different_file(zoo, tmp_path):
    p = make_artifact(tmp_path / "run" / "best.safetensors", "ball", "planner", version=2, seed=4)
    dest, added = add_to_zoo(p, zoo)
    assert added and dest == zoo_path("ball", "planner", 2, 4, zoo)
    assert add_to_zoo(p, zoo) == (dest, False)
    from hidecli.zoo.artifact import save_artifact

    meta = make_meta("ball", "planner", 2, 4)
    other = save_artifact(tmp_path / "run" / "other.safetensors", make_tensors(meta, generator_seed=99), meta)
    with pytest.raises(ArtifactError, match=r"already holds a different ball planner v2 seed 4.*next free: v3"):
        add_to_zoo(other, zoo)


def test_zoo_cli_list_show_verify(zoo, capsys):
    assert main(["zoo", "list", "--zoo", str(zoo)]) == 0
    out = capsys.readouterr().out
    assert "reacher" in out and "v2-seed0*" in out
    assert main(["zoo", "show", "ball/controller", "--zoo", str(zoo)]) == 0
    out = capsys.readouterr().out
    assert "hide train controller --agent ball" in out and "complex-training" in out
    assert main(["zoo", "show", "ball", "--zoo", str(zoo), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert [d["kind"] for d in doc] == ["planner", "controller"]
    assert main(["zoo", "verify", "--zoo", str(zoo)]) == 0
    assert "10 artifacts checked, 0 problems" in capsys.readouterr().out
    p = zoo / "ant" / "controller" / "v1-seed0.safetensors"
    p.write_bytes(p.read_bytes()[:100])
    assert main(["zoo", "verify", "--zoo", str(zoo)]) == 1
    assert main(["zoo", "show", "dog/planner", "--zoo", str(zoo)]) == 2
    assert "hide: error: dog/planner: no agent 'dog'" in capsys.readouterr().err


@pytest.mark.parametrize("cmd", [["compose"], ["zoo"], ["zoo", "list"], ["zoo", "show"], ["zoo", "verify"],
                                 ["zoo", "add"], ["zoo", "push"], ["zoo", "pull"]])
def test_help_renders(cmd, capsys):
    assert main([*cmd, "--help"]) == 0
    assert "Usage: hide" in capsys.readouterr().out


def test_empty_zoo(tmp_path, capsys):
    assert list_zoo(tmp_path / "none") == [] and verify_zoo(tmp_path / "none") == []
    assert main(["zoo", "list", "--zoo", str(tmp_path)]) == 0
    assert "holds no layers yet" in capsys.readouterr().out


def test_cli_add(zoo, tmp_path, capsys):
    p = make_artifact(tmp_path / "new.safetensors", "arm", "planner", version=1, seed=3)
    assert main(["zoo", "add", str(p), "--zoo", str(zoo)]) == 0
    assert (zoo / "arm" / "planner" / "v1-seed3.safetensors").is_file()


def test_newer_minor_format_warns_on_one_stderr_line(zoo, capsys):
    import safetensors.torch

    p = zoo / "ball" / "planner" / "v1-seed0.safetensors"
    data = p.read_bytes()
    n = int.from_bytes(data[:8], "little")
    md = json.loads(data[8:8 + n])["__metadata__"]
    md["format"] = "hide-artifact/1.1"
    p.write_bytes(safetensors.torch.save(safetensors.torch.load(data), metadata=md))
    assert main(["zoo", "show", "ball/planner", "--zoo", str(zoo)]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("hide: warning: ") and "hide-artifact/1.1 is newer" in err[0]


# -- compose --------------------------------------------------------------------------------------

@pytest.mark.parametrize("planner, controller, env", [
    ("ant", "ball", "hide/BallMaze-v0"),        # the ant's planner drives the ball
    ("ball", "ant", "hide/AntMaze-v0"),         # the ball's planner drives the ant
    ("ball", "arm", "hide/ArmPush-v0"),         # a navigation planner on the arm
    ("ant/planner@v1", "arm", "hide/ArmPush-v0"),
    ("reacher", "reacher", "hide/Reacher3D-v0"),
])
def test_compose_accepts_cross_agent_pairs(zoo, planner, controller, env):
    agent = compose(planner, controller, zoo_dir=zoo)
    assert agent.env_id == env and agent.agent == controller.split("/")[0] and agent.horizon == 40


@pytest.mark.parametrize("planner, controller, message", [
    ("reacher", "ball", r"^reacher planner v1 \(seed 0\) does not fit ball controller v1 \(seed 0\): "
                        r"planner is 3-D \(reacher\), controller expects 2-D subgoals \(ball\)$"),
    ("ant", "reacher", r"planner is 2-D \(ant\), controller expects 3-D subgoals \(reacher\)"),
])
def test_compose_refuses_mismatched_dimensions(zoo, planner, controller, message):
    with pytest.raises(ArtifactError, match=message):
        compose(planner, controller, zoo_dir=zoo)


def test_compose_refuses_a_different_horizon_and_lists_every_difference(zoo, tmp_path):
    c = make_artifact(tmp_path / "c20.safetensors", "ball", "controller", interface={"horizon": 20})
    with pytest.raises(ArtifactError, match=r"horizon H differs: planner 40, controller 20$"):
        compose("ant", str(c), zoo_dir=zoo)
    p = make_artifact(tmp_path / "p3.safetensors", "reacher", "planner")
    diffs = check_fit(load_artifact(p).meta, load_artifact(c).meta)
    assert diffs == ["planner is 3-D (reacher), controller expects 2-D subgoals (ball)",
                     "horizon H differs: planner 40, controller 20"]


def test_compose_refuses_swapped_layers(zoo):
    with pytest.raises(ArtifactError, match="names a controller, but a planner is asked for"):
        compose("ball/controller", "ant", zoo_dir=zoo)
    p = resolve("ball", kind="controller", zoo_dir=zoo).path
    with pytest.raises(ArtifactError, match="is a controller .*a planner was asked for"):
        compose(str(p), "ant", zoo_dir=zoo)


def test_manifest_names_both_layers_by_checksum_and_reverifies(zoo, tmp_path):
    agent = compose("ant", "ball", zoo_dir=zoo)
    out = write_manifest(agent, tmp_path / "m" / "ant-ball.json")
    doc = json.loads(out.read_text())
    assert doc["format"] == "hide-composed/1" and doc["env_id"] == "hide/BallMaze-v0"
    assert doc["planner"]["zoo"] == "ant/planner@v2-seed0"
    assert doc["planner"]["checksum"] == agent.planner.checksum
    assert doc["controller"]["file_sha256"] == agent.controller.file_sha256
    again = load_composed(out, zoo_dir=zoo)
    assert again.planner.checksum == agent.planner.checksum and again.manifest_path == out
    # the layer changes under the manifest: refused
    from hidecli.zoo.artifact import save_artifact

    p = zoo / "ant" / "planner" / "v2-seed0.safetensors"
    save_artifact(p, make_tensors(read_meta(p), generator_seed=99), read_meta(p))  # retrained in place
    with pytest.raises(ArtifactError, match=r"ant-ball.json: planner: .* has checksum .*the manifest names"):
        load_composed(out, zoo_dir=zoo)


def test_manifest_with_paths_is_relative_and_portable(tmp_path):
    d = tmp_path / "bundle"
    make_artifact(d / "p.safetensors", "ball", "planner")
    make_artifact(d / "c.safetensors", "ant", "controller")
    agent = compose(str(d / "p.safetensors"), str(d / "c.safetensors"))
    out = write_manifest(agent, d / "agent.json")
    assert json.loads(out.read_text())["planner"]["path"] == "p.safetensors"
    shutil.move(str(d), str(tmp_path / "moved"))
    assert load_composed(tmp_path / "moved" / "agent.json").agent == "ant"


def test_bad_manifests(tmp_path):
    (tmp_path / "x.json").write_text("{}")
    with pytest.raises(ArtifactError, match="field 'format' is None"):
        load_composed(tmp_path / "x.json")
    (tmp_path / "y.json").write_text("nope")
    with pytest.raises(ArtifactError, match="invalid JSON"):
        load_composed(tmp_path / "y.json")


def test_cli_compose_writes_the_default_manifest(zoo, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["compose", "--planner", "ant", "--controller", "ball", "--zoo", str(zoo)]) == 0
    out = tmp_path / "composed" / "ant-planner-v2-seed0+ball-controller-v1-seed0.json"
    assert out.is_file() and "runs in hide/BallMaze-v0" in capsys.readouterr().out
    assert main(["compose", "--planner", "ball", "--controller", "arm", "--out", "arm.json", "--zoo", str(zoo)]) == 0
    assert load_composed(tmp_path / "arm.json", zoo_dir=zoo).env_id == "hide/ArmPush-v0"


def test_cli_compose_mismatch_exits_2_with_one_line(zoo, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["compose", "--planner", "reacher", "--controller", "ant", "--zoo", str(zoo)]) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert lines == ["hide: error: reacher planner v1 (seed 0) does not fit ant controller v1 (seed 0): "
                     "planner is 3-D (reacher), controller expects 2-D subgoals (ant)"]
    assert not (tmp_path / "composed").exists()
