"""MAAC's replay buffer: SB3's ``ReplayBuffer`` plus the per-agent rewards of ``info["agent_rewards"]``.

The reference standardises each agent's rewards with the mean and standard deviation of that agent's whole
filled buffer on every sample (docs/reference.md §1.6). Recomputing them costs O(capacity) per sample
(15 ms at 1M entries); this buffer keeps float64 running sums of r and r^2 per agent, updated as rows are
written and overwritten, so the same statistics cost O(n_agents) per sample. ``reward_stats_over="all"`` (beyond
the reference, an ablation) keeps overwritten rows in the sums: the statistics of every transition ever stored.

``optimize_memory_usage=True`` stores each observation once, as SB3's flag does (the next observation of a
transition is the observation of the env's next row), which halves the buffer. Unlike SB3's, it keeps time
limits: the last transition of an episode keeps its true final observation aside (one per finished episode),
because the next row holds the first observation of the env's next episode. SB3 refuses the two together
(its issue #934); here they give the same samples as the plain buffer.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.vec_env import VecNormalize

from maac_sb3.common.contract import agent_rewards_from_infos, check_spaces


class MAACReplayBufferSamples(NamedTuple):
    observations: th.Tensor  # (B, N, D)
    actions: th.Tensor  # (B, N) int64
    next_observations: th.Tensor  # (B, N, D)
    dones: th.Tensor  # (B, 1): 1 where the episode terminated (a time limit is not a termination)
    rewards: th.Tensor  # (B, 1) team reward as the env returned it
    agent_rewards: th.Tensor  # (B, N) per-agent rewards, raw (standardise with reward_statistics())


class MAACReplayBuffer(ReplayBuffer):
    """``ReplayBuffer`` that also stores ``infos[i]["agent_rewards"]`` (n_agents,) for every transition.

    Arguments as ``ReplayBuffer``; ``buffer_size`` counts transitions over all envs, as in SB3.
    ``reward_stats_over``: what :meth:`reward_statistics` describes: ``"buffer"`` (the reference's), the stored
    transitions; ``"all"``, every transition ever stored, those overwritten included.
    """

    REWARD_STATS_OVER = ("buffer", "all")

    def __init__(self, buffer_size: int, observation_space: spaces.Box, action_space: spaces.MultiDiscrete,
                 device: th.device | str = "auto", n_envs: int = 1, optimize_memory_usage: bool = False,
                 handle_timeout_termination: bool = True, reward_stats_over: str = "buffer"):
        # SB3 refuses optimize_memory_usage with handle_timeout_termination (its issue #934: an episode's final
        # observation is overwritten by the next episode's first); this buffer keeps those finals aside instead
        super().__init__(buffer_size, observation_space, action_space, device, n_envs=n_envs,
                         optimize_memory_usage=optimize_memory_usage,
                         handle_timeout_termination=handle_timeout_termination and not optimize_memory_usage)
        self.handle_timeout_termination = handle_timeout_termination
        self.final_observations: dict[tuple[int, int], np.ndarray] = {}  # (row, env) -> an episode's last next obs
        self.n_agents = check_spaces(observation_space, action_space)[0]
        self.agent_rewards = np.zeros((self.buffer_size, self.n_envs, self.n_agents), dtype=np.float32)
        self._reward_sum = np.zeros(self.n_agents, dtype=np.float64)
        self._reward_sq_sum = np.zeros(self.n_agents, dtype=np.float64)
        self._rows_added = 0  # rows ever written (each n_envs transitions): the count of the "all" statistics
        self.set_reward_stats_over(reward_stats_over)

    def set_reward_stats_over(self, over: str) -> None:
        """Switch what the reward statistics describe (a loaded buffer takes its model's setting). Switched to
        ``"all"``, they go on from the transitions stored at that point; back to ``"buffer"``, they are summed
        again over the stored ones."""
        if over not in self.REWARD_STATS_OVER:
            choices = ", ".join(map(repr, self.REWARD_STATS_OVER))
            raise ValueError(f"reward_stats_over={over!r}: must be one of {choices}")
        was = getattr(self, "reward_stats_over", "buffer")
        if over == "all" and was == "buffer":
            self._rows_added = self.size()
        elif over == "buffer" and was == "all":
            rows = self.agent_rewards[: self.size()].astype(np.float64).reshape(-1, self.n_agents)
            self._reward_sum, self._reward_sq_sum = rows.sum(0), np.square(rows).sum(0)
        self.reward_stats_over = over

    def add(self, obs, next_obs, action, reward, done, infos) -> None:
        rows = agent_rewards_from_infos(infos, self.n_agents)
        if self.full and self.reward_stats_over == "buffer":  # the row at pos is overwritten: out of the sums
            old = self.agent_rewards[self.pos].astype(np.float64)
            self._reward_sum -= old.sum(0)
            self._reward_sq_sum -= np.square(old).sum(0)
        self.agent_rewards[self.pos] = rows
        rows64 = rows.astype(np.float64)
        self._reward_sum += rows64.sum(0)
        self._reward_sq_sum += np.square(rows64).sum(0)
        self._rows_added += 1
        if self.optimize_memory_usage:
            row = self.pos
            if self.pos > 0 or self.full:
                self._keep_cut_trajectories((row - 1) % self.buffer_size)
            for env in range(self.n_envs):
                self.final_observations.pop((row, env), None)  # the row's earlier transition is overwritten
                if done[env]:  # the next row will hold the env's next episode: keep this one's last observation
                    self.final_observations[(row, env)] = np.array(next_obs[env])
        super().add(obs, next_obs, action, reward, done, infos)

    def _keep_cut_trajectories(self, prev: int) -> None:
        """SB3's ``learn`` marks the last stored transition done when it starts again with this flag on (its
        issue #46: the next row would otherwise hand that transition the new episode's first observation). Its
        true next observation is still in the row about to be written: keep it, and count the transition as
        cut by a time limit, so it bootstraps from that observation as the plain buffer's does."""
        for env in np.flatnonzero(self.dones[prev]):
            if (prev, int(env)) not in self.final_observations:
                self.final_observations[(prev, int(env))] = np.array(self.observations[self.pos, env])
                self.timeouts[prev, env] = 1.0

    # --- pickling (save_replay_buffer / load_replay_buffer): the filled rows only --------------------------
    ROW_ARRAYS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts", "agent_rewards")

    def _row_arrays(self) -> list[str]:
        """The per-row arrays this buffer holds (next_observations is absent with optimize_memory_usage)."""
        return [k for k in self.ROW_ARRAYS if isinstance(getattr(self, k, None), np.ndarray)]

    def __getstate__(self) -> dict:
        """A buffer that is not yet full pickles its filled rows only: a checkpoint at 100k transitions of a
        1M-transition buffer is a tenth of the preallocated 2.4 GB. Loading restores the full capacity."""
        state = dict(vars(self))
        if not self.full:
            state["_capacity_rows"] = {k: state[k].shape for k in self._row_arrays()}
            for k in state["_capacity_rows"]:
                # a contiguous view: pickled without a copy (with optimize_memory_usage the row after the last
                # holds the newest next observation)
                keep = self.pos + 1 if k == "observations" and self.optimize_memory_usage else self.pos
                state[k] = state[k][:keep]
        return state

    def __setstate__(self, state: dict) -> None:
        state.setdefault("final_observations", {})  # a buffer pickled before they were kept
        state.setdefault("reward_stats_over", "buffer")  # ... or before the option
        state.setdefault("_rows_added", state["buffer_size"] if state["full"] else state["pos"])
        shapes = state.pop("_capacity_rows", {})
        for k, shape in shapes.items():
            filled = state[k]
            full = np.zeros(shape, dtype=filled.dtype)
            full[: len(filled)] = filled
            state[k] = full
        self.__dict__.update(state)

    def grow(self, buffer_size: int) -> bool:
        """Raise the capacity to ``buffer_size`` transitions over all envs, keeping every stored transition where it
        is: a run resumed with a larger ``buffer_size`` than its checkpoint's buffer was made with (MAAC's
        ``load_replay_buffer``). A smaller or equal size changes nothing (the loaded buffer is kept, as SB3 keeps
        it). Only a buffer that has not wrapped yet can grow: once full, its rows are no longer in the order they
        were written (a 1M-transition buffer of 12 envs holds 83,333 rows, so it fills at 999,996 transitions: a
        run's 1M checkpoint at 999,960 can still grow). Returns whether it grew."""
        rows = max(buffer_size // self.n_envs, 1)
        if rows <= self.buffer_size:
            return False
        if self.full:
            raise ValueError(f"a full replay buffer ({self.buffer_size * self.n_envs} transitions, wrapped) cannot "
                             f"grow to {buffer_size}: resume from a checkpoint before it filled")
        for k in self._row_arrays():
            old = getattr(self, k)
            new = np.zeros((rows, *old.shape[1:]), dtype=old.dtype)
            new[: len(old)] = old
            setattr(self, k, new)
        self.buffer_size = rows
        return True

    def n_transitions(self) -> int:
        """Transitions stored, over all envs."""
        return self.size() * self.n_envs

    def reward_statistics(self) -> tuple[np.ndarray, np.ndarray]:
        """Per-agent mean and (population) standard deviation of every stored agent reward, as
        ``np.mean`` / ``np.std`` over the filled buffer would give them (with ``reward_stats_over="all"``: over
        every agent reward ever stored)."""
        rows = self._rows_added if self.reward_stats_over == "all" else self.size()
        count = max(rows * self.n_envs, 1)
        mean = self._reward_sum / count
        var = np.maximum(self._reward_sq_sum / count - mean**2, 0.0)
        return mean, np.sqrt(var)

    def _get_samples(self, batch_inds: np.ndarray, env: VecNormalize | None = None) -> MAACReplayBufferSamples:
        env_indices = np.random.randint(0, high=self.n_envs, size=(len(batch_inds),))
        if self.optimize_memory_usage:
            next_obs = self.observations[(batch_inds + 1) % self.buffer_size, env_indices]
            for k in np.flatnonzero(self.dones[batch_inds, env_indices]):  # an episode's last transition
                next_obs[k] = self.final_observations[(int(batch_inds[k]), int(env_indices[k]))]
        else:
            next_obs = self.next_observations[batch_inds, env_indices]
        dones = self.dones[batch_inds, env_indices] * (1 - self.timeouts[batch_inds, env_indices])
        data = (
            self._normalize_obs(self.observations[batch_inds, env_indices], env),
            self.actions[batch_inds, env_indices].astype(np.int64),
            self._normalize_obs(next_obs, env),
            dones.reshape(-1, 1),
            self._normalize_reward(self.rewards[batch_inds, env_indices].reshape(-1, 1), env),
            self.agent_rewards[batch_inds, env_indices],
        )
        return MAACReplayBufferSamples(*(self.to_torch(x, copy=False) for x in data))
