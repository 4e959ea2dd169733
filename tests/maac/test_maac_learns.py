"""MAAC learns: on a small foraging world, and through the PettingZoo adapter on a tiny cooperative game."""

import functools

import numpy as np
import pytest
from gymnasium import spaces
from pettingzoo import ParallelEnv
from pettingzoo.test import parallel_api_test

from maac_sb3 import MAAC
from maac_sb3.common import EnvContractError, PettingZooVecEnv
from tests.maac.helpers import SMALL_ENV_ID, SMALL_WORLD, collected

EVAL_SEEDS = np.arange(1000, 1016)


@pytest.mark.slow
def test_maac_learns_to_forage_beyond_random():
    from maac_sb3.common import ForagingVecEnv
    env = ForagingVecEnv(8, SMALL_ENV_ID, seed=0, **SMALL_WORLD)
    model = MAAC("MlpPolicy", env, buffer_size=100_000, batch_size=256, learning_starts=512, steps_per_update=None,
                 gradient_steps=1, train_freq=1, tau=0.01, seed=0)
    model.learn(20_000)
    rng = np.random.default_rng(0)
    random = collected(lambda obs: rng.integers(0, 5, (len(obs), 3)), EVAL_SEEDS)
    trained = collected(lambda obs: model.predict(obs, deterministic=True)[0], EVAL_SEEDS)
    print(f"collected per 50-step episode: trained {trained.mean():.2f}, uniform random {random.mean():.2f}")
    assert trained.mean() >= 2 * random.mean() + 2, (trained, random)


class MatchTheSignal(ParallelEnv):
    """Each round shows every agent the same signal out of 3; each agent earns 1 when its action equals the
    signal and the team earns a bonus of 1 each when all of them do. Episodes last 5 rounds."""

    metadata = {"name": "match_the_signal_v0", "render_modes": [], "is_parallelizable": True}

    def __init__(self, n_agents: int = 3, n_signals: int = 3, rounds: int = 5):
        self.possible_agents = [f"agent_{i}" for i in range(n_agents)]
        self.n_signals, self.rounds = n_signals, rounds
        self.render_mode = None
        self._rng = np.random.default_rng()

    @functools.lru_cache(maxsize=None)
    def observation_space(self, agent):
        return spaces.Box(0.0, 1.0, (self.n_signals + 1,), np.float32)

    @functools.lru_cache(maxsize=None)
    def action_space(self, agent):
        return spaces.Discrete(self.n_signals)

    def _obs(self):
        obs = np.zeros(self.n_signals + 1, np.float32)
        obs[self._signal] = 1.0
        obs[-1] = self._t / self.rounds
        return {a: obs.copy() for a in self.agents}

    def reset(self, seed=None, options=None):
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self.agents = list(self.possible_agents)
        self._t, self._signal = 0, int(self._rng.integers(self.n_signals))
        return self._obs(), {a: {} for a in self.agents}

    def step(self, actions):
        hits = {a: float(actions[a] == self._signal) for a in self.agents}
        bonus = float(all(hits.values()))
        rewards = {a: hits[a] + bonus for a in self.agents}
        self._t += 1
        self._signal = int(self._rng.integers(self.n_signals))
        truncated = self._t >= self.rounds
        obs = self._obs()
        terms = {a: False for a in self.agents}
        truncs = {a: truncated for a in self.agents}
        infos = {a: {} for a in self.agents}
        if truncated:
            self.agents = []
        return obs, rewards, terms, truncs, infos


def test_maac_pettingzoo_test_env_is_a_valid_parallel_env():
    parallel_api_test(MatchTheSignal(), num_cycles=20)


def test_maac_pettingzoo_adapter_honours_the_contract():
    venv = PettingZooVecEnv([MatchTheSignal] * 2)
    assert venv.observation_space.shape == (3, 4) and list(venv.action_space.nvec) == [3, 3, 3]
    venv.seed(0)
    obs = venv.reset()
    assert obs.shape == (2, 3, 4)
    for t in range(5):
        obs, rewards, dones, infos = venv.step(np.zeros((2, 3), np.int64))
        for r, info in zip(rewards, infos):
            assert info["agent_rewards"].shape == (3,) and np.isclose(info["agent_rewards"].sum(), r)
    assert dones.all() and all(i["TimeLimit.truncated"] for i in infos)
    assert all(i["terminal_observation"].shape == (3, 4) for i in infos)
    assert obs[:, :, -1].max() == 0.0  # already the next episode's first observation


def test_maac_learns_on_the_pettingzoo_adapter():
    env = PettingZooVecEnv([MatchTheSignal] * 4)
    model = MAAC("MlpPolicy", env, buffer_size=10_000, batch_size=128, learning_starts=256, steps_per_update=None,
                 gradient_steps=1, train_freq=1, tau=0.01, seed=0,
                 policy_kwargs=dict(pi_hidden_dim=32, critic_hidden_dim=32))
    model.learn(3000)
    eval_env = PettingZooVecEnv([MatchTheSignal] * 8)
    eval_env.seed(100)
    obs = eval_env.reset()
    returns = []
    for _ in range(5):
        obs, rewards, _, _ = eval_env.step(model.predict(obs, deterministic=True)[0])
        returns.append(rewards)
    per_step = np.mean(returns)
    # uniform random: 3 agents x (1/3 + 1/27) = 1.11 per step; perfect play: 6
    print(f"team reward per step: trained {per_step:.2f}, random 1.11, perfect 6")
    assert per_step > 4.0


class _Mixed(MatchTheSignal):
    @functools.lru_cache(maxsize=None)
    def action_space(self, agent):
        return spaces.Discrete(2 if agent == "agent_1" else 3)


def test_maac_pettingzoo_adapter_rejects_unequal_action_counts():
    with pytest.raises(EnvContractError, match=r"action counts .*'agent_1': 2.* every agent must have the same"):
        PettingZooVecEnv([_Mixed])
