"""Small worlds and models for the MAAC tests."""

import numpy as np

from maac_sb3 import MAAC
from maac_sb3.common import ForagingVecEnv

# 3 agents, 40 resources in a 3 m x 3 m arena, 50-step episodes: cheap, and learnable in a minute
SMALL_WORLD = dict(n_agents=3, n_resources=40, arena_half_size_m=1.5, layout="random", max_steps=50)
SMALL_ENV_ID = "ForagingRandom-v0"
# update every vector step on small batches: many rounds for little data
FAST_UPDATES = dict(buffer_size=20_000, batch_size=64, learning_starts=64, steps_per_update=None, gradient_steps=1,
                    train_freq=1, tau=0.01)


def small_env(n_envs: int = 4, seed: int | None = 0, **kw) -> ForagingVecEnv:
    return ForagingVecEnv(n_envs, SMALL_ENV_ID, seed=seed, **{**SMALL_WORLD, **kw})


def small_model(n_envs: int = 4, seed: int = 0, env=None, **kw) -> MAAC:
    kwargs = {**FAST_UPDATES, "policy_kwargs": dict(pi_hidden_dim=32, critic_hidden_dim=32), **kw}
    return MAAC("MlpPolicy", env if env is not None else small_env(n_envs, seed), seed=seed, **kwargs)


def fill_buffer(model: MAAC, steps: int = 40) -> None:
    """Random transitions into the model's buffer, without training."""
    env = model.get_env()
    obs = env.reset()
    rng = np.random.default_rng(0)
    for _ in range(steps):
        actions = rng.integers(0, model.n_actions, (env.num_envs, model.n_agents))
        next_obs, rewards, dones, infos = env.step(actions)
        model.replay_buffer.add(obs, next_obs, actions, rewards, dones, infos)
        obs = next_obs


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
