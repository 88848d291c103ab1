"""References to trained layers: one resolver for a zoo name, a path and the Hugging Face hub.

Grammar (documented in zoo/README.md):

* zoo name  `AGENT[/KIND][@TAG]`, TAG = `vN` or `vN-seedS`: `ant`, `ant/planner`, `ant/planner@v2`,
  `ball/controller@v1-seed2`. A bare `AGENT` takes the layer kind the caller asks for (`--planner ant`).
  Without a TAG, the layer folder's `default` marker decides, else the highest version; a version with
  several seeds resolves to its lowest seed (`resolve_all` returns every seed).
* path       anything ending in `.safetensors` or starting with `/`, `./`, `../`, `~`; otherwise a string that
  is not a zoo name and names a file. (A zoo name wins over a file of the same name: write `./ant`.)
* hub        `hf://OWNER/REPO[@REVISION][/PATH]`. PATH is a file ending in `.safetensors`, or a folder in
  the repository; without one (or with a folder) the file is `<KIND>.safetensors`. REVISION is a branch,
  a tag, a commit sha or `refs/pr/N`.
"""

from __future__ import annotations

import os
import re
from dataclasses import asdict, dataclass
from pathlib import Path

from hidecli.errors import ArtifactError
from hidecli.zoo.interface import KINDS

HF_PREFIX = "hf://"
_ZOO_RE = re.compile(r"^(?P<agent>[a-z][a-z0-9_]*)(?:/(?P<kind>planner|controller))?"
                     r"(?:@(?P<tag>v\d+(?:-seed\d+)?))?$")
_TAG_RE = re.compile(r"^v(?P<version>\d+)(?:-seed(?P<seed>\d+))?$")
_HF_RE = re.compile(r"^(?P<repo>[A-Za-z0-9][\w.-]*/[\w.-]+)(?:@(?P<rev>refs/pr/\d+|[^/]+))?(?:/(?P<path>.+))?$")
ZOO_GRAMMAR = "AGENT[/planner|/controller][@vN[-seedS]]"


@dataclass(frozen=True)
class HubLocation:
    """A file on the hub, and (once resolved) the commit it came from."""

    repo_id: str
    filename: str
    revision: str | None = None
    """The revision asked for (None = main)."""
    commit: str | None = None
    """The commit sha it resolved to."""

    @property
    def url(self) -> str:
        rev = self.commit or self.revision
        return f"{HF_PREFIX}{self.repo_id}" + (f"@{rev}" if rev else "") + f"/{self.filename}"

    def to_dict(self) -> dict[str, str | None]:
        return asdict(self)


@dataclass(frozen=True)
class Resolved:
    """Where a reference points: a local file, and what it was asked as."""

    ref: str
    path: Path
    source: str
    """"zoo", "path" or "hub"."""
    zoo_name: str | None = None
    """Canonical zoo name, "ant/planner@v1-seed0", for zoo references."""
    hub: HubLocation | None = None

    @property
    def display(self) -> str:
        """How messages name it: the file for local references, the hub address for hub ones."""
        if self.hub is not None:
            return self.hub.url
        return str(self.path)


def is_hub_ref(ref: str) -> bool:
    return ref.startswith(HF_PREFIX)


def parse_hf(ref: str, kind: str | None = None) -> HubLocation:
    """Split `hf://OWNER/REPO[@REVISION][/PATH]` (no network)."""
    m = _HF_RE.match(ref[len(HF_PREFIX):]) if is_hub_ref(ref) else None
    if not m:
        raise ArtifactError(f"{ref}: not a hub reference (expected hf://OWNER/REPO[@REVISION][/PATH])")
    path = (m.group("path") or "").strip("/")
    if not path.endswith(".safetensors"):
        if kind is None:
            raise ArtifactError(f"{ref}: name the file (e.g. {ref.rstrip('/')}/planner.safetensors) or use it "
                                "where the layer kind is known (--planner, --controller, --kind)")
        path = f"{path}/{kind}.safetensors" if path else f"{kind}.safetensors"
    return HubLocation(repo_id=m.group("repo"), filename=path, revision=m.group("rev"))


def _looks_like_path(ref: str) -> bool:
    if ref.endswith(".safetensors") or ref.startswith(("/", "./", "../", "~")):
        return True
    return not _ZOO_RE.match(ref) and (os.sep in ref or os.path.isfile(ref))


def _zoo_dir(zoo_dir: str | Path | None) -> Path:
    if zoo_dir is not None:
        return Path(zoo_dir)
    from hidecli import paths

    return paths.ZOO_DIR


def parse_tag(tag: str, where: str) -> tuple[int, int | None]:
    m = _TAG_RE.match(tag.strip())
    if not m:
        raise ArtifactError(f"{where}: {tag.strip()!r} is not a version tag (vN or vN-seedS)")
    return int(m.group("version")), int(m.group("seed")) if m.group("seed") is not None else None


def _zoo_candidates(ref: str, kind: str | None, zoo_dir: Path, every_seed: bool) -> list[Resolved]:
    from hidecli.zoo.zoo import layer_files, read_default

    m = _ZOO_RE.match(ref)
    assert m is not None
    agent, rkind, tag = m.group("agent"), m.group("kind"), m.group("tag")
    if rkind and kind and rkind != kind:
        raise ArtifactError(f"{ref}: names a {rkind}, but a {kind} is asked for here")
    k = rkind or kind
    if k is None:
        raise ArtifactError(f"{ref}: say which layer: {agent}/planner or {agent}/controller")
    if not (zoo_dir / agent).is_dir():
        agents = sorted(p.name for p in zoo_dir.iterdir() if p.is_dir()) if zoo_dir.is_dir() else []
        has = f"it has {', '.join(agents)}" if agents else "it is empty"
        raise ArtifactError(f"{ref}: no agent '{agent}' in the zoo ({zoo_dir}; {has})")
    files = layer_files(agent, k, zoo_dir)
    if not files:
        raise ArtifactError(f"{ref}: the zoo has no {agent} {k} ({zoo_dir / agent / k})")
    if tag is None:
        tag = read_default(agent, k, zoo_dir)
    if tag is None:
        version, seed = max(v for v, _ in files), None
    else:
        version, seed = parse_tag(tag, str(zoo_dir / agent / k / "default") if m.group("tag") is None else ref)
    have = ", ".join(f"v{v}-seed{s}" for v, s in sorted(files))
    if seed is not None:
        if (version, seed) not in files:
            raise ArtifactError(f"{ref}: the zoo has no {agent} {k} v{version}-seed{seed} (it has {have})")
        keys = [(version, seed)]
    else:
        keys = sorted(key for key in files if key[0] == version)
        if not keys:
            raise ArtifactError(f"{ref}: the zoo has no {agent} {k} v{version} (it has {have})")
        if not every_seed:
            keys = keys[:1]
    return [Resolved(ref=ref, path=files[key], source="zoo", zoo_name=f"{agent}/{k}@v{key[0]}-seed{key[1]}")
            for key in keys]


def resolve(ref: str, kind: str | None = None, zoo_dir: str | Path | None = None, *,
            force_path: bool = False) -> Resolved:
    """Turn a reference into a local file (downloading hub files into the Hugging Face cache).

    `kind` is the layer kind the caller needs; it completes bare agent names and hub repositories.
    Raises ArtifactError with a one-line reason.
    """
    if kind is not None and kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, not {kind!r}")
    ref = str(ref).strip()
    if not ref:
        raise ArtifactError("empty layer reference")
    if is_hub_ref(ref):
        from hidecli.zoo.hub import download

        loc = parse_hf(ref, kind)
        path, commit = download(loc)
        return Resolved(ref=ref, path=path, source="hub",
                        hub=HubLocation(loc.repo_id, loc.filename, loc.revision, commit))
    if force_path or _looks_like_path(ref):
        p = Path(ref).expanduser()
        if not p.exists():
            raise ArtifactError(f"{ref}: no such file")
        if p.is_dir():
            raise ArtifactError(f"{ref}: is a folder, not an artifact file")
        return Resolved(ref=ref, path=p, source="path")
    if _ZOO_RE.match(ref):
        return _zoo_candidates(ref, kind, _zoo_dir(zoo_dir), every_seed=False)[0]
    raise ArtifactError(f"{ref}: not a zoo name ({ZOO_GRAMMAR}), a .safetensors file, "
                        "or hf://OWNER/REPO[@REVISION][/PATH]")


def resolve_all(ref: str, kind: str | None = None, zoo_dir: str | Path | None = None) -> list[Resolved]:
    """Like `resolve`, but a zoo version with several seeds gives every seed (for mean ± std evaluation)."""
    ref = str(ref).strip()
    if ref and not is_hub_ref(ref) and not _looks_like_path(ref) and _ZOO_RE.match(ref):
        return _zoo_candidates(ref, kind, _zoo_dir(zoo_dir), every_seed=True)
    return [resolve(ref, kind, zoo_dir)]
