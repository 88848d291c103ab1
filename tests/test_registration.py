import gymnasium as gym
import numpy as np
import pytest

import hidecli  # noqa: F401
from hidecli.envs.registration import ENV_IDS


@pytest.mark.parametrize("env_id", sorted(ENV_IDS.values()))
def test_every_agent_is_registered_on_import(env_id):
    assert env_id in gym.registry


def test_reacher_obstacle_variant_blocks_colliding_configurations():
    plain = gym.make("hide/Reacher3D-v0").unwrapped
    boxed = gym.make("hide/Reacher3DObstacle-v0").unwrapped
    m_plain = plain.reset(seed=0)[0]["map"][0]
    m_boxed = boxed.reset(seed=0)[0]["map"][0]
    assert m_plain.shape == m_boxed.shape == (12, 12, 12)
    # the obstacle only ever removes free cells, and removes some
    assert np.all(m_boxed <= m_plain)
    assert (m_boxed == 0).sum() > (m_plain == 0).sum()
