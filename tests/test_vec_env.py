import numpy as np
import pytest
from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor, VecNormalize

import gymnasium as gym
from maac_sb3.common import ForagingVecEnv


def test_autoreset_terminal_observation_and_timelimit():
    env = ForagingVecEnv(4, "ForagingRandom-v0", seed=3, max_steps=10)
    obs = env.reset()
    assert obs.shape == (4, 6, 50) and env.observation_space.shape == (6, 50)
    for t in range(10):
        obs, rew, done, infos = env.step(np.stack([env.action_space.sample() for _ in range(4)]))
        assert rew.shape == (4,) and rew.dtype == np.float32
        for i in range(4):
            assert rew[i] == pytest.approx(infos[i]["agent_rewards"].sum(), rel=1e-5, abs=1e-5)
    assert done.all()
    for i in range(4):
        assert infos[i]["TimeLimit.truncated"] is True
        assert infos[i]["terminal_observation"].shape == (6, 50)
        assert infos[i]["step"] == 10
    # the returned observation is the next episode's first: agents back on the start ring
    assert np.allclose(np.linalg.norm(obs[:, :, 0:2], axis=-1), env.config.start_radius_m, atol=1e-5)
    assert not np.allclose(infos[0]["terminal_observation"], obs[0])


def test_matches_dummy_vec_env_of_gym_envs():
    n, seed = 2, 5
    venv = ForagingVecEnv(n, "ForagingClustered-v0", seed=seed, max_steps=15)
    denv = DummyVecEnv([lambda: gym.make("ForagingClustered-v0", max_steps=15)] * n)
    denv.seed(seed)
    np.testing.assert_array_equal(venv.reset(), denv.reset())
    rng = np.random.default_rng(1)
    for t in range(40):  # crosses two autoresets
        a = rng.integers(0, 5, (n, 6))
        vo, vr, vd, vi = venv.step(a)
        do, dr, dd, di = denv.step(a)
        np.testing.assert_array_equal(vo, do)
        np.testing.assert_allclose(vr, dr, rtol=1e-6)
        np.testing.assert_array_equal(vd, dd)
        for x, y in zip(vi, di):
            if "terminal_observation" in y:
                np.testing.assert_array_equal(x["terminal_observation"], y["terminal_observation"])
                assert x["TimeLimit.truncated"] == y["TimeLimit.truncated"]


def test_vec_monitor_and_normalize():
    env = VecNormalize(VecMonitor(ForagingVecEnv(3, seed=0, max_steps=20)), norm_reward=False)
    env.reset()
    episodes = []
    for _ in range(20):
        _, _, done, infos = env.step(np.stack([env.action_space.sample() for _ in range(3)]))
        episodes += [i["episode"] for i in infos if "episode" in i]
    assert len(episodes) == 3 and all(e["l"] == 20 for e in episodes)
    assert env.obs_rms.mean.shape == (6, 50)


def test_bad_env_id_and_kwargs():
    with pytest.raises(gym.error.NameNotFound, match="valid ids: ForagingRandom-v0"):
        ForagingVecEnv(2, "ForagingNope-v0")
    from mpe_foraging import ActionError, ConfigError
    with pytest.raises(ConfigError, match="max_steps"):
        ForagingVecEnv(2, max_steps=-3)
    env = ForagingVecEnv(2, seed=0)
    env.reset()
    with pytest.raises(ActionError, match="shape"):
        env.step(np.zeros((3, 6), int))


def test_seed_list_and_render():
    env = ForagingVecEnv(2, seed=0, render_mode="rgb_array", render_size=64)
    assert env.seed(7) == [7, 8]
    env.reset()
    imgs = env.get_images()
    assert len(imgs) == 2 and imgs[0].shape == (64, 64, 3)
    assert env.get_attr("render_mode") == ["rgb_array", "rgb_array"]
    assert env.env_is_wrapped(VecMonitor) == [False, False]
