"""`hide render` and the top-down pictures: headless (MUJOCO_GL=osmesa on CPU, egl on a GPU)."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from hidecli.cli import main
from hidecli.envs.ant import AntMazeEnv
from hidecli.envs.ball import BallMazeEnv
from hidecli.envs.video import record, write_png
from hidecli.errors import EnvError


@pytest.fixture(scope="module")
def ball():
    e = BallMazeEnv("complex-training", render_mode="rgb_array", render_width=96, render_height=96)
    try:
        e.reset(seed=0)
        e.render()
    except EnvError as err:  # no OpenGL backend on this machine
        e.close()
        pytest.skip(str(err))
    yield e
    e.close()


def test_render_cli_writes_png_and_mp4(tmp_path, ball):
    mp4, png = tmp_path / "run.mp4", tmp_path / "last.png"
    rc = main(["render", "--agent", "ball", "--layout", "complex-training", "--out", str(mp4), "--png", str(png),
               "--steps", "6", "--seed", "1", "--size", "64"])
    assert rc == 0
    img = Image.open(png)
    assert img.format == "PNG" and img.size == (64, 64) and img.mode == "RGB"
    head = mp4.read_bytes()[:12]
    assert head[4:8] == b"ftyp"
    import imageio_ffmpeg

    nframes, _ = imageio_ffmpeg.count_frames_and_secs(str(mp4))
    assert nframes == 7  # the start and one frame per step
    assert not list(tmp_path.glob(".*.tmp"))


def test_render_cli_png_alone_and_errors(tmp_path, ball, capsys):
    png = tmp_path / "start.png"
    assert main(["render", "--agent", "ant", "--png", str(png), "--size", "64"]) == 0
    assert Image.open(png).size == (64, 64)
    assert main(["render", "--agent", "ant"]) == 2
    assert main(["render", "--agent", "ant", "--layout", "arm-maze", "--png", str(png)]) == 2
    err = capsys.readouterr().err
    assert "hide: error: ant needs a 2-D maze layout; arm-maze is a 2-D arm layout" in err


def test_render_image_shows_the_goal_marker(ball):
    ball.reset(seed=0)
    img = ball.render()
    assert img.shape == (96, 96, 3) and img.dtype == np.uint8
    r, g, b = (img[..., k].astype(int) for k in range(3))
    green = (g > r + 60) & (g > b + 60)
    ys, xs = np.nonzero(green)
    assert len(xs) > 0
    # the goal (2, 6) lies right of the centre and in the upper half of the picture (image up = +y)
    assert xs.mean() > 48 and ys.mean() < 48


def test_rendering_does_not_change_the_trajectory(ball):
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (15, 2)).astype(np.float32)
    plain = BallMazeEnv("complex-training")
    plain.reset(seed=4)
    ball.reset(seed=4)
    for a in actions:
        o1 = plain.step(a)[0]["observation"]
        ball.render()
        o2 = ball.step(a)[0]["observation"]
        assert np.array_equal(o1, o2)


def test_record_policy_hook_and_subgoal(tmp_path, ball):
    seen = []

    def policy(obs):
        seen.append(obs["achieved_goal"].copy())
        return np.array([0.0, -1.0], np.float32), np.array([-6.0, 0.0])

    res = record(ball, steps=4, seed=0, policy=policy, png=tmp_path / "p.png")
    assert res.steps == 4 and len(seen) == 4 and np.array_equal(ball.subgoal, [-6.0, 0.0])
    assert (tmp_path / "p.png").exists()


def test_ant_render_and_write_png(tmp_path, ball):
    e = AntMazeEnv("simple-training", render_mode="rgb_array", render_width=80, render_height=64)
    e.reset(seed=0)
    img = e.render()
    assert img.shape == (64, 80, 3)
    write_png(tmp_path / "a.png", img)
    assert Image.open(tmp_path / "a.png").size == (80, 64)
    e.close()
