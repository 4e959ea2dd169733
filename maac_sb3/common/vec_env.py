"""The SB3 ``VecEnv`` view: B foraging worlds in one batched core, the training path.

Per env: observation ``(n_agents, obs_dim)``, action ``MultiDiscrete([5] * n_agents)`` (or velocity Box), a
scalar team reward, per-agent rewards in ``infos[i]["agent_rewards"]`` and the foraging metrics beside them.
Finished worlds reset in the same step, SB3-style: the returned observation is the new episode's first one,
the last one is in ``infos[i]["terminal_observation"]`` and ``infos[i]["TimeLimit.truncated"]`` tells a time
limit from a finished task. Seeding follows SB3: ``seed(s)`` gives world i the seed s + i at the next reset.
Works under ``VecMonitor`` and ``VecNormalize``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium.utils import seeding
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices

from mpe_foraging import ForagingConfig, ForagingWorld
from mpe_foraging.core import world_info
from mpe_foraging.gym_env import action_space, check_render_mode, draw_layout_seed, observation_space
from mpe_foraging.lookup import config_for, world_of, world_record
from mpe_foraging.rendering import render_rgb

__all__ = ["ForagingVecEnv", "config_for", "world_of", "world_record"]  # the lookups live in mpe_foraging.lookup


class ForagingVecEnv(VecEnv):
    """``ForagingVecEnv(num_envs, env_id="ForagingSemiClustered-v0", seed=None, **config_kwargs)``."""

    def __init__(self, num_envs: int, env_id: str | None = "ForagingSemiClustered-v0", seed: int | None = None,
                 render_mode: str | None = None, render_size: int = 600, parallel: bool | None = None,
                 config: ForagingConfig | None = None, **config_kwargs):
        self.config = config.replace(**config_kwargs) if config is not None else config_for(env_id, **config_kwargs)
        self.env_id = env_id
        self.render_mode = check_render_mode(render_mode)
        self.render_size = int(render_size)
        self.world = ForagingWorld(self.config, num_envs, parallel=parallel)
        super().__init__(num_envs, observation_space(self.config, self.world.layout), action_space(self.config))
        self._rngs = [seeding.np_random(None)[0] for _ in range(num_envs)]
        self._actions = None
        if seed is not None:
            self.seed(seed)

    # --- seeding and reset -----------------------------------------------------------------------------
    def _layout_seeds(self, idx) -> list[int]:
        return [draw_layout_seed(self._rngs[i]) for i in idx]

    def reset(self) -> np.ndarray:
        for i, s in enumerate(self._seeds):
            if s is not None:
                self._rngs[i] = seeding.np_random(s)[0]
        idx = np.arange(self.num_envs)
        obs = self.world.reset(self._layout_seeds(idx))
        zeros = np.zeros(self.config.n_agents, np.float32)
        self.reset_infos = [world_info(self.world.state, i, zeros, self.config.metrics_interval) for i in idx]
        self._reset_seeds()
        self._reset_options()
        return obs.copy()

    # --- stepping --------------------------------------------------------------------------------------
    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self):
        res = self.world.step(self._actions)
        state, interval = self.world.state, self.config.metrics_interval
        rewards = res.rewards.sum(axis=1)
        dones = res.terminated | res.truncated
        infos = [world_info(state, i, res.rewards[i], interval) for i in range(self.num_envs)]
        done_idx = np.flatnonzero(dones)
        obs = res.obs.copy()
        if done_idx.size:
            for i in done_idx:
                infos[i]["terminal_observation"] = obs[i].copy()
                infos[i]["TimeLimit.truncated"] = bool(res.truncated[i] and not res.terminated[i])
            self.world.reset(self._layout_seeds(done_idx), done_idx)
            obs[done_idx] = self.world.obs[done_idx]
        return obs, rewards.astype(np.float32), dones, infos

    # --- SB3 plumbing ----------------------------------------------------------------------------------
    def close(self) -> None:
        pass

    def _indices(self, indices: VecEnvIndices) -> Sequence[int]:
        if indices is None:
            return range(self.num_envs)
        if isinstance(indices, int):
            return [indices]
        return indices

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        value = getattr(self, attr_name)
        return [value for _ in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        return [getattr(self, method_name)(*method_args, **method_kwargs) for _ in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        if self.render_mode != "rgb_array":
            return [None for _ in range(self.num_envs)]
        return [render_rgb(self.config, self.world.state, i, self.render_size) for i in range(self.num_envs)]
