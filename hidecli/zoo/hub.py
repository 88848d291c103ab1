"""The Hugging Face hub: resolving `hf://` references, `hide zoo push` and `hide zoo pull`.

Everything goes through `huggingface_hub` and its cache, so its settings apply: `HF_HOME` /
`HF_HUB_CACHE` (where files are cached), `HF_TOKEN` (private repositories, pushing), `HF_ENDPOINT` (another
hub), `HF_HUB_OFFLINE=1` (no network at all: a cached file loads, anything else fails saying so).
hide reads `HF_ENDPOINT`, `HF_HOME`, `HF_HUB_CACHE` and `HF_HUB_OFFLINE` when it is *called*, not only when
`huggingface_hub` is imported, so setting them in a running program (or a test) takes effect.

Every file is verified against the artifact's own checksum before use (`load_artifact` does this for
every reference); what was resolved (repo, commit, file sha256) travels in `Resolved.hub` and from there
into composed agents and evaluation results.

On the hub a repository holds `planner.safetensors` and/or `controller.safetensors` (or those names inside
folders) and a generated `README.md` model card.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

from hidecli.errors import ArtifactError, HideError
from hidecli.zoo.refs import HubLocation, Resolved, parse_hf

_TRUE = {"1", "on", "yes", "true"}


def _endpoint() -> str | None:
    return (os.environ.get("HF_ENDPOINT") or "").rstrip("/") or None


def _offline() -> bool:
    from huggingface_hub import constants

    env = os.environ.get("HF_HUB_OFFLINE")
    return env.strip().lower() in _TRUE if env is not None else bool(constants.HF_HUB_OFFLINE)


def _cache_dir() -> str | None:
    if os.environ.get("HF_HUB_CACHE"):
        return os.path.expanduser(os.environ["HF_HUB_CACHE"])
    if os.environ.get("HF_HOME"):
        return os.path.join(os.path.expanduser(os.environ["HF_HOME"]), "hub")
    return None  # huggingface_hub's default (~/.cache/huggingface/hub)


def cache_dir() -> str:
    """The Hugging Face cache folder in use."""
    from huggingface_hub import constants

    return _cache_dir() or constants.HF_HUB_CACHE


def _commit_from_path(path: str) -> str | None:
    parts = Path(path).parts
    if "snapshots" in parts:
        i = len(parts) - 1 - parts[::-1].index("snapshots")
        if i + 1 < len(parts):
            return parts[i + 1]
    return None


def _hub_error(e: Exception, loc: HubLocation) -> ArtifactError:
    from huggingface_hub import errors as hfe

    where = loc.url
    rev = loc.revision or "main"
    if isinstance(e, hfe.GatedRepoError):
        return ArtifactError(f"{where}: repository {loc.repo_id} is gated; accept its terms and set HF_TOKEN")
    if isinstance(e, hfe.RepositoryNotFoundError):
        return ArtifactError(f"{where}: repository {loc.repo_id} not found (or private: set HF_TOKEN)")
    if isinstance(e, hfe.RevisionNotFoundError):
        return ArtifactError(f"{where}: revision {rev!r} not found in {loc.repo_id}")
    if isinstance(e, hfe.RemoteEntryNotFoundError):
        return ArtifactError(f"{where}: no file {loc.filename} in {loc.repo_id} at {rev}")
    if isinstance(e, hfe.LocalEntryNotFoundError):
        if _offline():
            return ArtifactError(f"{where}: not in the local Hugging Face cache ({cache_dir()}) and HF_HUB_OFFLINE=1 "
                                 "forbids downloading; fetch it once online (hide zoo pull) or unset HF_HUB_OFFLINE")
        return ArtifactError(f"{where}: cannot reach the hub ({_endpoint() or 'huggingface.co'}) and the file is not "
                             f"in the local cache ({cache_dir()})")
    if isinstance(e, hfe.HfHubHTTPError):
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        return ArtifactError(f"{where}: hub error: {first}")
    return ArtifactError(f"{where}: {type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}")


def download(loc: HubLocation) -> tuple[Path, str | None]:
    """Fetch one file through the Hugging Face cache (no network when offline or already cached at a
    pinned commit). Returns (local path, commit sha)."""
    import httpx
    from huggingface_hub import errors as hfe
    from huggingface_hub import hf_hub_download

    from hidecli import __version__

    try:
        path = hf_hub_download(repo_id=loc.repo_id, filename=loc.filename, revision=loc.revision,
                               cache_dir=_cache_dir(), endpoint=_endpoint(), local_files_only=_offline(),
                               library_name="hide", library_version=__version__)
    except (OSError, httpx.HTTPError, hfe.HFValidationError) as e:  # every hub error is an OSError
        raise _hub_error(e, loc) from None
    return Path(path), _commit_from_path(path)


# -- push -----------------------------------------------------------------------------------------


@dataclass
class PushResult:
    repo_id: str
    revision: str
    commit: str
    url: str
    files: list[str] = field(default_factory=list)


def push(refs: list[str], repo_id: str, *, revision: str | None = None, private: bool = False,
         commit_message: str | None = None, zoo_dir: str | Path | None = None) -> PushResult:
    """Upload layers and their generated model card to `repo_id` in one commit.

    Each layer goes to `<kind>.safetensors` (at most one planner and one controller per repository);
    the card is `README.md`. The repository is created when missing (`private` applies then); a
    `revision` other than main is created as a branch when missing.
    """
    from huggingface_hub import CommitOperationAdd, HfApi
    from huggingface_hub import errors as hfe

    from hidecli import __version__
    from hidecli.zoo.artifact import load_artifact
    from hidecli.zoo.card import model_card

    if not refs:
        raise HideError("push: name at least one layer")
    if "/" not in repo_id or repo_id.count("/") != 1:
        raise HideError(f"--repo {repo_id!r}: expected OWNER/REPO")
    arts = [load_artifact(r, zoo_dir=zoo_dir) for r in refs]
    kinds = [a.meta.kind for a in arts]
    for k in set(kinds):
        if kinds.count(k) > 1:
            raise HideError(f"push: {kinds.count(k)} {k}s given; a repository holds one planner and one controller "
                            "(push other seeds or versions to another repository or --revision)")
    if _offline():
        raise HideError("push: HF_HUB_OFFLINE=1 is set; pushing needs the network")
    files = {f"{a.meta.kind}.safetensors": a for a in arts}
    card = model_card([a.meta for a in arts], repo_id=repo_id, filenames=list(files))
    ops = [CommitOperationAdd(path_in_repo=name, path_or_fileobj=a.path.read_bytes()) for name, a in files.items()]
    ops.append(CommitOperationAdd(path_in_repo="README.md", path_or_fileobj=card.encode("utf-8")))
    what = ", ".join(f"{a.meta.agent} {a.meta.kind} v{a.meta.version} seed {a.meta.seed}" for a in arts)
    message = commit_message or f"hide: upload {what}"
    description = "\n".join(f"{name}: {a.meta.checksum}" for name, a in files.items())
    api = HfApi(endpoint=_endpoint(), library_name="hide", library_version=__version__)
    where = f"hf://{repo_id}"
    try:
        api.create_repo(repo_id, private=True if private else None, exist_ok=True, repo_type="model")
        if revision and revision != "main":
            api.create_branch(repo_id, branch=revision, exist_ok=True, repo_type="model")
        info = api.create_commit(repo_id, operations=ops, commit_message=message, commit_description=description,
                                 revision=revision, repo_type="model")
    except hfe.LocalTokenNotFoundError:
        raise HideError(f"{where}: not logged in to the hub: set HF_TOKEN or run `hf auth login`") from None
    except hfe.HfHubHTTPError as e:
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise HideError(f"{where}: push failed: {first}") from None
    return PushResult(repo_id=repo_id, revision=revision or "main", commit=getattr(info, "oid", "") or "",
                      url=getattr(info, "commit_url", "") or "", files=[op.path_in_repo for op in ops])


# -- pull -----------------------------------------------------------------------------------------


@dataclass
class PullResult:
    path: Path
    added: bool
    """False when an identical file was already in the zoo."""
    hub: HubLocation


def pull(ref: str, to: str | Path | None = None, *, kind: str | None = None) -> list[PullResult]:
    """Bring hub layers into a local zoo (default: the shipped zoo/), verified, named by their metadata.

    Without a file in the reference (and no `kind`), both `planner.safetensors` and
    `controller.safetensors` are tried and whichever exist are pulled.
    """
    from hidecli.zoo.refs import resolve
    from hidecli.zoo.zoo import add_to_zoo

    if not ref.startswith("hf://"):
        raise HideError(f"{ref}: pull takes a hub reference hf://OWNER/REPO[@REVISION][/PATH]")
    try:
        parse_hf(ref)
        kinds: list[str | None] = [None]
    except ArtifactError:
        kinds = [kind] if kind else ["planner", "controller"]
    results: list[PullResult] = []
    missing: list[str] = []
    for k in kinds:
        try:
            res: Resolved = resolve(ref, kind=k)
        except ArtifactError as e:
            if len(kinds) > 1 and " no file " in str(e):
                missing.append(str(e))
                continue
            raise
        assert res.hub is not None
        path, added = add_to_zoo(res, zoo_dir=to, source=res.hub)
        results.append(PullResult(path=path, added=added, hub=res.hub))
    if not results:
        raise ArtifactError(f"{ref}: holds neither planner.safetensors nor controller.safetensors")
    return results
