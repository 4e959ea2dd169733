"""The physical ceiling (maac_sb3/common/ceiling.py) on hand-computable cases, and no controller beats it."""

import numpy as np
import pytest

from maac_sb3.common.ceiling import ceiling, trip_steps
from mpe_foraging import make_config


def one_agent(**kw):
    # deposit boundary 0.5 + 0.085 = 0.585 m; pick-up reach 0.085 + 0.015 = 0.1 m; start gap 0.05 m
    return make_config(n_agents=1, max_speed_per_step_m=0.2, **kw)


def test_ceiling_trip_steps_by_hand():
    cfg = one_agent()
    # one-way distances 1.0 - 0.685 = 0.315 m -> 2 legs of ceil(0.315 / 0.2) = 2 steps = 4 steps;
    # 2.685 - 0.685 = 2.0 m -> exactly 10 steps a leg = 20; a resource inside reach of the boundary: 2 steps
    xy = np.array([[1.0, 0.0], [0.0, 2.685], [0.6, 0.0]])
    np.testing.assert_array_equal(trip_steps(cfg, xy), [4, 20, 2])


def test_ceiling_one_agent_two_resources_on_a_line():
    cfg = one_agent()
    xy = np.array([[1.0, 0.0], [2.685, 0.0]])  # trips of 4 and 20 steps; budget T + ceil(0.05/0.2) = T + 1
    np.testing.assert_array_equal(ceiling(cfg, xy, [2, 3, 4, 22, 23, 24, 1000]), [0, 1, 1, 1, 2, 2, 2])


def test_ceiling_batches_layouts_and_scales_with_agents():
    cfg = make_config(n_agents=3, max_speed_per_step_m=0.2)
    xy = np.stack([np.array([[1.0, 0.0]] * 5), np.array([[2.685, 0.0]] * 5)])  # 4-step and 20-step trips
    # 3 agents: budget 3 (T + 1); T = 7 -> 24 agent-steps -> six 4-step trips, but only five resources
    np.testing.assert_array_equal(ceiling(cfg, xy, [3, 7, 100]), [[3, 5, 5], [0, 1, 5]])


@pytest.mark.parametrize("algo", ["ddsa", "cpfa", "random", "maac"])
def test_ceiling_is_never_exceeded(algo):
    from maac_sb3.common import ForagingVecEnv
    from maac_sb3.common.evaluation import run_episodes
    from maac_sb3.scripted import CPFA, DDSA
    from tests.maac.helpers import small_model

    seeds = np.arange(6)
    if algo in ("ddsa", "cpfa"):
        env = ForagingVecEnv(6, "ForagingClustered-v0", action_mode="velocity", max_steps=300)
        model = DDSA(env) if algo == "ddsa" else CPFA(env, seed=0)
    else:
        env = ForagingVecEnv(6, "ForagingClustered-v0", max_steps=300)
        model = small_model(env=env) if algo == "maac" else _Random(env)
    res = run_episodes(model, seeds, env=env, deterministic=False)
    assert np.all(res.collected_at <= res.ceiling_at), (res.collected_at, res.ceiling_at)
    assert np.all(np.diff(res.ceiling_at, axis=1) >= 0)


class _Random:
    def __init__(self, env):
        self.space, self.rng = env.action_space, np.random.default_rng(0)

    def predict(self, obs, state=None, episode_start=None, deterministic=False):
        return self.rng.integers(0, 5, (len(obs), len(self.space.nvec))), None
