"""Small worlds and models for the MAAC tests."""

import numpy as np

from benchmarks.small_world import SMALL_ENV_ID, SMALL_WORLD, collected  # noqa: F401  (the tests' small world)
from maac_sb3 import MAAC
from maac_sb3.common import ForagingVecEnv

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
