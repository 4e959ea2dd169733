import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import parallel_api_test, parallel_seed_test

import mpe_foraging
from mpe_foraging.gym_env import ForagingEnv
from mpe_foraging.parallel_env import ForagingParallelEnv, parallel_env

IDS = list(mpe_foraging.ENV_IDS)


@pytest.mark.parametrize("env_id", IDS)
def test_gym_make_and_check_env(env_id):
    env = gym.make(env_id, max_steps=50)
    assert env.observation_space.shape == (6, 50)
    assert list(env.action_space.nvec) == [5] * 6
    check_env(env.unwrapped, skip_render_check=False)


def test_check_env_velocity_mode():
    env = ForagingEnv(action_mode="velocity", max_steps=30, render_mode="rgb_array")
    assert env.action_space.shape == (6, 2)
    check_env(env)


def test_module_prefixed_id():
    env = gym.make("mpe_foraging:ForagingClustered-v0")
    assert env.unwrapped.config.layout == "clustered"


def test_env_kwargs_override_and_are_validated():
    env = gym.make("ForagingRandomBlocks-v0", n_agents=3, max_steps=7)
    assert env.unwrapped.config.n_blocks == 12 and env.observation_space.shape == (3, 5 + 6 + 21 + 9)
    with pytest.raises(mpe_foraging.ConfigError, match="n_agents"):
        gym.make("ForagingRandom-v0", n_agents=0)
    with pytest.raises(mpe_foraging.ConfigError, match="unknown ForagingConfig field.*'robots'"):
        gym.make("ForagingRandom-v0", robots=3)
    with pytest.raises(ValueError, match="render_mode='video'"):
        gym.make("ForagingRandom-v0", render_mode="video")


def test_episode_truncates_at_max_steps_and_step_needs_reset():
    env = gym.make("ForagingSemiClustered-v0", max_steps=5, metrics_interval=2)
    env.reset(seed=1)
    for t in range(5):
        obs, r, term, trunc, info = env.step(env.action_space.sample())
    assert trunc and not term and info["step"] == 5
    assert set(info["collected_at"]) == {2, 4} and info["agent_rewards"].shape == (6,)
    assert r == pytest.approx(info["agent_rewards"].sum(), rel=1e-5)
    with pytest.raises(gym.error.ResetNeeded):
        env.unwrapped.step(env.action_space.sample())


def test_terminates_when_everything_is_collected():
    env = ForagingEnv(n_resources=1, layout="random", max_steps=100000, n_agents=1)
    env.reset(seed=3)
    w = env.world
    w.state.res_pos[0, 0] = w.state.pos[0, 0] + np.array([0.05, 0.0], np.float32)
    w.observe()
    _, _, term, trunc, info = env.step(np.array([0]))
    assert info["pickups"] == 1 and not term
    w.state.pos[0, 0] = [0.3, 0.0]
    _, _, term, trunc, info = env.step(np.array([0]))
    assert term and not trunc and info["collected"] == 1
    # checkpoints not reached yet are filled in: nothing can change after the last resource is in
    assert len(info["collected_at"]) == 1000 and set(info["collected_at"].values()) == {1}


def test_parallel_api_and_seed():
    parallel_api_test(parallel_env(max_steps=40), num_cycles=100)
    parallel_seed_test(lambda: parallel_env(max_steps=40, layout="clustered"))
    parallel_api_test(parallel_env(max_steps=20, action_mode="velocity", n_blocks=12), num_cycles=30)


def test_parallel_env_missing_action_is_an_error():
    env = ForagingParallelEnv(max_steps=10)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="missing for agents \\['agent_5'\\]"):
        env.step({f"agent_{i}": 0 for i in range(5)})


def test_same_seed_same_trajectory_in_every_view():
    from maac_sb3.common import ForagingVecEnv

    seed, steps = 11, 60
    rng = np.random.default_rng(0)
    actions = rng.integers(0, 5, (steps, 6))
    genv = gym.make("ForagingSemiClustered-v0", max_steps=1000)
    penv = parallel_env(layout="semi_clustered", max_steps=1000)
    venv = ForagingVecEnv(3, "ForagingSemiClustered-v0", max_steps=1000)
    venv.seed(seed)
    g_obs, _ = genv.reset(seed=seed)
    p_obs, _ = penv.reset(seed=seed)
    v_obs = venv.reset()
    np.testing.assert_array_equal(g_obs, np.stack([p_obs[a] for a in penv.possible_agents]))
    np.testing.assert_array_equal(g_obs, v_obs[0])
    assert not np.array_equal(v_obs[0], v_obs[1]), "world i is seeded with seed + i"
    for t in range(steps):
        g_obs, g_r, *_ , g_info = genv.step(actions[t])
        p_obs, p_r, *_ = penv.step({a: actions[t, i] for i, a in enumerate(penv.possible_agents)})
        v_obs, v_r, _, v_info = venv.step(np.stack([actions[t]] * 3))
        np.testing.assert_array_equal(g_obs, np.stack([p_obs[a] for a in penv.possible_agents]))
        np.testing.assert_array_equal(g_obs, v_obs[0])
        np.testing.assert_array_equal(g_info["agent_rewards"], [p_r[a] for a in penv.possible_agents])
        np.testing.assert_array_equal(g_info["agent_rewards"], v_info[0]["agent_rewards"])
        assert g_r == pytest.approx(v_r[0], rel=1e-6)


def test_rendering_rgb_array_and_png(tmp_path):
    env = gym.make("ForagingRandomBlocks-v0", render_mode="rgb_array", render_size=200)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (200, 200, 3) and frame.dtype == np.uint8
    colours = {tuple(c) for c in frame.reshape(-1, 3)}
    from mpe_foraging import rendering as R
    for c in (R.NEST, R.RESOURCE, R.AGENT, R.BLOCK):
        assert c in colours
    env.unwrapped.world.state.held[0, 0] = 3
    assert R.AGENT_HOLDING in {tuple(c) for c in env.render().reshape(-1, 3)}
    R.write_png(tmp_path / "f.png", frame)
    assert (tmp_path / "f.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_render_human_with_dummy_video(monkeypatch):
    pytest.importorskip("pygame")
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    env = gym.make("ForagingRandom-v0", render_mode="human", render_size=120, max_steps=3)
    env.reset(seed=0)
    env.step(env.action_space.sample())
    env.close()
