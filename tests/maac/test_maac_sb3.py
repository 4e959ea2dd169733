"""MAAC behaves like any SB3 algorithm: learn, callbacks, TensorBoard, save/load, errors."""

import glob

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.callbacks import CheckpointCallback, EvalCallback
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnvWrapper, VecMonitor

from maac_sb3 import MAAC
from maac_sb3.common import EnvContractError
from tests.maac.helpers import small_env, small_model


@pytest.mark.parametrize("n_envs", [1, 12])
def test_maac_learn_with_progress_bar(n_envs):
    model = small_model(n_envs=n_envs)
    model.learn(300 if n_envs == 1 else 1200, progress_bar=True)
    assert model.num_timesteps >= (300 if n_envs == 1 else 1200)
    assert model._n_updates > 0
    obs = model.get_env().reset()
    actions, _ = model.predict(obs, deterministic=True)
    assert actions.shape == (n_envs, 3) and actions.dtype.kind == "i"
    single, _ = model.predict(obs[0])
    assert single.shape == (3,)


def test_maac_save_load_round_trip(tmp_path):
    env = small_env()
    model = small_model(env=env)
    model.learn(400)
    model.save(tmp_path / "maac")
    model.save_replay_buffer(tmp_path / "buffer")
    obs = env.reset()
    loaded = MAAC.load(tmp_path / "maac", env=small_env())
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])
    for key, value in model.policy.state_dict().items():
        assert th.equal(value, loaded.policy.state_dict()[key]), key
    for opt in ("actor", "critic"):
        saved = getattr(model, opt).optimizer.state_dict()
        restored = getattr(loaded, opt).optimizer.state_dict()
        assert saved["param_groups"][0]["lr"] == restored["param_groups"][0]["lr"]
        for pid, state in saved["state"].items():
            for k, v in state.items():
                assert th.equal(v, restored["state"][pid][k]), (opt, pid, k)
    loaded.load_replay_buffer(tmp_path / "buffer")
    assert loaded.replay_buffer.n_transitions() == model.replay_buffer.n_transitions()
    np.testing.assert_array_equal(loaded.replay_buffer.agent_rewards, model.replay_buffer.agent_rewards)
    np.testing.assert_allclose(loaded.replay_buffer.reward_statistics(), model.replay_buffer.reward_statistics())
    # continue: the counters go on, nothing restarts
    updates = loaded._n_updates
    loaded.learn(200, reset_num_timesteps=False)
    assert loaded.num_timesteps >= 600 and loaded._n_updates > updates
    # predict-only load without an env
    bare = MAAC.load(tmp_path / "maac")
    np.testing.assert_array_equal(bare.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])


def test_maac_eval_and_checkpoint_callbacks(tmp_path):
    model = small_model(env=VecMonitor(small_env()))
    eval_cb = EvalCallback(VecMonitor(small_env(seed=100)), n_eval_episodes=2, eval_freq=100,
                           best_model_save_path=str(tmp_path / "best"), log_path=str(tmp_path / "eval"))
    ckpt = CheckpointCallback(save_freq=100, save_path=str(tmp_path / "ckpt"), save_replay_buffer=True)
    model.learn(600, callback=[eval_cb, ckpt])
    assert (tmp_path / "best" / "best_model.zip").exists()
    assert np.load(tmp_path / "eval" / "evaluations.npz")["results"].shape[1] == 2
    assert glob.glob(str(tmp_path / "ckpt" / "rl_model_*_steps.zip"))
    assert glob.glob(str(tmp_path / "ckpt" / "rl_model_replay_buffer_*_steps.pkl"))
    MAAC.load(sorted(glob.glob(str(tmp_path / "ckpt" / "rl_model_*_steps.zip")))[-1], env=small_env())


def test_maac_tensorboard_tags(tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
    model = small_model(tensorboard_log=str(tmp_path))
    model.learn(400, log_interval=1)
    (run,) = glob.glob(str(tmp_path / "MAAC_*"))
    acc = EventAccumulator(run)
    acc.Reload()
    tags = set(acc.Tags()["scalars"])
    for tag in ("train/critic_loss", "train/policy_loss", "train/entropy", "train/attention_entropy",
                "train/reward_norm_mean", "train/reward_norm_std"):
        assert tag in tags, (tag, sorted(tags))
    model.train(1, model.batch_size)  # what a round records: the statistics the buffer standardises rewards by
    mean, std = model.replay_buffer.reward_statistics()
    assert model.logger.name_to_value["train/reward_norm_mean"] == pytest.approx(float(np.mean(mean)))
    assert model.logger.name_to_value["train/reward_norm_std"] == pytest.approx(float(np.mean(std)))


class _DiscreteEnv(gym.Env):
    observation_space = spaces.Box(-1, 1, (3, 4), np.float32)
    action_space = spaces.Discrete(5)

    def reset(self, *, seed=None, options=None):
        return np.zeros((3, 4), np.float32), {}

    def step(self, action):
        return np.zeros((3, 4), np.float32), 0.0, False, False, {"agent_rewards": np.zeros(3)}


class _UnequalEnv(_DiscreteEnv):
    action_space = spaces.MultiDiscrete([5, 4, 5])


def test_maac_rejects_a_non_multidiscrete_action_space():
    with pytest.raises(EnvContractError, match=r"action_space=Discrete\(5\) is not allowed: MAAC needs MultiDiscrete"):
        MAAC("MlpPolicy", DummyVecEnv([_DiscreteEnv]))


def test_maac_rejects_unequal_action_counts():
    with pytest.raises(EnvContractError, match=r"action_space.nvec=\[5, 4, 5\] is not allowed: every agent"):
        MAAC("MlpPolicy", DummyVecEnv([_UnequalEnv]))


class _DropAgentRewards(VecEnvWrapper):
    def reset(self):
        return self.venv.reset()

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        for info in infos:
            info.pop("agent_rewards")
        return obs, rewards, dones, infos


def test_maac_rejects_infos_without_agent_rewards():
    model = small_model(env=_DropAgentRewards(small_env()))
    with pytest.raises(EnvContractError, match=r"infos\[i\]\['agent_rewards'\] is missing"):
        model.learn(10)


def test_maac_load_against_an_env_of_another_shape(tmp_path):
    model = small_model()
    model.save(tmp_path / "maac")
    other = small_env(n_agents=4)
    with pytest.raises(EnvContractError, match=r"does not match the env: Observation spaces do not match"):
        MAAC.load(tmp_path / "maac", env=other)
    with pytest.raises(EnvContractError, match=r"trained for observation_space=Box"):
        model.set_env(other)


def test_maac_rejects_bad_hyperparameters():
    with pytest.raises(ValueError,
                       match=r"MAAC.policy_gradient='mean' is not allowed: one of \('sampled', 'expected'\)"):
        small_model(policy_gradient="mean")
    with pytest.raises(ValueError, match=r"MAAC.reward_scale=0 is not allowed"):
        small_model(reward_scale=0)


def test_maac_policy_snapshot_acts_as_the_model(tmp_path):
    import numpy as np
    import torch as th

    from maac_sb3.common.evaluation import run_episodes
    from maac_sb3.maac.snapshot import load_policy_snapshot, save_policy_snapshot
    from tests.maac.helpers import SMALL_ENV_ID, SMALL_WORLD, small_model
    from maac_sb3.common.vec_env import config_for

    model = small_model(n_envs=2)
    model.learn(400)  # the running statistics have moved off (0, 1)
    path = save_policy_snapshot(model, str(tmp_path / "snap.pt"), timesteps=model.num_timesteps)
    snap = load_policy_snapshot(path)
    assert snap.meta["timesteps"] == model.num_timesteps
    assert (tmp_path / "snap.pt").stat().st_size < 200_000  # the actors only
    world = config_for(SMALL_ENV_ID, **SMALL_WORLD)
    seeds = np.arange(20_000, 20_004)
    a = run_episodes(model, seeds, config=world, deterministic=True)
    b = run_episodes(snap, seeds, config=world, deterministic=True)
    assert np.array_equal(a.collected_at, b.collected_at) and np.array_equal(a.agent_collisions, b.agent_collisions)
    obs = model.get_env().reset()
    th.manual_seed(5)
    sampled_model = model.predict(obs, deterministic=False)[0]
    th.manual_seed(5)
    assert np.array_equal(snap.predict(obs, deterministic=False)[0], sampled_model)


def test_maac_replay_buffer_saves_its_filled_rows_only(tmp_path):
    import numpy as np

    from tests.maac.helpers import fill_buffer, small_model

    model = small_model(n_envs=2, buffer_size=20_000)
    fill_buffer(model, steps=30)
    path = tmp_path / "buffer.pkl"
    model.save_replay_buffer(path)
    assert path.stat().st_size < 2_000_000  # 30 of 10,000 rows (the preallocated buffer pickles to ~15 MB)
    before = model.replay_buffer
    model.load_replay_buffer(path)
    after = model.replay_buffer
    assert after.observations.shape == before.observations.shape and after.pos == before.pos == 30
    for name in ("observations", "next_observations", "actions", "rewards", "dones", "agent_rewards"):
        np.testing.assert_array_equal(getattr(after, name), getattr(before, name))
    np.testing.assert_allclose(after.reward_statistics()[0], before.reward_statistics()[0])
    fill_buffer(model, steps=5)  # and it keeps filling where it was
    assert model.replay_buffer.pos == 35


def test_maac_resumed_with_reward_stats_over_all_switches_the_loaded_buffer(tmp_path):
    """A run resumed with replay_buffer_kwargs reward_stats_over='all' (an ablation's -params) standardises by
    every transition from then on, starting from the loaded buffer's statistics."""
    from tests.maac.helpers import fill_buffer

    small = small_model(n_envs=2, buffer_size=40)  # 20 rows
    fill_buffer(small, steps=15)
    small.save(tmp_path / "m")
    small.save_replay_buffer(tmp_path / "buffer.pkl")
    before = small.replay_buffer.reward_statistics()
    resumed = MAAC.load(tmp_path / "m", env=small_env(n_envs=2),
                        replay_buffer_kwargs=dict(reward_stats_over="all"))
    resumed.load_replay_buffer(tmp_path / "buffer.pkl")
    buf = resumed.replay_buffer
    assert buf.reward_stats_over == "all" and buf._rows_added == 15
    np.testing.assert_allclose(buf.reward_statistics()[0], before[0])
    fill_buffer(resumed, steps=10)  # wraps: 5 of the 15 rows overwritten, and still counted
    assert buf.full and buf._rows_added == 25
    assert buf.reward_statistics()[0].shape == (resumed.n_agents,)
    assert not np.allclose(buf.reward_statistics()[0], buf.agent_rewards.reshape(-1, resumed.n_agents).mean(0))


@pytest.mark.parametrize("optimize_memory_usage", [False, True])
def test_maac_resumed_with_a_larger_buffer_grows_the_loaded_one(tmp_path, optimize_memory_usage):
    from tests.maac.helpers import fill_buffer

    small = small_model(n_envs=2, buffer_size=100, optimize_memory_usage=optimize_memory_usage)
    fill_buffer(small, steps=30)  # 30 of 50 rows
    small.save(tmp_path / "m")
    small.save_replay_buffer(tmp_path / "buffer.pkl")
    before = small.replay_buffer
    big = MAAC.load(tmp_path / "m", env=small_env(n_envs=2), buffer_size=300)  # as a resume with -params would
    big.load_replay_buffer(tmp_path / "buffer.pkl")
    after = big.replay_buffer
    assert after.buffer_size == 150 and after.pos == 30 and not after.full
    for name in after._row_arrays():
        assert getattr(after, name).shape[0] == 150
        np.testing.assert_array_equal(getattr(after, name)[:30], getattr(before, name)[:30])
    np.testing.assert_array_equal(after.reward_statistics()[0], before.reward_statistics()[0])
    np.random.seed(3)
    got = after.sample(16)
    np.random.seed(3)
    want = before.sample(16)  # the same rows: both draw from the 30 filled ones
    for x, y in zip(got, want):
        th.testing.assert_close(x, y, rtol=0, atol=0)
    fill_buffer(big, steps=40)  # 70 rows: past the old capacity of 50, nothing overwritten
    assert after.pos == 70 and not after.full
    np.testing.assert_array_equal(after.observations[:30], before.observations[:30])
    # a buffer loaded into a model with a smaller or equal buffer_size is kept as it is (SB3's behaviour)
    same = MAAC.load(tmp_path / "m", env=small_env(n_envs=2))
    same.load_replay_buffer(tmp_path / "buffer.pkl")
    assert same.replay_buffer.buffer_size == 50


def test_maac_a_wrapped_replay_buffer_refuses_to_grow():
    from tests.maac.helpers import fill_buffer

    model = small_model(n_envs=2, buffer_size=20)
    fill_buffer(model, steps=15)  # 10 rows: wrapped
    assert model.replay_buffer.full
    with pytest.raises(ValueError, match="cannot grow"):
        model.replay_buffer.grow(100)


def test_maac_zip_records_its_world_and_evaluation_reads_it(tmp_path):
    from maac_sb3 import MAAC
    from maac_sb3.common import ForagingVecEnv
    from maac_sb3.harness.runs import evaluation_env_kwargs, model_world

    env = ForagingVecEnv(2, "ForagingSemiClustered-v0", seed=0, n_resources=48, max_steps=50, site_memory=True)
    model = MAAC("MlpPolicy", env, buffer_size=2000, batch_size=32, learning_starts=32)
    assert model.world["n_resources"] == 48 and model.world["site_memory"] is True
    model.save(tmp_path / "m.zip")
    assert MAAC.load(tmp_path / "m.zip").world == model.world  # the zip keeps it
    assert model_world(str(tmp_path / "m.zip")) == model.world  # readable without loading the model
    # a model file alone: tested in the env id's world (256 resources), with the robots it trained with
    kwargs = evaluation_env_kwargs("maac", None, "ForagingSemiClustered-v0", None, 1000, str(tmp_path / "m.zip"))
    assert kwargs["site_memory"] is True and "n_resources" not in kwargs and kwargs["max_steps"] == 1000


def test_maac_replay_buffer_stores_observations_once_and_keeps_episode_ends():
    # optimize_memory_usage keeps one copy of each observation and the final observation of every episode
    # aside: with time limits (which SB3 refuses with its flag) it samples what the plain buffer samples
    import pickle

    from maac_sb3.maac.buffers import MAACReplayBuffer

    env = small_env(n_envs=3, seed=4, max_steps=7)
    plain, shared = (MAACReplayBuffer(150, env.observation_space, env.action_space, "cpu", n_envs=3,
                                      optimize_memory_usage=flag) for flag in (False, True))
    assert not hasattr(shared, "next_observations") and shared.handle_timeout_termination
    rng = np.random.default_rng(0)
    obs = env.reset()

    def same_samples(buffers, indices):
        for inds in indices:
            got = []
            for b in buffers:
                np.random.seed(7)
                got.append(b._get_samples(inds))
            for other in got[1:]:
                for x, y in zip(got[0], other):
                    th.testing.assert_close(x, y, rtol=0, atol=0)

    ends = 0
    for t in range(130):  # 50 rows: the buffer wraps more than twice
        actions = rng.integers(0, 5, (3, env.config.n_agents))
        new_obs, rewards, dones, infos = env.step(actions)
        next_obs = new_obs.copy()
        for i in np.flatnonzero(dones):  # what SB3's _store_transition stores
            next_obs[i] = infos[i]["terminal_observation"]
        ends += dones.sum()
        for b in (plain, shared):
            b.add(obs, next_obs, actions, rewards, dones, infos)
        obs = new_obs
        if t == 30:  # not yet full: every filled row, and a pickled copy samples the same
            same_samples([plain, shared, pickle.loads(pickle.dumps(shared))], [np.arange(31)])
    assert shared.full and ends > 40 and shared.timeouts.sum() > 0
    valid = np.array([r for r in range(50) if r != shared.pos])  # the row at pos holds the newest next obs
    same_samples([plain, shared], [valid, valid[::-1]])
    # SB3's learn() marks the last transition done when it starts again with the flag on (its issue #46); the
    # next add keeps that transition's true next observation, so it still samples as the plain buffer's
    last = (shared.pos - 1) % 50
    shared.dones[last] = 1.0
    fresh = env.reset()
    actions = rng.integers(0, 5, (3, env.config.n_agents))
    new_obs, rewards, dones, infos = env.step(actions)
    for b in (plain, shared):
        b.add(fresh, new_obs, actions, rewards, dones, infos)
    same_samples([plain, shared], [np.array([last, (last + 1) % 50])])
    assert len(shared.final_observations) <= 3 * 50 // 7 + 6  # one per finished episode still in the buffer
    assert shared.observations.nbytes + sum(v.nbytes for v in shared.final_observations.values()) \
        < 0.7 * (plain.observations.nbytes + plain.next_observations.nbytes)
