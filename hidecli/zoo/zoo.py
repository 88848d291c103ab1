"""The local zoo: `zoo/<agent>/<kind>/v<N>-seed<S>.safetensors`, listing, verification and adding.

Layout (documented in zoo/README.md):

    zoo/
      README.md
      <agent>/                       ant, ball, arm, reacher
        <kind>/                      planner or controller
          v<N>-seed<S>.safetensors   one trained layer; N = version, S = training seed
          v<N>-seed<S>.source.json   optional: where it was pulled from (hub repo, commit)
          default                    optional: one line, "vN" or "vN-seedS"; else the highest version

A file's name must agree with its own metadata (agent, kind, version, seed); `hide zoo verify` checks it.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path

from hidecli.errors import ArtifactError
from hidecli.fileio import atomic_write_bytes, atomic_write_text
from hidecli.zoo.artifact import ArtifactMeta, load_artifact, read_meta
from hidecli.zoo.interface import KINDS
from hidecli.zoo.refs import HubLocation, Resolved, _zoo_dir, parse_tag

FILE_RE = re.compile(r"^v(?P<version>\d+)-seed(?P<seed>\d+)\.safetensors$")
DEFAULT_MARKER = "default"
SOURCE_SUFFIX = ".source.json"


def zoo_path(agent: str, kind: str, version: int, seed: int, zoo_dir: str | Path | None = None) -> Path:
    """Where a layer lives in the zoo."""
    return _zoo_dir(zoo_dir) / agent / kind / f"v{version}-seed{seed}.safetensors"


def layer_files(agent: str, kind: str, zoo_dir: str | Path | None = None) -> dict[tuple[int, int], Path]:
    """{(version, seed): path} of one agent's layers of one kind."""
    d = _zoo_dir(zoo_dir) / agent / kind
    out: dict[tuple[int, int], Path] = {}
    if d.is_dir():
        for p in d.iterdir():
            m = FILE_RE.match(p.name)
            if m and p.is_file():
                out[(int(m.group("version")), int(m.group("seed")))] = p
    return out


def read_default(agent: str, kind: str, zoo_dir: str | Path | None = None) -> str | None:
    """The tag in `<agent>/<kind>/default`, or None when there is no marker."""
    p = _zoo_dir(zoo_dir) / agent / kind / DEFAULT_MARKER
    if not p.is_file():
        return None
    tag = p.read_text(encoding="utf-8").strip()
    parse_tag(tag, str(p))
    return tag


def next_version(agent: str, kind: str, zoo_dir: str | Path | None = None) -> int:
    """The version a newly trained layer of this agent and kind should get."""
    files = layer_files(agent, kind, zoo_dir)
    return max((v for v, _ in files), default=0) + 1


@dataclass
class ZooEntry:
    agent: str
    kind: str
    version: int
    seed: int
    path: Path
    meta: ArtifactMeta | None
    """None when the header could not be read (then `error` says why)."""
    error: str | None = None
    is_default: bool = False

    @property
    def ref(self) -> str:
        return f"{self.agent}/{self.kind}@v{self.version}-seed{self.seed}"


def list_zoo(zoo_dir: str | Path | None = None) -> list[ZooEntry]:
    """Every artifact in the zoo, sorted (reads headers only: fast, no checksum)."""
    root = _zoo_dir(zoo_dir)
    entries: list[ZooEntry] = []
    if not root.is_dir():
        return entries
    for agent_dir in sorted(p for p in root.iterdir() if p.is_dir() and not p.name.startswith(".")):
        for kind in KINDS:
            files = layer_files(agent_dir.name, kind, root)
            if not files:
                continue
            try:
                default = _default_key(agent_dir.name, kind, root, files)
            except ArtifactError:
                default = None
            for (v, s), path in sorted(files.items()):
                try:
                    meta, err = read_meta(path), None
                except ArtifactError as e:
                    meta, err = None, str(e)
                entries.append(ZooEntry(agent_dir.name, kind, v, s, path, meta, err, is_default=(v, s) == default))
    return entries


def _default_key(agent: str, kind: str, root: Path, files: dict[tuple[int, int], Path]) -> tuple[int, int] | None:
    tag = read_default(agent, kind, root)
    version, seed = parse_tag(tag, "") if tag else (max(v for v, _ in files), None)
    keys = sorted(k for k in files if k[0] == version and (seed is None or k[1] == seed))
    return keys[0] if keys else None


@dataclass
class VerifyResult:
    path: Path
    ok: bool
    message: str
    meta: ArtifactMeta | None = None


def _register_shape_hooks() -> None:
    """Layer owners register expected tensor shapes when their packages are imported."""
    import importlib

    for mod in ("hidecli.planning", "hidecli.control"):
        try:
            importlib.import_module(mod)
        except ModuleNotFoundError as e:  # the package is not there (yet): nothing to register
            if e.name != mod:
                raise


def verify_zoo(zoo_dir: str | Path | None = None) -> list[VerifyResult]:
    """Check every artifact (container, fields, checksum, tensor shapes, name agrees with metadata),
    every `default` marker, and that nothing else sits in the layer folders."""
    root = _zoo_dir(zoo_dir)
    results: list[VerifyResult] = []
    if not root.is_dir():
        return results
    _register_shape_hooks()
    for agent_dir in sorted(p for p in root.iterdir() if p.is_dir() and not p.name.startswith(".")):
        for sub in sorted(agent_dir.iterdir()):
            if sub.name not in KINDS or not sub.is_dir():
                results.append(VerifyResult(sub, False,
                                            "unexpected entry (an agent folder holds planner/ and controller/)"))
        for kind in KINDS:
            d = agent_dir / kind
            if not d.is_dir():
                continue
            files = layer_files(agent_dir.name, kind, root)
            for p in sorted(d.iterdir()):
                if p.name == DEFAULT_MARKER:
                    try:
                        key = _default_key(agent_dir.name, kind, root, files)
                        ok = key is not None
                        msg = f"default -> v{key[0]}-seed{key[1]}" if key else "names a version that is not here"
                    except ArtifactError as e:
                        ok, msg = False, str(e)
                    results.append(VerifyResult(p, ok, msg))
                elif p.name.endswith(SOURCE_SUFFIX):
                    if not (d / (p.name[: -len(SOURCE_SUFFIX)] + ".safetensors")).is_file():
                        results.append(VerifyResult(p, False, "source record without its artifact"))
                elif not FILE_RE.match(p.name):
                    results.append(VerifyResult(p, False, "unexpected file (artifacts are named vN-seedS.safetensors)"))
            for (v, s), path in sorted(files.items()):
                results.append(_verify_one(path, agent_dir.name, kind, v, s))
    return results


def _verify_one(path: Path, agent: str, kind: str, version: int, seed: int) -> VerifyResult:
    try:
        art = load_artifact(Resolved(ref=str(path), path=path, source="zoo"))
    except ArtifactError as e:
        return VerifyResult(path, False, str(e))
    m = art.meta
    wrong = [f"{name} {got!r} (its folder/name says {want!r})" for name, got, want in
             (("agent", m.agent, agent), ("kind", m.kind, kind), ("version", m.version, version),
              ("seed", m.seed, seed))
             if got != want]
    if wrong:
        return VerifyResult(path, False, f"{path}: metadata disagrees with its place: " + ", ".join(wrong), m)
    return VerifyResult(path, True, m.checksum[:19] + "...", m)


def add_to_zoo(ref: str | Path | Resolved, zoo_dir: str | Path | None = None, *,
               source: HubLocation | None = None) -> tuple[Path, bool]:
    """Copy a verified artifact into the zoo under the name its metadata gives. Returns (path, added);
    added is False when an identical file is already there. A different file in that place is refused."""
    art = load_artifact(ref if isinstance(ref, (Resolved, Path)) else str(ref), zoo_dir=zoo_dir)
    src = art.source
    hub = source or (src.hub if src is not None else None)
    m = art.meta
    dest = zoo_path(m.agent, m.kind, m.version, m.seed, zoo_dir)
    if dest.exists():
        try:
            existing = read_meta(dest)
        except ArtifactError:
            existing = None
        if existing is not None and existing.checksum == m.checksum:
            return dest, False
        raise ArtifactError(f"{dest}: already holds a different {m.agent} {m.kind} v{m.version} seed {m.seed}; "
                            f"a retrained layer needs a new version (next free: "
                            f"v{next_version(m.agent, m.kind, zoo_dir)})")
    dest.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(dest, art.path.read_bytes())
    if hub is not None:
        record = {"hub": hub.to_dict(), "file_sha256": art.file_sha256, "checksum": m.checksum}
        atomic_write_text(dest.with_name(dest.name[: -len(".safetensors")] + SOURCE_SUFFIX),
                          json.dumps(record, indent=2, sort_keys=True) + "\n")
    return dest, True


def read_source(path: Path) -> dict | None:
    """The `.source.json` record beside a zoo artifact, if any."""
    p = path.with_name(path.name[: -len(".safetensors")] + SOURCE_SUFFIX)
    if not p.is_file():
        return None
    try:
        return json.loads(p.read_text(encoding="utf-8"))
    except json.JSONDecodeError:
        return None
