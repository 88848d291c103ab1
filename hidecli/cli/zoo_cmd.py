"""Zoo commands: `hide zoo list|show|verify|add|push|pull` and `hide compose`. Each parses, calls one
library function in `hidecli.zoo`, and prints."""

from __future__ import annotations

import contextlib
import json
import warnings
from pathlib import Path
from typing import Annotated, Iterator, List, Optional

import typer
from rich.console import Console
from rich.markdown import Markdown
from rich.table import Table

from hidecli.cli.app import app, zoo_app
from hidecli.errors import HideError

_stdout = Console(highlight=False)
_stderr = Console(stderr=True, highlight=False)


def _help(text: str) -> str:
    """Help text: each paragraph on one line (the terminal wraps it), brackets shown, not taken as markup."""
    paras = [" ".join(line.strip() for line in p.splitlines()) for p in text.strip().split("\n\n")]
    return "\n\n".join(paras).replace("[", "\\[")


def _say(text: str) -> None:
    """One plain line (no markup, never wrapped: paths and references stay copyable)."""
    _stdout.print(text, markup=False, soft_wrap=True)

ZOO = Annotated[Optional[Path], typer.Option(
    "--zoo", help="Zoo folder to use instead of the shipped zoo/ ($HIDE_HOME/zoo).", show_default=False)]
REF_HELP = _help("A layer: a zoo name (ant, ant/planner, ant/planner@v2, ant/planner@v2-seed1), a path to a "
                 ".safetensors file, or hf://OWNER/REPO[@REVISION][/PATH].")


@contextlib.contextmanager
def _warnings_to_stderr() -> Iterator[None]:
    """Library warnings (e.g. an artifact in a newer minor format) as one `hide: warning:` line each."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            yield
        finally:
            for w in caught:
                _stderr.print(f"hide: warning: {w.message}", markup=False, soft_wrap=True)


def _success(meta) -> str:
    ev = meta.evaluation
    if not ev:
        return "—"
    if meta.trained_on in ev:
        return f"{100 * ev[meta.trained_on]['success_rate']:.0f} %"
    layout = sorted(ev)[0]
    return f"{100 * ev[layout]['success_rate']:.0f} % ({layout})"


@zoo_app.command("list", help=_help("""
    List the trained layers in the zoo: agent, layer, version, what it was trained on, steps, and the success
    rate on the layout it was trained on (else on its first evaluated layout). Details: `hide zoo show`.
"""))
def zoo_list(zoo: ZOO = None) -> None:
    from hidecli.zoo.refs import _zoo_dir
    from hidecli.zoo.zoo import list_zoo

    with _warnings_to_stderr():
        entries = list_zoo(zoo)
    if not entries:
        _say(f"The zoo ({_zoo_dir(zoo)}) holds no layers yet. Add one with `hide zoo add FILE` or "
             "`hide zoo pull hf://OWNER/REPO`.")
        return
    table = Table(title=f"zoo: {_zoo_dir(zoo)}")
    for col in ("agent", "layer", "version", "trained on", "steps", "success"):
        table.add_column(col, justify="right" if col == "steps" else "left")
    for e in entries:
        version = f"v{e.version}-seed{e.seed}" + ("*" if e.is_default else "")
        if e.meta is None:
            table.add_row(e.agent, e.kind, version, "[red]unreadable[/red]", "", "")
            continue
        m = e.meta
        table.add_row(m.agent, m.kind, version, m.trained_on, f"{m.steps:,}", _success(m))
    _stdout.print(table)
    _say("* = what a bare agent name (`ant`) resolves to; name others as AGENT/LAYER@VERSION, "
         "e.g. ant/planner@v1-seed0")


@zoo_app.command("show", help=_help("""
    Print a layer's whole card: interface, training, evaluation, software, checksum.
"""))
def zoo_show(ref: Annotated[str, typer.Argument(help=REF_HELP, show_default=False)],
             kind: Annotated[Optional[str], typer.Option(
                 "--kind", help="planner or controller, for a bare agent name (default: both).",
                 show_default=False)] = None,
             as_json: Annotated[bool, typer.Option("--json", help="Print the metadata as JSON instead.")] = False,
             zoo: ZOO = None) -> None:
    from hidecli.zoo.artifact import load_artifact
    from hidecli.zoo.card import card_body
    from hidecli.zoo.refs import _ZOO_RE

    m = _ZOO_RE.match(ref)
    kinds = [kind] if kind else (["planner", "controller"] if m and not m.group("kind") else [None])
    arts = []
    with _warnings_to_stderr():
        missing: list[HideError] = []
        for k in kinds:
            try:
                arts.append(load_artifact(ref, kind=k, zoo_dir=zoo))
            except HideError as e:
                if len(kinds) == 1 or "the zoo has no" not in str(e):
                    raise
                missing.append(e)
        if not arts:
            raise missing[0]
    if as_json:
        doc = [dict(a.meta.to_dict(), file=a.display, file_sha256=a.file_sha256) for a in arts]
        typer.echo(json.dumps(doc[0] if len(doc) == 1 else doc, indent=2, sort_keys=True))
        return
    for a in arts:
        _stdout.print(a.display, style="bold", markup=False, soft_wrap=True)
        if a.source is not None and a.source.hub is not None:
            _say(f"from the hub: {a.source.hub.repo_id} at commit {a.source.hub.commit}")
        _stdout.print(Markdown(card_body([a.meta], filenames=[a.path.name])))


@zoo_app.command("verify", help=_help("""
    Check every artifact in the zoo (format, fields, checksum, tensor shapes, file name) and every default
    marker. Exit code 1 when anything fails.
"""))
def zoo_verify(zoo: ZOO = None) -> None:
    from hidecli.zoo.refs import _zoo_dir
    from hidecli.zoo.zoo import verify_zoo

    with _warnings_to_stderr():
        results = verify_zoo(zoo)
    root = _zoo_dir(zoo)
    table = Table(title=f"verify: {root}")
    table.add_column("file")
    table.add_column("result")
    for r in results:
        try:
            shown = str(r.path.relative_to(root))
        except ValueError:
            shown = str(r.path)
        table.add_row(shown, ("[green]ok[/green] " if r.ok else "[red]FAIL[/red] ") + r.message.replace("[", r"\["))
    failed = [r for r in results if not r.ok]
    if results:
        _stdout.print(table)
    n_art = sum(1 for r in results if r.path.suffix == ".safetensors")
    _say(f"{n_art} artifacts checked, {len(failed)} problems")
    if failed:
        raise typer.Exit(1)


@zoo_app.command("add", help=_help("""
    Copy a verified artifact into the zoo as zoo/<agent>/<kind>/v<N>-seed<S>.safetensors (named by its own
    metadata).
"""))
def zoo_add(file: Annotated[Path, typer.Argument(help="An artifact file (e.g. from a training run).",
                                                 show_default=False)],
            zoo: ZOO = None) -> None:
    from hidecli.zoo.zoo import add_to_zoo

    with _warnings_to_stderr():
        dest, added = add_to_zoo(file, zoo)
    _say(f"{'added' if added else 'already in the zoo:'} {dest}")


@zoo_app.command("record-eval", help=_help("""
Write the results of `hide eval --json FILE` into the cards of the evaluated zoo layers (their
`evaluation` field, per layout: success rate, episodes, the protocol and the layer each was composed
with). The tensors and checksums do not change. Example: hide eval ball --seeds all --json ball.json,
then hide zoo record-eval ball.json.
"""))
def zoo_record_eval(results: Annotated[Path, typer.Argument(help="JSON written by hide eval --json.",
                                                              show_default=False)],
                    zoo: ZOO = None) -> None:
    from hidecli.zoo.record import record_evaluation

    for path in record_evaluation(results, zoo_dir=zoo):
        _say(f"recorded the evaluation in {path}")


@zoo_app.command("push", help=_help("""
    Upload layers with a generated model card (README.md) to the Hugging Face hub, in one commit. Needs HF_TOKEN
    (or `hf auth login`).
"""))
def zoo_push(refs: Annotated[List[str], typer.Argument(help=REF_HELP + " One planner and/or one controller.",
                                                       show_default=False)],
             repo: Annotated[str, typer.Option("--repo", help="Hub repository OWNER/REPO (created if missing).",
                                               show_default=False)],
             revision: Annotated[Optional[str], typer.Option(
                 "--revision", help="Branch to commit to (created if missing). Default: main.",
                 show_default=False)] = None,
             private: Annotated[bool, typer.Option("--private", help="Create the repository as private.")] = False,
             message: Annotated[Optional[str], typer.Option("--message", help="Commit message.",
                                                            show_default=False)] = None,
             zoo: ZOO = None) -> None:
    from hidecli.zoo.hub import push

    with _warnings_to_stderr():
        res = push(refs, repo, revision=revision, private=private, commit_message=message, zoo_dir=zoo)
    _say(f"pushed {', '.join(res.files)} to {res.repo_id}@{res.revision} (commit {res.commit})")
    if res.url:
        _say(res.url)


@zoo_app.command("pull", help=_help("""
    Download layers from the hub (through the Hugging Face cache), verify them and add them to the zoo.
"""))
def zoo_pull(ref: Annotated[str, typer.Argument(help=_help("hf://OWNER/REPO[@REVISION][/PATH]"),
                                                show_default=False)],
             to: Annotated[Optional[Path], typer.Option(
                 "--to", help="Zoo folder to put it in. Default: the shipped zoo/.", show_default=False)] = None,
             kind: Annotated[Optional[str], typer.Option(
                 "--kind", help="planner or controller (default: whichever the repository holds).",
                 show_default=False)] = None) -> None:
    from hidecli.zoo.hub import pull

    if kind not in (None, "planner", "controller"):
        raise HideError(f"--kind {kind!r}: expected planner or controller")
    with _warnings_to_stderr():
        results = pull(ref, to, kind=kind)
    for r in results:
        state = "pulled" if r.added else "already in the zoo:"
        _say(f"{state} {r.path} (from {r.hub.repo_id} commit {r.hub.commit})")


@app.command("compose", help=_help("""
    Check that a planner and a controller fit (subgoal dimension and units, map dimension, horizon H) and write
    a composed agent: a small JSON manifest naming both layers by reference and checksum. The controller's agent
    decides the environments it runs in. Exit code 2 when they do not fit.
"""))
def compose_cmd(planner: Annotated[str, typer.Option("--planner", help="The planning layer. " + REF_HELP,
                                                     show_default=False)],
                controller: Annotated[str, typer.Option("--controller", help="The control layer. " + REF_HELP,
                                                        show_default=False)],
                out: Annotated[Optional[Path], typer.Option(
                    "--out", help="Manifest to write. Default: composed/<planner>+<controller>.json.",
                    show_default=False)] = None,
                zoo: ZOO = None) -> None:
    from hidecli.zoo.compose import compose_to_file

    with _warnings_to_stderr():
        agent = compose_to_file(planner, controller, out, zoo_dir=zoo)
    p, c = agent.planner.meta, agent.controller.meta
    _say(f"composed {p.agent} planner v{p.version} + {c.agent} controller v{c.version} -> "
         f"{agent.manifest_path} (runs in {agent.env_id}, H={agent.horizon})")
