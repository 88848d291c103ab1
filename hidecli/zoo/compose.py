"""Composing a planner with a controller: the interface check and the composed-agent manifest.

The seam (hidecli.zoo.interface): the planner outputs a subgoal relative to the agent in *map cells*; the
environment of the controller's agent turns it into its own world units, so any agent's planner can
drive any agent's controller as long as

* the planner's map dimension equals the controller's subgoal dimension (2-D mazes and table, 3-D reacher),
* both were trained with the same horizon H,
* the planner's subgoals are in map cells (the only unit the environments convert).

The controller's agent decides which environments the composition runs in (`env_id`).

The manifest (`hide-composed/1`, JSON) names both layers by reference *and* checksum; loading it resolves
them again (hub layers at their recorded commit) and refuses a layer whose checksum changed.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hidecli.errors import ArtifactError
from hidecli.fileio import atomic_write_text
from hidecli.zoo.artifact import Artifact, ArtifactMeta, _now, load_artifact
from hidecli.zoo.interface import PLANNER_UNITS, ControllerInterface, PlannerInterface
from hidecli.zoo.refs import HF_PREFIX, Resolved

MANIFEST_FORMAT = "hide-composed/1"
DEFAULT_DIR = Path("composed")


def _label(meta: ArtifactMeta) -> str:
    return f"{meta.agent} {meta.kind} v{meta.version} (seed {meta.seed})"


def check_fit(planner: ArtifactMeta, controller: ArtifactMeta) -> list[str]:
    """What differs between a planner's and a controller's interface; empty when they fit."""
    diffs: list[str] = []
    if planner.kind != "planner":
        diffs.append(f"the planner side is a {planner.kind} ({planner.agent})")
    if controller.kind != "controller":
        diffs.append(f"the controller side is a {controller.kind} ({controller.agent})")
    if diffs:
        return diffs
    p, c = planner.iface, controller.iface
    assert isinstance(p, PlannerInterface) and isinstance(c, ControllerInterface)
    if p.subgoal_units != PLANNER_UNITS:
        diffs.append(f"planner subgoals are in {p.subgoal_units!r}; environments convert only {PLANNER_UNITS!r}")
    if p.map_ndim != c.subgoal_dim:
        diffs.append(f"planner is {p.map_ndim}-D ({planner.agent}), controller expects {c.subgoal_dim}-D subgoals "
                     f"({controller.agent})")
    elif p.subgoal_dim != c.subgoal_dim:
        diffs.append(f"planner outputs {p.subgoal_dim}-D subgoals, controller expects {c.subgoal_dim}-D")
    if p.horizon != c.horizon:
        diffs.append(f"horizon H differs: planner {p.horizon}, controller {c.horizon}")
    return diffs


@dataclass
class ComposedAgent:
    """A planner and a controller that fit; runs in the controller's agent's environments."""

    planner: Artifact
    controller: Artifact
    manifest_path: Path | None = None

    @property
    def agent(self) -> str:
        """The body that acts: the controller's agent."""
        return self.controller.meta.agent

    @property
    def env_id(self) -> str:
        return self.controller.meta.env_id

    @property
    def horizon(self) -> int:
        return self.controller.meta.iface.horizon

    @property
    def name(self) -> str:
        return f"{self.planner.meta.name}+{self.controller.meta.name}"

    def provenance(self) -> dict[str, Any]:
        """What each layer resolved to (reference, checksum, hub repo and commit): for evaluation results."""
        return {"planner": layer_record(self.planner, None), "controller": layer_record(self.controller, None)}

    def manifest(self, manifest_dir: Path | None = None) -> dict[str, Any]:
        from hidecli import __version__

        p, c = self.planner.meta.iface, self.controller.meta.iface
        assert isinstance(p, PlannerInterface) and isinstance(c, ControllerInterface)
        return {
            "format": MANIFEST_FORMAT,
            "agent": self.agent,
            "env_id": self.env_id,
            "interface": {"subgoal_dim": c.subgoal_dim, "horizon": c.horizon, "planner_units": p.subgoal_units,
                          "planner_relative": p.relative, "controller_units": c.subgoal_units},
            "planner": layer_record(self.planner, manifest_dir),
            "controller": layer_record(self.controller, manifest_dir),
            "created": _now(),
            "hide": __version__,
        }


def layer_record(art: Artifact, manifest_dir: Path | None) -> dict[str, Any]:
    src = art.source
    m = art.meta
    rec: dict[str, Any] = {"ref": src.ref if src else str(art.path), "source": src.source if src else "path",
                           "agent": m.agent, "kind": m.kind, "version": m.version, "seed": m.seed,
                           "checksum": m.checksum, "file_sha256": art.file_sha256, "env_id": m.env_id}
    if src is not None and src.source == "zoo" and src.zoo_name:
        rec["zoo"] = src.zoo_name
    elif src is not None and src.source == "hub" and src.hub is not None:
        rec["hub"] = src.hub.to_dict()
    else:
        path = Path(art.path).resolve()
        if manifest_dir is not None:
            try:
                path = Path(os.path.relpath(path, Path(manifest_dir).resolve()))
            except ValueError:  # another drive (Windows)
                pass
        rec["path"] = str(path)
    return rec


def compose(planner_ref: str, controller_ref: str, *, zoo_dir: str | Path | None = None) -> ComposedAgent:
    """Load both layers (verified) and check that they fit; ArtifactError says exactly what differs."""
    planner = load_artifact(planner_ref, kind="planner", zoo_dir=zoo_dir)
    controller = load_artifact(controller_ref, kind="controller", zoo_dir=zoo_dir)
    diffs = check_fit(planner.meta, controller.meta)
    if diffs:
        raise ArtifactError(f"{_label(planner.meta)} does not fit {_label(controller.meta)}: " + "; ".join(diffs))
    return ComposedAgent(planner=planner, controller=controller)


def default_manifest_path(agent: ComposedAgent) -> Path:
    """composed/<planner name>+<controller name>.json,
    e.g. composed/ant-planner-v1-seed0+ball-controller-v1-seed0.json"""
    return DEFAULT_DIR / f"{agent.name}.json"


def write_manifest(agent: ComposedAgent, out: str | Path | None = None) -> Path:
    """Write the composed agent's manifest (atomically); returns its path."""
    out = Path(out) if out is not None else default_manifest_path(agent)
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out, json.dumps(agent.manifest(out.parent), indent=2) + "\n")
    agent.manifest_path = out
    return out


def compose_to_file(planner_ref: str, controller_ref: str, out: str | Path | None = None, *,
                    zoo_dir: str | Path | None = None) -> ComposedAgent:
    """`hide compose`: compose and write the manifest."""
    agent = compose(planner_ref, controller_ref, zoo_dir=zoo_dir)
    write_manifest(agent, out)
    return agent


def _locate(side: str, rec: dict[str, Any], manifest: Path, zoo_dir: str | Path | None) -> Artifact:
    where = f"{manifest}: {side}"
    if not isinstance(rec, dict) or "checksum" not in rec:
        raise ArtifactError(f"{where}: missing field 'checksum'")
    if "hub" in rec:
        hub = rec["hub"]
        try:
            rev = hub.get("commit") or hub.get("revision")
            ref = f"{HF_PREFIX}{hub['repo_id']}" + (f"@{rev}" if rev else "") + f"/{hub['filename']}"
        except (AttributeError, KeyError) as e:
            raise ArtifactError(f"{where}: field 'hub' lacks {e}") from None
        art = load_artifact(ref, kind=side)
    elif "zoo" in rec:
        art = load_artifact(str(rec["zoo"]), kind=side, zoo_dir=zoo_dir)
    elif "path" in rec:
        p = Path(rec["path"])
        if not p.is_absolute():
            p = manifest.parent / p
        art = load_artifact(Resolved(ref=str(rec["path"]), path=p, source="path") if p.exists() else p, kind=side)
    else:
        raise ArtifactError(f"{where}: names no layer (needs 'zoo', 'path' or 'hub')")
    if art.meta.checksum != rec["checksum"]:
        raise ArtifactError(f"{where}: {art.display} has checksum {art.meta.checksum[:19]}..., the manifest names "
                            f"{str(rec['checksum'])[:19]}... (the layer changed since it was composed)")
    return art


def load_composed(path: str | Path, *, zoo_dir: str | Path | None = None) -> ComposedAgent:
    """Read a manifest, re-resolve both layers and re-verify their checksums and fit."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ArtifactError(f"{path}: no such file") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ArtifactError(f"{path}: not a composed-agent manifest (invalid JSON: {e})") from None
    if not isinstance(doc, dict) or doc.get("format") != MANIFEST_FORMAT:
        got = doc.get("format") if isinstance(doc, dict) else None
        raise ArtifactError(f"{path}: field 'format' is {got!r}, expected {MANIFEST_FORMAT!r}")
    for side in ("planner", "controller"):
        if side not in doc:
            raise ArtifactError(f"{path}: missing field '{side}'")
    planner = _locate("planner", doc["planner"], path, zoo_dir)
    controller = _locate("controller", doc["controller"], path, zoo_dir)
    diffs = check_fit(planner.meta, controller.meta)
    if diffs:
        raise ArtifactError(f"{path}: " + "; ".join(diffs))
    return ComposedAgent(planner=planner, controller=controller, manifest_path=path)


def is_manifest(path: str | Path) -> bool:
    """True when `path` is a JSON file that claims to be a composed-agent manifest (cheap check for eval)."""
    p = Path(path)
    if p.suffix != ".json" or not p.is_file():
        return False
    try:
        return json.loads(p.read_text(encoding="utf-8")).get("format") == MANIFEST_FORMAT
    except (OSError, ValueError, AttributeError):
        return False
