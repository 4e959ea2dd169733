"""The single-world gymnasium view (joint: every agent's observation and action in one array).

Observation ``Box((n_agents, obs_dim), float32)``; action ``MultiDiscrete([5] * n_agents)`` in ``discrete``
mode or ``Box((n_agents, 2))`` desired velocities in m/step in ``velocity`` mode. The reward is the team sum
of the per-agent rewards, which travel in ``info["agent_rewards"]``. It is the batched core with B = 1.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .config import SITE_RICHNESS_CAP, ForagingConfig, make_config
from .core import N_ACTIONS, ForagingWorld, world_info
from .rendering import render_view

RENDER_MODES = ("human", "rgb_array")


def draw_layout_seed(rng: np.random.Generator) -> int:
    """The next layout seed of a world's stream; every view draws layouts this way, so one seed gives one
    trajectory in all of them."""
    return int(rng.integers(0, 2**63 - 1))


def observation_space(config: ForagingConfig, layout) -> spaces.Box:
    bound = 4 * config.arena_half_size_m + config.max_speed_m_s
    if config.site_memory:  # the site's richness counts up to SITE_RICHNESS_CAP (a small arena's bound is less)
        bound = max(bound, float(SITE_RICHNESS_CAP))
    bound = np.float32(bound)
    return spaces.Box(-bound, bound, shape=(config.n_agents, layout.dim), dtype=np.float32)


def action_space(config: ForagingConfig) -> spaces.Space:
    if config.action_mode == "velocity":
        v = np.float32(config.max_speed_per_step_m)
        return spaces.Box(-v, v, shape=(config.n_agents, 2), dtype=np.float32)
    return spaces.MultiDiscrete([N_ACTIONS] * config.n_agents)


def check_render_mode(render_mode):
    if render_mode is not None and render_mode not in RENDER_MODES:
        raise ValueError(f"render_mode={render_mode!r} is not allowed: one of None, {', '.join(RENDER_MODES)}")
    return render_mode


class ForagingEnv(gym.Env):
    """One foraging world. Keyword arguments are ForagingConfig fields (see docs/environment.md)."""

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 30}

    def __init__(self, render_mode: str | None = None, render_size: int = 600, config: ForagingConfig | None = None,
                 **config_kwargs):
        self.config = make_config(base=config, **config_kwargs)
        self.render_mode = check_render_mode(render_mode)
        self.render_size = int(render_size)
        self.world = ForagingWorld(self.config, 1)
        self.layout = self.world.layout
        self.observation_space = observation_space(self.config, self.layout)
        self.action_space = action_space(self.config)
        self._window = None
        self._needs_reset = True

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        obs = self.world.reset([draw_layout_seed(self.np_random)])
        self._needs_reset = False
        info = world_info(self.world.state, 0, np.zeros(self.config.n_agents), self.config.metrics_interval)
        if self.render_mode == "human":
            self.render()
        return obs[0].copy(), info

    def step(self, action):
        if self._needs_reset:
            raise gym.error.ResetNeeded("call reset() before step() (and after an episode ends)")
        act = np.asarray(action)
        res = self.world.step(act.reshape(1, *act.shape) if act.ndim >= 1 else act)
        terminated, truncated = bool(res.terminated[0]), bool(res.truncated[0])
        self._needs_reset = terminated or truncated
        info = world_info(self.world.state, 0, res.rewards[0], self.config.metrics_interval)
        if self.render_mode == "human":
            self.render()
        return res.obs[0].copy(), float(res.rewards[0].sum()), terminated, truncated, info

    def render(self):
        if self.render_mode is None:
            gym.logger.warn('render() called without a render_mode; make the env with render_mode="rgb_array"')
        return render_view(self)

    def close(self):
        if self._window is not None:
            self._window.close()
            self._window = None
