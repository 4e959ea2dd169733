"""Any PettingZoo ``ParallelEnv`` as an SB3 ``VecEnv`` that honours MAAC's env contract.

The agents must share one ``Discrete`` action space and one ``Box`` observation space. Each sub-env's agents
(in ``possible_agents`` order) become the rows of a ``(n_agents, obs_dim)`` observation and the entries of a
``MultiDiscrete([A] * n_agents)`` action; the reward is the team sum and ``info["agent_rewards"]`` holds the
per-agent rewards. An episode ends when every agent has terminated or truncated (or left ``env.agents``); it
counts as truncated (``TimeLimit.truncated``) when no agent terminated. Agents that leave early are
zero-filled and their actions ignored. Sub-envs reset in the same step, SB3-style, with
``terminal_observation`` in their info.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices

from maac_sb3.common.contract import AGENT_REWARDS_KEY, EnvContractError


def joint_spaces(env) -> tuple[spaces.Box, spaces.MultiDiscrete]:
    """The contract's joint spaces of a ParallelEnv whose agents share a Discrete and a Box space."""
    agents = list(env.possible_agents)
    obs_spaces = [env.observation_space(a) for a in agents]
    act_spaces = [env.action_space(a) for a in agents]
    for agent, space in zip(agents, act_spaces):
        if not isinstance(space, spaces.Discrete):
            raise EnvContractError(f"action_space({agent!r})={space} is not allowed: every agent needs a Discrete "
                                   "action space")
    counts = {a: int(s.n) for a, s in zip(agents, act_spaces)}
    if len(set(counts.values())) != 1:
        raise EnvContractError(f"action counts {counts} are not allowed: every agent must have the same number "
                               "of actions")
    if any(int(s.start) != 0 for s in act_spaces):
        raise EnvContractError("Discrete action spaces must start at 0")
    first = obs_spaces[0]
    for agent, space in zip(agents, obs_spaces):
        if not isinstance(space, spaces.Box) or len(space.shape) != 1:
            raise EnvContractError(f"observation_space({agent!r})={space} is not allowed: every agent needs a "
                                   "flat Box observation")
        if space.shape != first.shape:
            raise EnvContractError(f"observation_space({agent!r}).shape={space.shape} is not allowed: every agent "
                                   f"must have the same shape as {agents[0]!r}'s {first.shape}")
    low = np.stack([s.low for s in obs_spaces]).astype(np.float32)
    high = np.stack([s.high for s in obs_spaces]).astype(np.float32)
    return (spaces.Box(low, high, dtype=np.float32),
            spaces.MultiDiscrete([counts[agents[0]]] * len(agents)))


class PettingZooVecEnv(VecEnv):
    """``PettingZooVecEnv([make_parallel_env] * n_envs)``: one ParallelEnv per sub-env, stepped in turn."""

    def __init__(self, env_fns: Sequence[Callable[[], Any]]):
        if not env_fns:
            raise ValueError("env_fns is empty: give one ParallelEnv factory per sub-env")
        self.envs = [fn() for fn in env_fns]
        self.agents = list(self.envs[0].possible_agents)
        observation_space, action_space = joint_spaces(self.envs[0])
        for i, env in enumerate(self.envs[1:], 1):
            if list(env.possible_agents) != self.agents:
                raise EnvContractError(f"env_fns[{i}] has agents {list(env.possible_agents)}, env_fns[0] has "
                                       f"{self.agents}: every sub-env must have the same agents")
        self.render_mode = getattr(self.envs[0], "render_mode", None)
        super().__init__(len(self.envs), observation_space, action_space)
        self._obs = np.zeros((self.num_envs, *observation_space.shape), np.float32)
        self._actions: np.ndarray | None = None

    def _stack(self, obs: dict) -> np.ndarray:
        out = np.zeros(self.observation_space.shape, np.float32)
        for k, agent in enumerate(self.agents):
            if agent in obs:
                out[k] = obs[agent]
        return out

    def _reset_env(self, i: int) -> np.ndarray:
        obs, infos = self.envs[i].reset(seed=self._seeds[i], options=self._options[i] or None)
        self._seeds[i] = None  # a seed is used once, as SB3's reset does
        self.reset_infos[i] = infos
        return self._stack(obs)

    def reset(self) -> np.ndarray:
        for i in range(self.num_envs):
            self._obs[i] = self._reset_env(i)
        self._reset_options()
        return self._obs.copy()

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self):
        rewards = np.zeros(self.num_envs, np.float32)
        dones = np.zeros(self.num_envs, bool)
        infos: list[dict] = []
        for i, env in enumerate(self.envs):
            live = list(env.agents)
            actions = {a: int(self._actions[i, k]) for k, a in enumerate(self.agents) if a in live}
            obs, rew, term, trunc, agent_infos = env.step(actions)
            agent_rewards = np.array([float(rew.get(a, 0.0)) for a in self.agents], np.float32)
            info: dict[str, Any] = {AGENT_REWARDS_KEY: agent_rewards, "agent_infos": agent_infos}
            rewards[i] = agent_rewards.sum()
            self._obs[i] = self._stack(obs)
            finished = all(term.get(a, False) or trunc.get(a, False) for a in live) or not env.agents
            if finished:
                dones[i] = True
                info["terminal_observation"] = self._obs[i].copy()
                info["TimeLimit.truncated"] = not any(term.get(a, False) for a in live)
                self._obs[i] = self._reset_env(i)
            infos.append(info)
        return self._obs.copy(), rewards, dones, infos

    def close(self) -> None:
        for env in self.envs:
            env.close()

    def _indices(self, indices: VecEnvIndices) -> Sequence[int]:
        if indices is None:
            return range(self.num_envs)
        return [indices] if isinstance(indices, int) else indices

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [getattr(self.envs[i], attr_name) for i in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        for i in self._indices(indices):
            setattr(self.envs[i], attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs):
        return [getattr(self.envs[i], method_name)(*method_args, **method_kwargs) for i in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [env.render() if self.render_mode == "rgb_array" else None for env in self.envs]
