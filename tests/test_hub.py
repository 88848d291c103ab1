"""The Hugging Face hub, through the real `huggingface_hub` client, against a stand-in hub on loopback.

The stand-in (`FakeHub`, a threading http.server started and stopped by the `hub` fixture) implements
what `hf_hub_download` uses: HEAD and GET `/{owner}/{repo}/resolve/{revision}/{path}` answering with
`X-Repo-Commit`, `ETag` and `Content-Length` (and the hub's `X-Error-Code` on 404s), plus the two API
calls `hide zoo push` makes before its commit (`POST /api/repos/create`, `POST /api/models/{repo}/branch/{b}`).
Pushing replaces `HfApi.create_commit`, the one call that uploads, and checks what it is handed.

Configuration: `HF_ENDPOINT` points the client at the stand-in and `HF_HOME` at a temporary folder.
huggingface_hub reads its environment once, at import; hide reads HF_ENDPOINT, HF_HOME/HF_HUB_CACHE and
HF_HUB_OFFLINE at call time, so `monkeypatch.setenv` is enough in-process. One test runs the CLI in a
fresh subprocess, where the library itself reads the variables at import (offline included).
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import subprocess
import sys
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from urllib.parse import unquote

import pytest

from hidecli.cli import main
from hidecli.errors import ArtifactError, HideError
from hidecli.zoo.artifact import load_artifact
from hidecli.zoo.compose import compose, load_composed, write_manifest
from hidecli.zoo.hub import pull, push
from hidecli.zoo.testing import make_artifact

OWNER_REPO = "someone/hide-ant"


class FakeHub:
    """Repositories as {repo_id: {"refs": {branch: sha}, "commits": {sha: {path: bytes}}}}."""

    def __init__(self) -> None:
        self.repos: dict[str, dict] = {}
        self.requests: list[tuple[str, str, dict[str, str]]] = []
        self.posts: list[tuple[str, dict]] = []
        self._n = 0
        hub = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args) -> None:  # quiet
                pass

            def _send(self, code: int, headers: dict[str, str], body: bytes = b"") -> None:
                self.send_response(code)
                for k, v in headers.items():
                    self.send_header(k, v)
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                if self.command != "HEAD":
                    self.wfile.write(body)

            def _error(self, code: int, error_code: str, message: str, extra: dict[str, str] | None = None) -> None:
                body = json.dumps({"error": message}).encode()
                self._send(code, {"X-Error-Code": error_code, "X-Error-Message": message,
                                  "Content-Type": "application/json", **(extra or {})}, body)

            def _resolve(self) -> None:
                hub.requests.append((self.command, self.path, dict(self.headers)))
                m = re.match(r"^/([^/]+/[^/]+)/resolve/([^/]+)/(.+)$", self.path.split("?")[0])
                if not m:
                    return self._error(404, "RepoNotFound", "no such route")
                repo_id, rev, filename = unquote(m.group(1)), unquote(m.group(2)), unquote(m.group(3))
                repo = hub.repos.get(repo_id)
                if repo is None:
                    return self._error(401, "RepoNotFound", "Repository not found")
                sha = repo["refs"].get(rev, rev if rev in repo["commits"] else None)
                if sha is None:
                    return self._error(404, "RevisionNotFound", f"Invalid rev id: {rev}")
                data = repo["commits"][sha].get(filename)
                if data is None:
                    return self._error(404, "EntryNotFound", "Entry not found", {"X-Repo-Commit": sha})
                self._send(200, {"X-Repo-Commit": sha, "ETag": f'"{hashlib.sha256(data).hexdigest()}"',
                                 "Content-Type": "application/octet-stream", "Accept-Ranges": "bytes"}, data)

            do_HEAD = _resolve
            do_GET = _resolve

            def do_POST(self) -> None:
                hub.requests.append((self.command, self.path, dict(self.headers)))
                n = int(self.headers.get("Content-Length") or 0)
                payload = json.loads(self.rfile.read(n) or b"{}")
                hub.posts.append((self.path, payload))
                if self.path == "/api/repos/create":
                    repo_id = f"{payload['organization']}/{payload['name']}"
                    if repo_id in hub.repos:  # the hub answers 409 with the repo's url
                        body = json.dumps({"error": "You already created this model repo",
                                           "url": f"{hub.url}/{repo_id}"}).encode()
                        return self._send(409, {"Content-Type": "application/json"}, body)
                    hub.repos[repo_id] = {"refs": {}, "commits": {}}
                    body = json.dumps({"url": f"{hub.url}/{repo_id}"}).encode()
                    return self._send(200, {"Content-Type": "application/json"}, body)
                m = re.match(r"^/api/models/([^/]+/[^/]+)/branch/(.+)$", self.path)
                if m:
                    repo = hub.repos[m.group(1)]
                    repo["refs"].setdefault(unquote(m.group(2)), repo["refs"].get("main"))
                    return self._send(200, {"Content-Type": "application/json"}, b"{}")
                self._error(404, "NotFound", "no such route")

        self.server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.server.server_address[1]}"
        self.thread = threading.Thread(target=self.server.serve_forever, kwargs={"poll_interval": 0.05}, daemon=True)

    def commit(self, repo_id: str, files: dict[str, bytes], branch: str = "main") -> str:
        """Add a commit holding `files` (on top of the branch's files) and move the branch to it."""
        repo = self.repos.setdefault(repo_id, {"refs": {}, "commits": {}})
        self._n += 1
        parent = repo["commits"].get(repo["refs"].get(branch), {})
        sha = hashlib.sha1(f"{repo_id}{self._n}".encode()).hexdigest()
        repo["commits"][sha] = {**parent, **files}
        repo["refs"][branch] = sha
        return sha

    def downloads(self) -> int:
        return sum(1 for m, p, _ in self.requests if "/resolve/" in p)


@pytest.fixture
def hub(tmp_path, monkeypatch):
    server = FakeHub()
    server.thread.start()
    home = tmp_path / "hf-home"
    monkeypatch.setenv("HF_ENDPOINT", server.url)
    monkeypatch.setenv("HF_HOME", str(home))
    monkeypatch.delenv("HF_HUB_CACHE", raising=False)
    monkeypatch.setenv("HF_HUB_OFFLINE", "0")
    monkeypatch.setenv("HF_TOKEN", "hf_test_token")
    monkeypatch.setenv("HF_HUB_DISABLE_TELEMETRY", "1")
    monkeypatch.setenv("NO_PROXY", "127.0.0.1,localhost")
    server.home = home
    yield server
    server.server.shutdown()
    server.server.server_close()


@pytest.fixture
def layers(tmp_path):
    d = tmp_path / "layers"
    return {"planner": make_artifact(d / "p1.safetensors", "ant", "planner", version=1),
            "controller": make_artifact(d / "c1.safetensors", "ant", "controller", version=1),
            "planner2": make_artifact(d / "p2.safetensors", "ant", "planner", version=2, seed=3)}


def _publish(hub: FakeHub, layers) -> dict[str, str]:
    main_sha = hub.commit(OWNER_REPO, {"planner.safetensors": layers["planner"].read_bytes(),
                                       "controller.safetensors": layers["controller"].read_bytes(),
                                       "README.md": b"# card"})
    v2_sha = hub.commit(OWNER_REPO, {"planner.safetensors": layers["planner2"].read_bytes()}, branch="v2")
    return {"main": main_sha, "v2": v2_sha}


def test_load_through_the_hub_records_repo_commit_and_checksum(hub, layers):
    shas = _publish(hub, layers)
    art = load_artifact(f"hf://{OWNER_REPO}", kind="planner")
    assert art.meta.version == 1 and art.meta.checksum == load_artifact(layers["planner"]).meta.checksum
    assert art.source.hub.repo_id == OWNER_REPO and art.source.hub.commit == shas["main"]
    assert art.source.hub.filename == "planner.safetensors" and art.source.hub.revision is None
    assert art.file_sha256 == hashlib.sha256(layers["planner"].read_bytes()).hexdigest()
    assert str(art.path).startswith(str(hub.home / "hub"))  # the Hugging Face cache under HF_HOME
    # HF_TOKEN is what the client sends
    assert all(h.get("authorization") == "Bearer hf_test_token" for _, _, h in hub.requests)


def test_revision_pinning(hub, layers):
    shas = _publish(hub, layers)
    v2 = load_artifact(f"hf://{OWNER_REPO}@v2", kind="planner")
    assert (v2.meta.version, v2.meta.seed, v2.source.hub.commit) == (2, 3, shas["v2"])
    pinned = load_artifact(f"hf://{OWNER_REPO}@{shas['main']}/planner.safetensors")
    assert (pinned.meta.version, pinned.source.hub.commit) == (1, shas["main"])
    assert load_artifact(f"hf://{OWNER_REPO}", kind="planner").meta.version == 1
    # the branch moves on: an unpinned reference follows it, the pinned one does not
    hub.commit(OWNER_REPO, {"planner.safetensors": layers["planner2"].read_bytes()})
    assert load_artifact(f"hf://{OWNER_REPO}", kind="planner").meta.version == 2
    assert load_artifact(f"hf://{OWNER_REPO}@{shas['main']}", kind="planner").meta.version == 1


def test_a_download_whose_checksum_does_not_match_is_refused(hub, layers, tmp_path):
    data = bytearray(layers["planner"].read_bytes())
    data[-2] ^= 0xFF  # one flipped bit of tensor data, as a corrupted upload or mirror would serve it
    hub.commit(OWNER_REPO, {"planner.safetensors": bytes(data)})
    with pytest.raises(ArtifactError, match=rf"hf://{OWNER_REPO}@[0-9a-f]+/planner.safetensors: checksum mismatch"):
        load_artifact(f"hf://{OWNER_REPO}", kind="planner")
    with pytest.raises(ArtifactError, match="checksum mismatch"):
        pull(f"hf://{OWNER_REPO}/planner.safetensors", to=tmp_path / "zoo")
    assert not (tmp_path / "zoo" / "ant").exists()


def test_offline_uses_the_cache_without_any_request(hub, layers, monkeypatch):
    shas = _publish(hub, layers)
    load_artifact(f"hf://{OWNER_REPO}", kind="planner")
    load_artifact(f"hf://{OWNER_REPO}@v2", kind="planner")
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    hub.requests.clear()
    assert load_artifact(f"hf://{OWNER_REPO}", kind="planner").source.hub.commit == shas["main"]
    assert load_artifact(f"hf://{OWNER_REPO}@v2", kind="planner").meta.version == 2
    assert load_artifact(f"hf://{OWNER_REPO}@{shas['main']}", kind="planner").meta.version == 1
    assert hub.requests == []
    with pytest.raises(ArtifactError, match=r"controller.safetensors: not in the local Hugging Face cache .* "
                                            r"HF_HUB_OFFLINE=1 forbids downloading"):
        load_artifact(f"hf://{OWNER_REPO}", kind="controller")
    assert hub.requests == []


def test_hub_errors_say_what_is_missing(hub, layers):
    _publish(hub, layers)
    with pytest.raises(ArtifactError, match="repository nobody/nothing not found"):
        load_artifact("hf://nobody/nothing", kind="planner")
    with pytest.raises(ArtifactError, match="revision 'v9' not found in someone/hide-ant"):
        load_artifact(f"hf://{OWNER_REPO}@v9", kind="planner")
    with pytest.raises(ArtifactError, match="no file seed7/planner.safetensors in someone/hide-ant at main"):
        load_artifact(f"hf://{OWNER_REPO}/seed7", kind="planner")


def test_unreachable_hub_and_not_cached(tmp_path, monkeypatch):
    import huggingface_hub.utils._http as hf_http

    monkeypatch.setattr(hf_http.time, "sleep", lambda s: None)  # the client's retry back-off, skipped
    monkeypatch.setenv("HF_ENDPOINT", "http://127.0.0.1:9")  # discard port: nothing listens
    monkeypatch.setenv("HF_HOME", str(tmp_path / "hf"))
    monkeypatch.setenv("HF_HUB_OFFLINE", "0")
    monkeypatch.setenv("HF_HUB_ETAG_TIMEOUT", "2")
    with pytest.raises(ArtifactError, match="cannot reach the hub .* not in the local cache"):
        load_artifact("hf://o/r", kind="planner")


def test_pull_into_the_zoo_and_compose_across_hub_and_zoo(hub, layers, tmp_path):
    shas = _publish(hub, layers)
    zoo = tmp_path / "zoo"
    results = pull(f"hf://{OWNER_REPO}", to=zoo)
    assert sorted(r.path.relative_to(zoo).as_posix() for r in results) == [
        "ant/controller/v1-seed0.safetensors", "ant/planner/v1-seed0.safetensors"]
    assert all(r.added and r.hub.commit == shas["main"] for r in results)
    assert (zoo / "ant" / "planner" / "v1-seed0.safetensors").read_bytes() == layers["planner"].read_bytes()
    source = json.loads((zoo / "ant" / "planner" / "v1-seed0.source.json").read_text())
    assert source["hub"]["repo_id"] == OWNER_REPO and source["hub"]["commit"] == shas["main"]
    assert [r.added for r in pull(f"hf://{OWNER_REPO}", to=zoo)] == [False, False]
    assert pull(f"hf://{OWNER_REPO}@v2", to=zoo)[0].path.name == "v2-seed3.safetensors"  # v2 has a planner only
    # a hub planner with a zoo controller; the manifest pins the commit and survives going offline
    make_artifact(zoo / "ball" / "controller" / "v1-seed0.safetensors", "ball", "controller")
    agent = compose(f"hf://{OWNER_REPO}@v2", "ball", zoo_dir=zoo)
    out = write_manifest(agent, tmp_path / "agent.json")
    rec = json.loads(out.read_text())["planner"]
    assert rec["hub"] == {"repo_id": OWNER_REPO, "filename": "planner.safetensors", "revision": "v2",
                          "commit": shas["v2"]}
    assert rec["checksum"] == load_artifact(layers["planner2"]).checksum
    os.environ["HF_HUB_OFFLINE"] = "1"  # restored by the fixture's monkeypatch
    hub.requests.clear()
    assert load_composed(out, zoo_dir=zoo).planner.meta.version == 2
    assert hub.requests == []


def test_cli_pull_and_compose(hub, layers, tmp_path, monkeypatch, capsys):
    _publish(hub, layers)
    zoo = tmp_path / "zoo"
    assert main(["zoo", "pull", f"hf://{OWNER_REPO}/controller.safetensors", "--to", str(zoo)]) == 0
    assert "pulled" in capsys.readouterr().out
    monkeypatch.chdir(tmp_path)
    assert main(["compose", "--planner", f"hf://{OWNER_REPO}", "--controller", "ant", "--zoo", str(zoo)]) == 0
    assert main(["zoo", "pull", "ant", "--to", str(zoo)]) == 2
    assert "pull takes a hub reference" in capsys.readouterr().err


# -- push -----------------------------------------------------------------------------------------

@pytest.fixture
def commits(monkeypatch):
    """Replace HfApi.create_commit (the call that uploads) and record what it is handed."""
    import huggingface_hub
    from huggingface_hub import CommitInfo

    seen: list[dict] = []

    def fake_create_commit(self, repo_id, operations, *, commit_message, commit_description=None, token=None,
                           repo_type=None, revision=None, **kwargs):
        ops = list(operations)
        seen.append({"repo_id": repo_id, "files": {op.path_in_repo: op.path_or_fileobj for op in ops},
                     "order": [op.path_in_repo for op in ops], "message": commit_message,
                     "description": commit_description, "revision": revision, "repo_type": repo_type,
                     "endpoint": self.endpoint})
        return CommitInfo(commit_url=f"{self.endpoint}/{repo_id}/commit/{'c' * 40}", commit_message=commit_message,
                          commit_description=commit_description or "", oid="c" * 40)

    monkeypatch.setattr(huggingface_hub.HfApi, "create_commit", fake_create_commit)
    return seen


def test_push_hands_exactly_the_artifacts_and_card_to_one_commit(hub, layers, commits):
    from huggingface_hub import ModelCard

    res = push([str(layers["planner"]), str(layers["controller"])], "me/hide-ant", revision="exp", private=True)
    assert len(commits) == 1
    c = commits[0]
    assert c["repo_id"] == "me/hide-ant" and c["revision"] == "exp" and c["repo_type"] == "model"
    assert c["endpoint"] == hub.url
    assert c["order"] == ["planner.safetensors", "controller.safetensors", "README.md"]
    assert c["files"]["planner.safetensors"] == layers["planner"].read_bytes()
    assert c["files"]["controller.safetensors"] == layers["controller"].read_bytes()
    assert c["message"] == "hide: upload ant planner v1 seed 0, ant controller v1 seed 0"
    p_sum = load_artifact(layers["planner"]).checksum
    assert c["description"].splitlines()[0] == f"planner.safetensors: {p_sum}"
    card = ModelCard(c["files"]["README.md"].decode())
    assert card.data.library_name == "hide"
    assert res.commit == "c" * 40 and res.files == c["order"] and res.revision == "exp"
    # the repository was created private, and the branch created, before the commit
    assert hub.posts[0] == ("/api/repos/create", {"name": "hide-ant", "organization": "me",
                                                  "visibility": "private", "type": "model"})
    assert hub.posts[1][0] == "/api/models/me/hide-ant/branch/exp"


def test_push_to_an_existing_repo_and_main(hub, layers, commits):
    hub.repos["me/hide-ant"] = {"refs": {}, "commits": {}}
    push([str(layers["planner2"])], "me/hide-ant", commit_message="retrained")
    assert commits[0]["message"] == "retrained" and commits[0]["revision"] is None
    assert list(commits[0]["files"]) == ["planner.safetensors", "README.md"]
    assert [p for p, _ in hub.posts] == ["/api/repos/create"]  # 409 taken as "exists"; no branch for main


def test_push_refusals(hub, layers, commits, monkeypatch):
    with pytest.raises(HideError, match="2 planners given"):
        push([str(layers["planner"]), str(layers["planner2"])], "me/x")
    with pytest.raises(HideError, match="expected OWNER/REPO"):
        push([str(layers["planner"])], "just-a-name")
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    with pytest.raises(HideError, match="HF_HUB_OFFLINE=1 is set"):
        push([str(layers["planner"])], "me/x")
    assert commits == []


def test_cli_push(hub, layers, commits, capsys):
    assert main(["zoo", "push", str(layers["controller"]), "--repo", "me/ctl", "--private"]) == 0
    out = capsys.readouterr().out
    assert "pushed controller.safetensors, README.md to me/ctl@main" in out
    assert commits[0]["files"]["controller.safetensors"] == layers["controller"].read_bytes()


# -- model card -----------------------------------------------------------------------------------

def test_model_card_parses_as_a_hub_card_with_the_evaluation(layers):
    from huggingface_hub import ModelCard

    from hidecli.zoo.card import model_card

    metas = [load_artifact(layers["planner"]).meta, load_artifact(layers["controller"]).meta]
    text = model_card(metas, repo_id="me/hide-ant", filenames=["planner.safetensors", "controller.safetensors"])
    card = ModelCard(text)
    d = card.data
    assert d.library_name == "hide" and d.license == "mit" and d.pipeline_tag == "reinforcement-learning"
    assert {"hide", "hierarchical-reinforcement-learning", "ant", "planner", "controller"} <= set(d.tags)
    assert d.model_name == "hide-ant"
    results = {(r.dataset_name, r.metric_name): r.metric_value for r in d.eval_results}
    assert results[("complex-training", "success rate % (ant planner v1, seed 0)")] == 90.0
    assert results[("complex-flipped", "success rate % (ant controller v1, seed 0)")] == 80.0
    assert all(r.metric_type == "success_rate" and r.task_type == "reinforcement-learning" for r in d.eval_results)
    body = card.text
    assert "hide train hide --agent ant --seed 0" in body  # the training command
    assert "2002.05954" in body and "Learning Functionally Decomposed Hierarchies" in body  # the paper
    assert metas[0].checksum in body
    assert "hide compose --planner hf://me/hide-ant --controller ball" in body


def test_model_card_without_evaluation_is_still_valid(tmp_path):
    from huggingface_hub import ModelCard

    from hidecli.zoo.card import model_card

    meta = load_artifact(make_artifact(tmp_path / "a.safetensors", evaluation={})).meta
    card = ModelCard(model_card([meta]))
    assert card.data.library_name == "hide" and not card.data.eval_results
    assert "Not evaluated yet." in card.text


# -- environment read at import, in a fresh process -------------------------------------------------

def test_cli_in_a_fresh_process_reads_the_hf_environment(hub, layers, tmp_path):
    _publish(hub, layers)
    env = {k: v for k, v in os.environ.items() if not k.startswith("HF_")}
    env.update(HF_ENDPOINT=hub.url, HF_HOME=str(tmp_path / "hf-sub"), HF_HUB_DISABLE_TELEMETRY="1",
               NO_PROXY="127.0.0.1,localhost")
    code = "import sys; from hidecli.cli import main; sys.exit(main(sys.argv[1:]))"

    def hide(*args, **extra):
        return subprocess.run([sys.executable, "-c", code, *args], env={**env, **extra}, capture_output=True,
                              text=True, timeout=120, cwd=tmp_path)

    r = hide("zoo", "show", f"hf://{OWNER_REPO}@v2/planner.safetensors", "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["version"] == 2
    hub.requests.clear()
    r = hide("zoo", "show", f"hf://{OWNER_REPO}@v2/planner.safetensors", "--json", HF_HUB_OFFLINE="1")
    assert r.returncode == 0, r.stderr
    assert hub.requests == []
    assert r.stderr == ""
