"""The artifact format: round trip, and every way a file can be refused."""

from __future__ import annotations

import json
import pickle
import warnings

import pytest
import safetensors.torch
import torch

from hidecli.errors import ArtifactError, HideError
from hidecli.zoo.artifact import (FORMAT, REQUIRED_FIELDS, ArtifactFormatWarning, ArtifactMeta, load_artifact,
                                  read_meta, register_expected_shapes, save_artifact, tensor_checksum, verify_file)
from hidecli.zoo import artifact as artifact_mod
from hidecli.zoo.testing import make_artifact, make_meta, make_tensors


def _rewrite(path, drop=(), **changes):
    """Rewrite an artifact's metadata in place (tensors untouched): a file as another writer made it."""
    data = path.read_bytes()
    tensors = safetensors.torch.load(data)
    n = int.from_bytes(data[:8], "little")
    md = json.loads(data[8:8 + n])["__metadata__"]
    md.update(changes)
    for k in drop:
        md.pop(k)
    path.write_bytes(safetensors.torch.save(tensors, metadata=md))


def _data_offset(path) -> int:
    return 8 + int.from_bytes(path.read_bytes()[:8], "little")


@pytest.fixture(autouse=True)
def _no_shape_hooks(monkeypatch):
    """These tests use hand-made tensors; layer owners' shape hooks are tested where they live."""
    monkeypatch.setattr(artifact_mod, "_EXPECTED_SHAPES", {})


def test_round_trip_keeps_every_tensor_and_field(tmp_path):
    meta = make_meta("ant", "controller", version=3, seed=7, config={"nested": {"a": [1, 2.5, None]}, "lr": 1e-3})
    tensors = {"w": torch.randn(5, 3), "b64": torch.randn(4, dtype=torch.float64), "i": torch.arange(6).reshape(2, 3),
               "mask": torch.tensor([True, False]), "half": torch.randn(3).to(torch.bfloat16),
               "scalar": torch.tensor(2.5), "empty": torch.zeros(0, 4),
               "view": torch.randn(4, 4).t()}  # non-contiguous
    path = save_artifact(tmp_path / "a.safetensors", tensors, meta)
    art = load_artifact(path)
    assert set(art.tensors) == set(tensors)
    for k, t in tensors.items():
        assert art.tensors[k].dtype == t.dtype and art.tensors[k].shape == t.shape
        assert torch.equal(art.tensors[k], t)
    m = art.meta
    for name in ("kind", "agent", "version", "interface", "env_id", "trained_on", "training_command", "config",
                 "seed", "steps", "episodes", "wall_clock_s", "evaluation", "description"):
        assert getattr(m, name) == getattr(meta, name), name
    assert m.format == FORMAT
    assert m.checksum == tensor_checksum(tensors)
    assert m.created.endswith("Z")
    assert {"hide", "torch", "mujoco", "numpy", "python"} <= set(m.software)
    assert m.env_version == 0
    assert art.file_sha256 and len(art.file_sha256) == 64
    assert read_meta(path).to_dict() == m.to_dict()
    assert verify_file(path)[0].checksum == m.checksum
    # every required field is really in the file, as text
    n = int.from_bytes(path.read_bytes()[:8], "little")
    md = json.loads(path.read_bytes()[8:8 + n])["__metadata__"]
    assert set(REQUIRED_FIELDS) <= set(md)
    assert md["kind"] == "controller" and json.loads(md["interface"])["obs_size"] == 27


def test_save_accepts_a_plain_dict_and_interface_dataclass(tmp_path):
    from hidecli.zoo.testing import CONTROLLERS

    meta = make_meta("ball", "controller").to_dict()
    for k in ("format", "checksum", "created", "software"):
        meta.pop(k)
    meta["interface"] = CONTROLLERS["ball"]
    path = save_artifact(tmp_path / "sub" / "b.safetensors", {"w": torch.ones(2)}, meta)
    assert load_artifact(path).meta.interface["subgoal_units"] == "world units (maze, 4 per block)"


def test_save_refuses_bad_metadata_and_keeps_the_old_file(tmp_path):
    path = make_artifact(tmp_path / "a.safetensors")
    before = path.read_bytes()
    with pytest.raises(ArtifactError, match="unknown field 'sede'"):
        save_artifact(path, {"w": torch.ones(1)}, dict(make_meta().to_dict(), sede=1))
    with pytest.raises(ArtifactError, match=r"field 'version' must be an integer >= 1"):
        save_artifact(path, {"w": torch.ones(1)}, make_meta(version=0))
    with pytest.raises(ArtifactError, match=r"interface: missing field 'subgoal_dim'"):
        bad = make_meta()
        del bad.interface["subgoal_dim"]
        save_artifact(path, {"w": torch.ones(1)}, bad)
    with pytest.raises(ArtifactError, match="not a torch.Tensor"):
        save_artifact(path, {"w": [1, 2]}, make_meta())
    with pytest.raises(ArtifactError, match="success_rate' must be in"):
        save_artifact(path, {"w": torch.ones(1)}, make_meta(evaluation={"complex-training": {"success_rate": 90}}))
    assert path.read_bytes() == before
    assert not list(tmp_path.glob(".*.tmp"))


def test_tampered_tensor_bytes_are_refused(tmp_path):
    path = make_artifact(tmp_path / "a.safetensors")
    data = bytearray(path.read_bytes())
    data[_data_offset(path) + 5] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(ArtifactError, match=r"a\.safetensors: checksum mismatch"):
        load_artifact(path)
    with pytest.raises(ArtifactError, match="checksum mismatch"):
        verify_file(path)


def test_a_wrong_recorded_checksum_is_refused(tmp_path):
    path = make_artifact(tmp_path / "a.safetensors")
    _rewrite(path, checksum="sha256:" + "0" * 64)
    with pytest.raises(ArtifactError, match="checksum mismatch"):
        load_artifact(path)


@pytest.mark.parametrize("keep", [4, 20, -3])
def test_truncated_files_are_refused(tmp_path, keep):
    path = make_artifact(tmp_path / "a.safetensors")
    data = path.read_bytes()
    path.write_bytes(data[:keep] if keep > 0 else data[:keep])
    with pytest.raises(ArtifactError, match=r"a\.safetensors: truncated"):
        load_artifact(path)


def test_empty_file_is_refused(tmp_path):
    (tmp_path / "e.safetensors").write_bytes(b"")
    with pytest.raises(ArtifactError, match="empty file"):
        load_artifact(tmp_path / "e.safetensors")


def test_torch_save_and_pickles_are_refused_without_unpickling(tmp_path, monkeypatch):
    def boom(*a, **k):
        raise AssertionError("hide must never unpickle")

    z = tmp_path / "z.safetensors"
    torch.save({"w": torch.ones(2)}, z)
    p = tmp_path / "p.safetensors"
    p.write_bytes(pickle.dumps({"w": [1.0, 2.0]}))
    monkeypatch.setattr(torch, "load", boom)
    monkeypatch.setattr(pickle, "loads", boom)
    monkeypatch.setattr(pickle, "load", boom)
    with pytest.raises(ArtifactError, match=r"z\.safetensors: not a safetensors file \(a zip archive"):
        load_artifact(z)
    with pytest.raises(ArtifactError, match=r"p\.safetensors: not a safetensors file \(a Python pickle"):
        load_artifact(p)
    j = tmp_path / "j.safetensors"
    j.write_bytes(b"{\"not\": \"safetensors\"}" * 3)
    with pytest.raises(ArtifactError, match="not a safetensors file"):
        load_artifact(j)
    # and a good artifact still loads with unpickling disabled
    assert load_artifact(make_artifact(tmp_path / "ok.safetensors")).meta.agent == "ant"


def test_plain_safetensors_without_hide_metadata(tmp_path):
    path = tmp_path / "plain.safetensors"
    safetensors.torch.save_file({"w": torch.ones(2)}, str(path))
    with pytest.raises(ArtifactError, match="not a hide artifact"):
        load_artifact(path)


def test_unknown_major_version_is_refused(tmp_path):
    path = make_artifact(tmp_path / "a.safetensors")
    _rewrite(path, format="hide-artifact/2.0")
    with pytest.raises(ArtifactError, match=r"format hide-artifact/2\.0 is newer than this hide.*upgrade hide"):
        load_artifact(path)
    _rewrite(path, format="hide-artifact/0.9")
    with pytest.raises(ArtifactError, match=r"format hide-artifact/0\.9 is unknown to this hide"):
        load_artifact(path)
    _rewrite(path, format="something-else")
    with pytest.raises(ArtifactError, match="unknown format 'something-else'"):
        load_artifact(path)


def test_newer_minor_version_loads_with_a_warning(tmp_path):
    path = make_artifact(tmp_path / "a.safetensors")
    _rewrite(path, format="hide-artifact/1.4", future_field='{"x": 1}')
    with pytest.warns(ArtifactFormatWarning, match=r"a\.safetensors: format hide-artifact/1\.4 is newer"):
        art = load_artifact(path)
    assert art.meta.extra == {"future_field": '{"x": 1}'}
    assert art.meta.format == "hide-artifact/1.4"


def test_current_format_loads_without_warnings(tmp_path):
    path = make_artifact(tmp_path / "a.safetensors")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        load_artifact(path)


@pytest.mark.parametrize("field", ["seed", "interface", "checksum", "env_id", "kind"])
def test_missing_fields_are_refused(tmp_path, field):
    path = make_artifact(tmp_path / "a.safetensors")
    _rewrite(path, drop=[field])
    with pytest.raises(ArtifactError, match=rf"a\.safetensors: missing field '{field}'"):
        load_artifact(path)


def test_invalid_field_values_are_refused(tmp_path):
    path = make_artifact(tmp_path / "a.safetensors")
    _rewrite(path, steps="many")
    with pytest.raises(ArtifactError, match="field 'steps' is not valid JSON"):
        load_artifact(path)
    _rewrite(path, steps="-1")
    with pytest.raises(ArtifactError, match="field 'steps' must be an integer >= 0"):
        load_artifact(path)
    _rewrite(path, steps="5", kind="critic")
    with pytest.raises(ArtifactError, match="field 'kind' must be planner or controller"):
        load_artifact(path)


def test_kind_asked_for_is_checked(tmp_path):
    path = make_artifact(tmp_path / "a.safetensors", "ball", "planner")
    with pytest.raises(ArtifactError, match=r"is a planner \(ball\), a controller was asked for"):
        load_artifact(path, kind="controller")
    assert load_artifact(str(path), kind="planner").meta.kind == "planner"


def test_tensor_shapes_checked_against_what_the_layer_owner_expects(tmp_path, monkeypatch):
    meta = make_meta("ant", "controller")
    path = save_artifact(tmp_path / "a.safetensors", make_tensors(meta), meta)
    art = load_artifact(path)
    n_in = 27 + 2
    art.check_shapes({k: tuple(v.shape) for k, v in art.tensors.items()})
    art.check_shapes({"actor.l1.weight": (64, None)}, strict=False)
    with pytest.raises(ArtifactError,
                       match=r"tensor 'actor.l1.weight' has shape \(64, 29\), the controller needs \(64, 31\)"):
        art.check_shapes({"actor.l1.weight": (64, n_in + 2)}, strict=False)
    with pytest.raises(ArtifactError, match="tensor 'actor.gone' is missing"):
        art.check_shapes({"actor.gone": (1,)}, strict=False)
    with pytest.raises(ArtifactError, match="unexpected tensor"):
        art.check_shapes({"actor.l1.weight": (64, n_in)})
    # a callable given at load time
    with pytest.raises(ArtifactError, match=r"a\.safetensors: tensor 'actor.out.weight' has shape \(8, 64\)"):
        load_artifact(path, expected_shapes=lambda m: {"actor.out.weight": (m.interface["action_size"] + 1, 64)},
                      kind="controller")
    # and the hook a layer's owner registers
    register_expected_shapes("controller", lambda m: {"actor.l1.weight": (64, m.interface["obs_size"] + 99)})
    with pytest.raises(ArtifactError, match="has shape"):
        load_artifact(path)
    with pytest.raises(ValueError):
        register_expected_shapes("critic", lambda m: {})


def test_artifact_errors_are_hide_errors():
    assert issubclass(ArtifactError, HideError)


def test_metadata_dataclass_documents_every_field():
    import dataclasses

    names = {f.name for f in dataclasses.fields(ArtifactMeta)}
    assert set(REQUIRED_FIELDS) <= names
