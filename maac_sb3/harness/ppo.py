"""PPO's parameter-sharing view: SB3 PPO through SuperSuit on the PettingZoo view, one VecEnv slot per agent,
with time-limit truncation marked (docs/reference.md §4.2, P7), and ``SharedPolicy`` to drive a trained PPO model
like a joint-action one."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from maac_sb3.common.vec_env import config_for
from maac_sb3.harness.envs import check_action_mode

if TYPE_CHECKING:
    from stable_baselines3 import PPO


class MarkTimeLimits(VecEnvWrapper):
    """SuperSuit's SB3 wrapper never sets ``TimeLimit.truncated`` (docs/reference.md §4.2, P7): mark every agent
    slot whose world hit ``max_steps`` with resources left, so PPO bootstraps there instead of treating it as an
    end."""

    def __init__(self, venv: VecEnv, max_steps: int, n_resources: int):
        super().__init__(venv)
        self.max_steps, self.n_resources = max_steps, n_resources
        self._seed: int | None = None

    def seed(self, seed: int | None = None):
        """SuperSuit's SB3 wrapper cannot seed; its inner ConcatVecEnv seeds world i with seed + i at reset."""
        self._seed = seed
        return [None if seed is None else seed + i for i in range(self.num_envs)]

    def reset(self):
        if self._seed is None:
            return self.venv.reset()
        obs, self.venv.reset_infos = self.venv.venv.reset(seed=self._seed)
        self._seed = None
        return obs

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        for i in np.flatnonzero(dones):
            info = infos[i]
            # what was off the ground at the start (a mid-episode start, a drawn resource count) counts as done
            left = self.n_resources - info.get("taken_at_start", 0) - info.get("collected", 0)
            info["TimeLimit.truncated"] = bool(info.get("step", 0) >= self.max_steps and left > 0)
        return obs, rewards, dones.astype(bool), infos


def _terminal_infos_parallel_env():
    from mpe_foraging.parallel_env import ForagingParallelEnv

    class TerminalInfosParallelEnv(ForagingParallelEnv):
        """SuperSuit merges the reset infos over the finished step's (``{**info, **reset_info}``), which would
        replace the episode's final metrics with the new episode's zeros: reset with empty infos instead."""

        def reset(self, seed=None, options=None):
            obs, _ = super().reset(seed=seed, options=options)
            return obs, {a: {} for a in self.agents}

    return TerminalInfosParallelEnv


def ppo_venv(env_id: str, n_envs: int, seed: int | None = None, **env_kwargs) -> VecEnv:
    """``n_envs`` foraging worlds as ``n_envs * n_agents`` parameter-sharing PPO slots (SuperSuit)."""
    import supersuit as ss

    config = config_for(env_id, **env_kwargs)
    check_action_mode("ppo", config.action_mode)
    par_env = _terminal_infos_parallel_env()(config=config)
    venv = ss.concat_vec_envs_v1(ss.pettingzoo_env_to_vec_env_v1(par_env), n_envs, num_cpus=0,
                                 base_class="stable_baselines3")
    venv = MarkTimeLimits(venv, config.max_steps, config.n_resources)
    venv.seed(seed)
    venv.config = config  # for the harness (not the policy)
    return venv


class SharedPolicy:
    """A parameter-sharing PPO model driven like a joint-action model: ``predict`` takes ``(B, N, D)``
    observations and returns ``(B, N)`` actions, so the evaluation harness runs it on ``ForagingVecEnv``."""

    def __init__(self, model: PPO):
        self.model = model

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        obs = np.asarray(observation)
        flat, _ = self.model.predict(obs.reshape(-1, obs.shape[-1]), deterministic=deterministic)
        return np.asarray(flat).reshape(obs.shape[:-1]), state
