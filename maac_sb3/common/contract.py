"""The multi-agent env contract MAAC trains on (docs/maac.md, "The env contract").

* observation space: ``Box`` of shape ``(n_agents, obs_dim)``, agent-major;
* action space: ``MultiDiscrete([n_actions] * n_agents)``, the same action count for every agent;
* reward: the scalar team reward (sum over agents), so VecMonitor and VecNormalize work unchanged;
* ``info["agent_rewards"]``: the per-agent rewards, shape ``(n_agents,)``, which MAAC learns from;
* time limits: ``info["TimeLimit.truncated"]`` on a truncated episode, ``info["terminal_observation"]`` on any.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

AGENT_REWARDS_KEY = "agent_rewards"


class EnvContractError(ValueError):
    """An env does not honour the multi-agent contract; the message names the field, the value and what is
    allowed."""


def check_spaces(observation_space: spaces.Space, action_space: spaces.Space) -> tuple[int, int, int]:
    """Check the spaces against the contract; returns ``(n_agents, obs_dim, n_actions)``."""
    if not isinstance(action_space, spaces.MultiDiscrete) or len(action_space.nvec.shape) != 1:
        raise EnvContractError(
            f"action_space={action_space} is not allowed: MAAC needs MultiDiscrete([n_actions] * n_agents), one "
            "discrete action per agent (wrap a PettingZoo ParallelEnv with maac_sb3.common.PettingZooVecEnv)")
    nvec = np.asarray(action_space.nvec)
    if np.any(nvec != nvec[0]):
        raise EnvContractError(
            f"action_space.nvec={nvec.tolist()} is not allowed: every agent must have the same number of actions")
    if np.any(np.asarray(action_space.start) != 0):
        raise EnvContractError(f"action_space.start={np.asarray(action_space.start).tolist()} is not allowed: "
                               "actions must start at 0")
    n_agents = len(nvec)
    if n_agents < 2:
        raise EnvContractError(f"n_agents={n_agents} is not allowed: the attention critic needs at least 2 agents")
    if not isinstance(observation_space, spaces.Box) or len(observation_space.shape) != 2:
        raise EnvContractError(
            f"observation_space={observation_space} is not allowed: MAAC needs a Box of shape (n_agents, obs_dim)")
    if observation_space.shape[0] != n_agents:
        raise EnvContractError(
            f"observation_space.shape={observation_space.shape} is not allowed: its first axis must be the "
            f"{n_agents} agents of action_space={action_space}")
    return n_agents, int(observation_space.shape[1]), int(nvec[0])


def agent_rewards_from_infos(infos: list[dict], n_agents: int) -> np.ndarray:
    """Stack ``info["agent_rewards"]`` of every env into ``(n_envs, n_agents)``, with a clear error if missing."""
    try:
        rows = [info[AGENT_REWARDS_KEY] for info in infos]
    except KeyError:
        keys = sorted(infos[0]) if infos else []
        raise EnvContractError(
            f"infos[i][{AGENT_REWARDS_KEY!r}] is missing (info keys: {keys}): MAAC learns from per-agent rewards; "
            "the env must put an array of shape (n_agents,) there (PettingZooVecEnv and ForagingVecEnv do)"
        ) from None
    out = np.asarray(rows, dtype=np.float32)
    if out.shape != (len(infos), n_agents):
        raise EnvContractError(f"infos[i][{AGENT_REWARDS_KEY!r}] has shape {out.shape[1:]}, expected ({n_agents},)")
    return out
