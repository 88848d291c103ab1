"""Seeding once at the top, and random states that survive a checkpoint without pickle.

`seed_everything(seed)` seeds Python's `random`, NumPy's legacy global state and torch, and returns the
`numpy.random.Generator` the training loop draws every decision from (exploration noise, subgoal tests,
HER indices, replay sampling). Environments draw only from their own `np_random`, seeded by the first
`reset(seed=...)`.

`capture_rng_state` / `restore_rng_state` turn all of these into JSON-able data plus one uint8 tensor
(torch's CPU generator state), which is what a checkpoint stores: `bit_generator.state` is a dict of
ints, Python's `random.getstate()` a tuple of ints.
"""

from __future__ import annotations

import random
from typing import Any

import numpy as np
import torch


def seed_everything(seed: int) -> np.random.Generator:
    """Seed python, numpy (legacy global) and torch; return the run's numpy Generator."""
    seed = int(seed)
    random.seed(seed)
    np.random.seed(seed % (2**32))
    torch.manual_seed(seed)
    return np.random.default_rng(seed)


def generator_state(rng: np.random.Generator) -> dict[str, Any]:
    """The JSON-able state of a numpy Generator (its bit generator's state dict)."""
    return _jsonable(rng.bit_generator.state)


def set_generator_state(rng: np.random.Generator, state: dict[str, Any]) -> None:
    rng.bit_generator.state = state


def capture_rng_state(rng: np.random.Generator | None = None, env=None) -> tuple[dict[str, Any], torch.Tensor]:
    """(JSON-able states of python, numpy global, the run's Generator and the env's np_random;
    torch's CPU RNG state as a uint8 tensor)."""
    version, internal, gauss = random.getstate()
    np_legacy = np.random.get_state()
    state: dict[str, Any] = {
        "python": [version, list(internal), gauss],
        "numpy_legacy": [np_legacy[0], np_legacy[1].tolist(), int(np_legacy[2]), int(np_legacy[3]),
                         float(np_legacy[4])],
    }
    if rng is not None:
        state["generator"] = generator_state(rng)
    if env is not None:
        state["env"] = generator_state(env.unwrapped.np_random)
    return state, torch.get_rng_state().clone()


def restore_rng_state(state: dict[str, Any], torch_state: torch.Tensor | None,
                      rng: np.random.Generator | None = None, env=None) -> None:
    """Inverse of `capture_rng_state` (restores whatever parts are present)."""
    if "python" in state:
        v, internal, gauss = state["python"]
        random.setstate((v, tuple(internal), gauss))
    if "numpy_legacy" in state:
        name, keys, pos, has_gauss, cached = state["numpy_legacy"]
        np.random.set_state((name, np.asarray(keys, dtype=np.uint32), pos, has_gauss, cached))
    if rng is not None and "generator" in state:
        set_generator_state(rng, state["generator"])
    if env is not None and "env" in state:
        u = env.unwrapped
        # touching np_random creates it when the env was never reset; then we overwrite its state
        set_generator_state(u.np_random, state["env"])
    if torch_state is not None:
        torch.set_rng_state(torch_state.to(torch.uint8))


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.floating):
        return float(x)
    return x
