"""The small world of the MAAC tests and of benchmarks/maac_update.py's learning check.

3 agents, 40 resources in a 3 m x 3 m arena, 50-step episodes: cheap, and learnable in a minute. The tests
import it from here (tests/maac/helpers.py), so a benchmark never imports the tests.
"""

from __future__ import annotations

import numpy as np

from maac_sb3.common.vec_env import ForagingVecEnv

SMALL_WORLD = dict(n_agents=3, n_resources=40, arena_half_size_m=1.5, layout="random", max_steps=50)
SMALL_ENV_ID = "ForagingRandom-v0"


def collected(policy, seeds, n_steps: int = 50, **world) -> np.ndarray:
    """Resources collected per episode by ``policy(obs) -> actions`` on the small world, one env per seed."""
    env = ForagingVecEnv(len(seeds), SMALL_ENV_ID, **{**SMALL_WORLD, "max_steps": n_steps, **world})
    env.seed(int(seeds[0]))
    obs = env.reset()
    out = np.full(len(seeds), np.nan)
    for _ in range(n_steps):
        obs, _, dones, infos = env.step(policy(obs))
        for i in np.flatnonzero(dones):
            if np.isnan(out[i]):
                out[i] = infos[i]["collected"]
    return out
