"""Pictures and videos of an environment from its fixed top-down camera (`hide render`).

`record` runs one episode with a policy (a random one when none is given) and writes an mp4 and/or a
PNG. A trained agent plugs in through `policy`: a callable `policy(obs) -> action`, or `-> (action,
subgoal)` where `subgoal` is an absolute world position drawn as the subgoal marker (None hides it).
Headless rendering needs an OpenGL backend: MUJOCO_GL=egl on a GPU, MUJOCO_GL=osmesa on CPU (Debian/
Ubuntu package `libosmesa6`).
"""

from __future__ import annotations

import contextlib
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from hidecli.errors import HideError
from hidecli.fileio import atomic_path

Policy = Callable[[dict], Any]


def write_png(path: "str | os.PathLike", frame: np.ndarray) -> Path:
    """Write one RGB frame (H, W, 3) uint8 as a PNG, atomically."""
    from PIL import Image

    path = Path(path)
    with atomic_path(path) as tmp:
        Image.fromarray(np.asarray(frame, dtype=np.uint8)).save(tmp, format="PNG")
    return path


class Mp4Writer:
    """Stream RGB frames into an H.264 mp4 (imageio-ffmpeg's bundled ffmpeg); the file appears, complete,
    only when the writer is closed without an error (atomic)."""

    def __init__(self, path: "str | os.PathLike", fps: float):
        self.path = Path(path)
        self.fps = float(fps)
        self.frames = 0
        self._ctx = None
        self._writer = None

    def __enter__(self) -> "Mp4Writer":
        self._ctx = atomic_path(self.path)
        self._tmp = self._ctx.__enter__()
        return self

    def append(self, frame: np.ndarray) -> None:
        frame = np.ascontiguousarray(frame, dtype=np.uint8)
        if self._writer is None:
            import imageio_ffmpeg

            h, w = frame.shape[:2]
            self._size = (w, h)
            self._writer = imageio_ffmpeg.write_frames(
                str(self._tmp), (w, h), fps=self.fps, codec="libx264", pix_fmt_in="rgb24", pix_fmt_out="yuv420p",
                macro_block_size=16, output_params=["-f", "mp4"], ffmpeg_log_level="error")
            self._writer.send(None)
        elif (frame.shape[1], frame.shape[0]) != self._size:
            raise HideError(f"{self.path}: frame size {frame.shape[1]}x{frame.shape[0]} differs from the first "
                            f"frame's {self._size[0]}x{self._size[1]}")
        self._writer.send(frame)
        self.frames += 1

    def __exit__(self, exc_type, exc, tb):
        try:
            if self._writer is not None:
                self._writer.close()
        except BaseException as e:  # ffmpeg failed: drop the temporary file
            self._ctx.__exit__(type(e), e, None)
            raise
        if exc_type is None and self.frames == 0:
            err = HideError(f"{self.path}: no frames to write")
            self._ctx.__exit__(HideError, err, None)
            raise err
        return self._ctx.__exit__(exc_type, exc, tb)


def write_mp4(path: "str | os.PathLike", frames: Sequence[np.ndarray], fps: float) -> Path:
    """Write RGB frames as an mp4, atomically."""
    with Mp4Writer(path, fps) as w:
        for f in frames:
            w.append(f)
    return Path(path)


@dataclass
class RecordResult:
    steps: int
    frames: int
    success: bool
    episode_return: float
    mp4: Path | None
    png: Path | None
    layout: str


def record(env, *, steps: int | None = None, seed: int | None = 0, policy: Policy | None = None,
           out: "str | os.PathLike | None" = None, png: "str | os.PathLike | None" = None,
           fps: float | None = None, width: int | None = None, height: int | None = None,
           stop_at_end: bool = True, options: dict | None = None) -> RecordResult:
    """Run one episode of `env` (a hide environment, wrapped or not) and write what was asked.

    steps: env steps to run (default: the layout's episode length; 0 = just the start picture).
    policy: `policy(obs) -> action` or `-> (action, subgoal_world_or_None)`; None = uniform random actions
    drawn from `env.action_space` seeded with `seed`. out: mp4 path (one frame per env step, plus the
    start). png: path of one PNG, the last frame rendered. stop_at_end: stop when the episode terminates
    or truncates.
    """
    base = getattr(env, "unwrapped", env)
    if out is None and png is None:
        raise HideError("render: nothing to write (give an mp4 path, a PNG path or both)")
    obs, info = env.reset(seed=seed, options=options)
    if steps is None:
        steps = int(base.layout.max_steps)
    if steps < 0:
        raise HideError(f"render: steps must be >= 0, not {steps}")
    if policy is None:
        env.action_space.seed(seed)
    fps = fps or base.metadata.get("render_fps", 10)
    with contextlib.ExitStack() as stack:
        video = stack.enter_context(Mp4Writer(out, fps)) if out is not None else None
        frame = base.render_frame(width, height)
        if video is not None:
            video.append(frame)
        total, success, n = 0.0, bool(info.get("is_success", False)), 0
        for n in range(1, steps + 1):
            if policy is None:
                action = env.action_space.sample()
            else:
                res = policy(obs)
                if isinstance(res, tuple):
                    action, subgoal = res
                    base.set_subgoal(subgoal)
                else:
                    action = res
            obs, reward, terminated, truncated, info = env.step(action)
            total += float(reward)
            success = success or bool(info.get("is_success", False))
            frame = base.render_frame(width, height)
            if video is not None:
                video.append(frame)
            if stop_at_end and (terminated or truncated):
                break
        nframes = video.frames if video is not None else 1
    png_path = write_png(png, frame) if png is not None else None
    mp4_path = Path(out) if out is not None else None
    return RecordResult(n, nframes, success, total, mp4_path, png_path, base.layout.name)
