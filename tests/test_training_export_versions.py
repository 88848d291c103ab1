"""Seeds of one configuration share a zoo version; another configuration gets the next version."""

from hidecli.cli import main
from test_training_cli import TINY


def _flag(args, name, value):
    args = list(args)
    if name in args:
        args[args.index(name) + 1] = value
    else:
        args += [name, value]
    return args


def test_seeds_of_one_configuration_share_a_version(tmp_path):
    zoo = tmp_path / "zoo"
    for seed, extra in (("1", []), ("2", []), ("3", ["--control-noise", "0.2"])):
        out = tmp_path / f"run{seed}"
        args = _flag(TINY, "--seed", seed) + extra
        assert main(["train", "controller", *args, "--out", str(out), "--quiet"]) == 0
        assert main(["train", "export", str(out), "--zoo-dir", str(zoo)]) == 0
    names = sorted(p.name for p in (zoo / "ball" / "controller").glob("*.safetensors"))
    assert names == ["v1-seed1.safetensors", "v1-seed2.safetensors", "v2-seed3.safetensors"]


def test_a_layer_stored_before_a_config_field_existed_shares_the_version(tmp_path):
    """An artifact whose stored configuration lacks a field (made before the field existed, so with its
    default) counts as the same configuration as a new run with that default."""
    import dataclasses

    from hidecli.zoo.artifact import load_artifact, save_artifact

    zoo = tmp_path / "zoo"
    for seed in ("1", "2"):
        out = tmp_path / f"run{seed}"
        assert main(["train", "controller", *_flag(TINY, "--seed", seed), "--out", str(out), "--quiet"]) == 0
        if seed == "1":
            assert main(["train", "export", str(out), "--zoo-dir", str(zoo)]) == 0
            f = zoo / "ball" / "controller" / "v1-seed1.safetensors"
            art = load_artifact(f)
            old = {k: v for k, v in art.meta.config.items() if k != "her_goals"}  # left at its default
            save_artifact(f, art.tensors, dataclasses.replace(art.meta, config=old, checksum=""))
    assert main(["train", "export", str(tmp_path / "run2"), "--zoo-dir", str(zoo)]) == 0
    names = sorted(p.name for p in (zoo / "ball" / "controller").glob("*.safetensors"))
    assert names == ["v1-seed1.safetensors", "v1-seed2.safetensors"]
