"""Test-wide set-up: headless rendering is chosen before anything imports mujoco."""

import os

os.environ.setdefault("MUJOCO_GL", "osmesa")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

import hidecli  # noqa: E402,F401  (registers the environments with the chosen GL backend)


import pytest  # noqa: E402
import torch  # noqa: E402


@pytest.fixture(autouse=True)
def _one_torch_thread():
    """Small updates and the planner's fast paths are many small ops: on a shared 2-core machine they run
    far faster (up to 10x) on one thread. Restored after each test."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)
