"""The PettingZoo ``ParallelEnv`` view: agents ``agent_0`` ... ``agent_{N-1}``, each with its own row of the
joint observation, a ``Discrete(5)`` (or velocity ``Box(2)``) action and its own reward."""

from __future__ import annotations

import functools

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv

from .config import ForagingConfig, make_config
from .core import N_ACTIONS, ForagingWorld, world_info
from .gym_env import check_render_mode, draw_layout_seed, observation_space
from .rendering import render_view


class ForagingParallelEnv(ParallelEnv):
    metadata = {"name": "mpe_foraging_v0", "render_modes": ["human", "rgb_array"], "is_parallelizable": True,
                "render_fps": 30}

    def __init__(self, render_mode: str | None = None, render_size: int = 600, config: ForagingConfig | None = None,
                 **config_kwargs):
        self.config = make_config(base=config, **config_kwargs)
        self.render_mode = check_render_mode(render_mode)
        self.render_size = int(render_size)
        self.world = ForagingWorld(self.config, 1)
        self.possible_agents = [f"agent_{i}" for i in range(self.config.n_agents)]
        self.agents: list[str] = []
        joint = observation_space(self.config, self.world.layout)
        self._obs_space = spaces.Box(joint.low[0], joint.high[0], dtype=np.float32)
        if self.config.action_mode == "velocity":
            v = np.float32(self.config.max_speed_per_step_m)
            self._act_space = spaces.Box(-v, v, shape=(2,), dtype=np.float32)
        else:
            self._act_space = spaces.Discrete(N_ACTIONS)
        self.np_random, _ = seeding.np_random(None)
        self._window = None

    @functools.lru_cache(maxsize=None)
    def observation_space(self, agent):
        return self._obs_space

    @functools.lru_cache(maxsize=None)
    def action_space(self, agent):
        return self._act_space

    def _split(self, rows: np.ndarray) -> dict:
        return {a: rows[i].copy() for i, a in enumerate(self.possible_agents)}

    def _infos(self, agent_rewards) -> dict:
        base = world_info(self.world.state, 0, agent_rewards, self.config.metrics_interval)
        return {a: dict(base) for a in self.possible_agents}

    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None or not hasattr(self, "_seeded"):
            self.np_random, _ = seeding.np_random(seed)
            self._seeded = True
        obs = self.world.reset([draw_layout_seed(self.np_random)])
        self.agents = list(self.possible_agents)
        if self.render_mode == "human":
            self.render()
        return self._split(obs[0]), self._infos(np.zeros(self.config.n_agents))

    def step(self, actions: dict):
        if not self.agents:
            raise RuntimeError("the episode is over: call reset() before step()")
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(f"actions are missing for agents {missing}; give one action per agent in {self.agents}")
        joint = np.stack([np.asarray(actions[a]) for a in self.possible_agents])[None]
        res = self.world.step(joint)
        obs = self._split(res.obs[0])
        rewards = {a: float(res.rewards[0, i]) for i, a in enumerate(self.possible_agents)}
        term, trunc = bool(res.terminated[0]), bool(res.truncated[0])
        terminations = {a: term for a in self.possible_agents}
        truncations = {a: trunc for a in self.possible_agents}
        infos = self._infos(res.rewards[0])
        if term or trunc:
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return obs, rewards, terminations, truncations, infos

    def state(self) -> np.ndarray:
        """Global state for centralised critics: the joint observation, flattened."""
        return self.world.obs[0].reshape(-1).copy()

    def render(self):
        return render_view(self)

    def close(self):
        if self._window is not None:
            self._window.close()
            self._window = None


def parallel_env(**kwargs) -> ForagingParallelEnv:
    """PettingZoo-style constructor:
    ``from mpe_foraging.parallel_env import parallel_env; parallel_env(layout="clustered")``."""
    return ForagingParallelEnv(**kwargs)
