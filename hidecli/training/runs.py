"""A training run is a folder; this module reads and writes it.

    RUN/
      config.json          {"mode", "config" (the mode's dataclass), "command" (reproduces the run), "argv", "versions"}
      log.txt              what happened, one line each (start, resumes and whether the replay was restored, stops)
      progress.csv         one row per training episode; `eval_success` on the evaluation rows
      tb/                  TensorBoard events (only when `tensorboard` is importable)
      checkpoints/
        latest.json        {"name": "ep0000300"}: the newest complete checkpoint (written last, atomically)
        ep0000300/         state.safetensors (networks, targets, optimisers, torch RNG),
                           state.json (counters, config, RNG states of python/numpy/run/envs, optimiser
                           hyper-parameters), replay.safetensors (only with --save-replay)
      best/                the layers at the best continuous evaluation, as zoo artifacts:
                           controller.safetensors, planner.safetensors (planner modes), best.json
      final/               the layers when the step budget is used up (same files)

Checkpoints: written at every evaluation, every `checkpoint_minutes`, on SIGINT/SIGTERM and at the end;
each into a new folder, then `latest.json` is replaced atomically, then older folders are removed (the
last two are kept). A run killed at any moment therefore has a complete checkpoint and loses at most
the work since it. Resume (`hide train resume RUN`) rebuilds everything from `config.json`, loads the
latest checkpoint, truncates `progress.csv` to the checkpointed episode and continues; with the replay
buffers saved it continues exactly as the uninterrupted run would have (on CPU, same thread count).
Nothing is pickled: tensors go to safetensors, everything else to JSON.
"""

from __future__ import annotations

import csv
import io
import json
import os
import shlex
import shutil
import time
from dataclasses import fields
from pathlib import Path
from typing import Any

import torch

from hidecli.errors import HideError
from hidecli.fileio import atomic_write_bytes, atomic_write_text
from hidecli.training.config import TrainConfig, config_from_dict

KEEP_CHECKPOINTS = 2


def _save_tensors(path: Path, tensors: dict[str, torch.Tensor]) -> None:
    import safetensors.torch

    clean = {k: v.detach().cpu().contiguous() for k, v in tensors.items()}
    atomic_write_bytes(path, safetensors.torch.save(clean))


def _load_tensors(path: Path) -> dict[str, torch.Tensor]:
    import safetensors.torch

    try:
        return safetensors.torch.load(path.read_bytes())
    except FileNotFoundError:
        raise HideError(f"{path}: missing") from None
    except Exception as e:
        raise HideError(f"{path}: unreadable checkpoint ({str(e).splitlines()[0]})") from None


def command_line(cfg: TrainConfig, out: str | os.PathLike | None = None) -> str:
    """The `hide train` command that reproduces `cfg` from scratch (every option spelled out)."""
    parts = ["hide", "train", cfg.mode]
    for f in fields(cfg):
        v = getattr(cfg, f.name)
        opt = "--" + f.name.replace("_", "-")
        if isinstance(v, bool):  # the CLI's flags: --x for a False default, --x/--no-x for a True one
            if v != f.default:
                parts.append(opt if v else "--no-" + f.name.replace("_", "-"))
        else:
            parts += [opt, str(v)]
    if out is not None:
        parts += ["--out", str(out)]
    return shlex.join(parts)


class Run:
    """A run folder (see the module docstring)."""

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        self._header: list[str] | None = None
        self._tb = None
        self._tb_tried = False
        self._tb_purge_step: int | None = None

    # ------------------------------------------------------------------ creating / opening
    @classmethod
    def create(cls, path: str | os.PathLike, cfg: TrainConfig, argv: list[str] | None = None,
               overwrite: bool = False) -> "Run":
        p = Path(path)
        if (p / "config.json").exists() and not overwrite:
            raise HideError(f"{p}: already holds a run (continue it with `hide train resume {p}`, or choose "
                            "another --out)")
        if p.exists() and not p.is_dir():
            raise HideError(f"{p}: exists and is not a folder")
        p.mkdir(parents=True, exist_ok=True)
        if overwrite:
            for sub in ("checkpoints", "best", "final", "tb"):
                shutil.rmtree(p / sub, ignore_errors=True)
            for f in ("progress.csv", "log.txt"):
                (p / f).unlink(missing_ok=True)
        from hidecli.zoo.artifact import software_versions

        doc = {"mode": cfg.mode, "config": cfg.to_dict(), "command": command_line(cfg, p),
               "argv": list(argv) if argv else None, "versions": software_versions()}
        atomic_write_text(p / "config.json", json.dumps(doc, indent=2) + "\n")
        return cls(p)

    @classmethod
    def open(cls, path: str | os.PathLike) -> "Run":
        p = Path(path)
        if not (p / "config.json").is_file():
            raise HideError(f"{p}: not a training run (no config.json)")
        return cls(p)

    def read_config(self) -> tuple[str, TrainConfig]:
        try:
            doc = json.loads((self.path / "config.json").read_text(encoding="utf-8"))
            return doc["mode"], config_from_dict(doc["mode"], doc["config"])
        except (json.JSONDecodeError, KeyError, TypeError) as e:
            raise HideError(f"{self.path / 'config.json'}: unreadable run configuration ({e})") from None

    def update_config(self, cfg: TrainConfig) -> None:
        """Rewrite the stored configuration (e.g. a new step budget given on resume)."""
        doc = json.loads((self.path / "config.json").read_text(encoding="utf-8"))
        doc["config"] = cfg.to_dict()
        doc["command"] = command_line(cfg, self.path)
        atomic_write_text(self.path / "config.json", json.dumps(doc, indent=2) + "\n")

    @property
    def command(self) -> str:
        doc = json.loads((self.path / "config.json").read_text(encoding="utf-8"))
        return doc.get("command", "")

    # ------------------------------------------------------------------ log and progress
    def log(self, message: str) -> None:
        stamp = time.strftime("%Y-%m-%d %H:%M:%S")
        with open(self.path / "log.txt", "a", encoding="utf-8") as f:
            f.write(f"{stamp} {message}\n")

    def _progress_path(self) -> Path:
        return self.path / "progress.csv"

    def append_progress(self, row: dict[str, Any]) -> None:
        p = self._progress_path()
        if self._header is None and p.exists():
            with open(p, encoding="utf-8", newline="") as f:
                self._header = next(csv.reader(f), None)
        header = self._header or []
        new = [k for k in row if k not in header]
        if new or not p.exists():
            header = header + new
            self._rewrite_progress(header, self._read_rows() if p.exists() else [])
        with open(p, "a", encoding="utf-8", newline="") as f:
            csv.DictWriter(f, fieldnames=header, restval="").writerow(row)
        self._tensorboard(row)

    def _read_rows(self) -> list[dict[str, str]]:
        with open(self._progress_path(), encoding="utf-8", newline="") as f:
            return list(csv.DictReader(f))

    def read_progress(self) -> list[dict[str, str]]:
        return self._read_rows() if self._progress_path().exists() else []

    def truncate_progress(self, episodes: int) -> None:
        """Drop the rows after episode `episodes` (work lost since the checkpoint a resume starts from)."""
        p = self._progress_path()
        if not p.exists():
            return
        rows = [r for r in self._read_rows() if int(r["episode"]) <= episodes]
        with open(p, encoding="utf-8", newline="") as f:
            header = next(csv.reader(f), [])
        self._rewrite_progress(header, rows)

    def _rewrite_progress(self, header: list[str], rows: list[dict[str, str]]) -> None:
        """Replace progress.csv atomically with `rows` under `header`."""
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=header, restval="")
        w.writeheader()
        w.writerows(rows)
        atomic_write_text(self._progress_path(), buf.getvalue())
        self._header = header

    def resume_events_after(self, steps: int) -> None:
        """A resumed run continues after ``steps``: TensorBoard hides the events the interrupted run
        wrote later than that (its ``purge_step``), as :meth:`truncate_progress` drops those rows."""
        self._tb_purge_step = int(steps) + 1

    def _tensorboard(self, row: dict[str, Any]) -> None:
        """Every numeric column of a progress row as a scalar at its step, under ``tb/``."""
        if not self._tb_tried:
            self._tb_tried = True
            try:
                from torch.utils.tensorboard import SummaryWriter
            except ImportError:  # tensorboard is optional
                self._tb = None
            else:
                self._tb = SummaryWriter(str(self.path / "tb"), purge_step=self._tb_purge_step)
        if self._tb is not None:
            step = int(row.get("steps", 0))
            for k, v in row.items():
                if isinstance(v, (int, float)) and not isinstance(v, bool) and k != "steps":
                    self._tb.add_scalar(k, v, step)

    def flush_events(self) -> None:
        if self._tb is not None:
            self._tb.flush()

    def close(self) -> None:
        """Flush and close the TensorBoard writer (the run folder itself needs no closing)."""
        if self._tb is not None:
            self._tb.close()
            self._tb = None
            self._tb_tried = False

    # ------------------------------------------------------------------ checkpoints
    def _ckpt_dir(self) -> Path:
        return self.path / "checkpoints"

    def last_checkpoint_name(self) -> str | None:
        p = self._ckpt_dir() / "latest.json"
        if not p.exists():
            return None
        try:
            return json.loads(p.read_text(encoding="utf-8"))["name"]
        except (json.JSONDecodeError, KeyError):
            raise HideError(f"{p}: unreadable") from None

    def save_checkpoint(self, lv) -> Path:
        from hidecli.training.hierarchy import levels_state

        self.flush_events()  # events up to the checkpoint survive a kill, as progress.csv does
        tensors, meta, replay = levels_state(lv, with_replay=lv.cfg.save_replay)
        meta.update(mode=lv.cfg.mode, config=lv.cfg.to_dict(), saved=time.strftime("%Y-%m-%dT%H:%M:%S"))
        name = f"ep{lv.counters.episodes:07d}"
        d = self._ckpt_dir() / name
        if d.exists():
            shutil.rmtree(d)
        d.mkdir(parents=True)
        _save_tensors(d / "state.safetensors", tensors)
        if replay is not None:
            _save_tensors(d / "replay.safetensors", replay)
        atomic_write_text(d / "state.json", json.dumps(meta) + "\n")
        atomic_write_text(self._ckpt_dir() / "latest.json", json.dumps({"name": name}) + "\n")
        old = sorted(p for p in self._ckpt_dir().iterdir() if p.is_dir() and p.name.startswith("ep"))
        for p in old[:-KEEP_CHECKPOINTS]:
            if p.name != name:
                shutil.rmtree(p, ignore_errors=True)
        return d

    def load_checkpoint(self):
        """(tensors, meta, replay tensors or None) of the latest checkpoint, or None when there is none."""
        name = self.last_checkpoint_name()
        if name is None:
            return None
        d = self._ckpt_dir() / name
        tensors = _load_tensors(d / "state.safetensors")
        try:
            meta = json.loads((d / "state.json").read_text(encoding="utf-8"))
        except (FileNotFoundError, json.JSONDecodeError) as e:
            raise HideError(f"{d / 'state.json'}: unreadable checkpoint ({e})") from None
        replay = _load_tensors(d / "replay.safetensors") if (d / "replay.safetensors").exists() else None
        return tensors, meta, replay

    # ------------------------------------------------------------------ layers (zoo artifacts)
    def save_best(self, lv) -> None:
        self._save_layers(lv, self.path / "best")

    def save_final(self, lv) -> None:
        self._save_layers(lv, self.path / "final")

    def _save_layers(self, lv, folder: Path) -> None:
        from hidecli.training.export import layer_artifacts

        folder.mkdir(parents=True, exist_ok=True)
        for kind, (tensors, meta) in layer_artifacts(lv, self.command).items():
            from hidecli.zoo.artifact import save_artifact

            save_artifact(folder / f"{kind}.safetensors", tensors, meta)
        c = lv.counters
        atomic_write_text(folder / f"{folder.name}.json", json.dumps(
            {"episode": c.episodes, "steps": c.steps, "wall_s": round(c.wall_s, 1),
             "eval_success": c.last_eval, "best_eval": c.best_eval, "best_episode": c.best_episode}, indent=2) + "\n")


def open_run_config(path: str | os.PathLike) -> tuple[Run, TrainConfig]:
    run = Run.open(path)
    _, cfg = run.read_config()
    return run, cfg


def load_controller(ref: str | os.PathLike):
    """A `Controller` from a training run folder (its best, else final, layer), an artifact file or a zoo
    reference (`ball`, `ball/controller@v1`)."""
    from hidecli.control.artifact import controller_from_artifact
    from hidecli.zoo.artifact import load_artifact

    p = Path(ref)
    if p.is_dir() and (p / "config.json").is_file():
        for sub in ("best", "final"):
            f = p / sub / "controller.safetensors"
            if f.is_file():
                return controller_from_artifact(load_artifact(f, kind="controller"))
        raise HideError(f"{p}: this run has no controller layer yet (no best/ or final/controller.safetensors)")
    return controller_from_artifact(load_artifact(str(ref) if not isinstance(ref, Path) else ref, kind="controller"))


__all__ = ["Run", "command_line", "load_controller", "open_run_config"]
