"""Test-wide set-up: headless rendering is chosen before anything imports mujoco."""

import os

os.environ.setdefault("MUJOCO_GL", "osmesa")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

import hidecli  # noqa: E402,F401  (registers the environments with the chosen GL backend)
