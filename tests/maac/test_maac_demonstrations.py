"""MAAC started from a demonstrator (maac_sb3/maac/demonstrations.py): stored transitions, cloned actors, a critic
that warms up before the policies move."""

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.vec_env import VecMonitor

from maac_sb3 import MAAC
from maac_sb3.scripted import Lookahead, Reactive
from tests.maac.helpers import small_env, small_model

PLAN = dict(search_plan=True, search_plan_gap_m=0.4, search_plan_hit_m=0.2)  # a plan that fits the 3 m arena


def demo_model(env=None, **kw):
    kw = {"demonstrator": "reactive", "demo_transitions": 4000, "demo_epochs": 40, "batch_size": 256, **kw}
    return small_model(env=env or small_env(4, **PLAN), **kw)


def actor_state(model):
    return {k: v.clone() for k, v in model.actor.state_dict().items()}


def test_the_cloned_actors_act_as_the_demonstrator_on_worlds_they_did_not_see():
    model = demo_model()
    model.demonstrate()
    assert model.replay_buffer.n_transitions() == 4000 and model.num_timesteps == 0
    assert model.demo_accuracy > 0.9
    for a, b in zip(model.actor_target.parameters(), model.actor.parameters()):
        assert th.equal(a, b)
    env = small_env(8, seed=123, **PLAN)
    demo = Reactive(config=env.config)
    obs, agree = env.reset(), []
    for _ in range(100):  # the rollout policy (BatchNorm's running statistics) against the demonstrator
        ours, _ = model.predict(obs, deterministic=True)
        theirs, _ = demo.predict(obs)
        agree.append(np.mean(ours == theirs))
        obs, *_ = env.step(theirs)
    assert np.mean(agree) > 0.85, np.mean(agree)


def test_the_lookahead_demonstrator_demonstrates_its_own_moves():
    model = demo_model(demonstrator="lookahead", demo_transitions=400)
    obs, actions = model._demonstrations()
    assert obs.shape[0] == actions.shape[0] == 400  # one row per transition: 100 vector steps of 4 envs
    ours, _ = Lookahead(config=model.env.config).predict(obs)
    np.testing.assert_array_equal(actions, ours)  # with the plan its choice is deterministic
    assert np.mean(actions != Reactive(config=model.env.config).predict(obs)[0]) > 0.05  # and not the axis rule's


def test_the_critic_warms_up_before_the_policies_move_and_learn_demonstrates_once(tmp_path):
    monitor = VecMonitor(small_env(4, **PLAN))
    model = demo_model(monitor, critic_warmup=30, learning_starts=0)  # SB3's learning_starts: the model's own steps
    model.learn(24)  # 6 vector steps of 4 envs, one round each: all within the warm-up
    assert model._n_updates == 6 and model.demo_accuracy is not None
    assert monitor.episode_count == 0  # the demonstrations' 80 episodes ran in the bare env, not logged as its own
    cloned, critic = actor_state(model), {k: v.clone() for k, v in model.critic.state_dict().items()}
    model.learn(60, reset_num_timesteps=False)  # rounds 7..21: the critic moves, the actors do not
    after = actor_state(model)
    assert all(th.equal(cloned[k], after[k]) for k in cloned if "running" not in k)
    assert any(not th.equal(critic[k], v) for k, v in model.critic.state_dict().items())
    model.save(tmp_path / "m.zip")
    stored = model.replay_buffer.n_transitions()
    loaded = MAAC.load(tmp_path / "m.zip", env=small_env(4, **PLAN))
    assert loaded.demo_accuracy == model.demo_accuracy and loaded.critic_warmup == 30
    loaded.replay_buffer = model.replay_buffer
    loaded.learn(60, reset_num_timesteps=False)  # past the warm-up: the actors move; no second demonstration
    assert loaded.replay_buffer.n_transitions() == stored + 60
    moved = actor_state(loaded)
    assert any(not th.equal(cloned[k], moved[k]) for k in cloned if "running" not in k)


def test_demonstrations_run_in_another_world_of_the_same_robots():
    model = demo_model(demo_env_kwargs=dict(n_resources=10, max_steps=20), demo_transitions=400)
    model.demonstrate()  # 100 vector steps of 20-step episodes: 5 episodes per env, each ended in the buffer
    rb = model.replay_buffer
    assert rb.n_transitions() == 400 and rb.dones[:100].sum() == 5 * 4
    with pytest.raises(ValueError, match="changes what the robots observe"):
        demo_model(demo_env_kwargs=dict(n_observed_resources=3)).demonstrate()


def test_the_cloning_term_pulls_towards_the_demonstrations_which_a_loaded_model_regenerates(tmp_path):
    model = demo_model(demo_bc_weight=1.0, learning_starts=0, demo_transitions=800)
    model.learn(8)
    assert model._n_updates == 2 and model._demo_obs.shape[0] == 800
    batch = model.prepare_batch(model.replay_buffer.sample(64))
    th.manual_seed(0)
    with_term = model.policy_objective(batch)[0]
    model.demo_bc_weight = 0.0
    th.manual_seed(0)
    without = model.policy_objective(batch)[0]
    model.demo_bc_weight = 1.0
    assert th.all(with_term > without)  # a cross-entropy is positive
    model.save(tmp_path / "m.zip")
    loaded = MAAC.load(tmp_path / "m.zip", env=small_env(4, **PLAN))
    assert loaded._demo_obs is None and loaded.demo_bc_weight == 1.0
    loaded.demo_bc_loss()  # regenerated, not stored again: the same demonstrations
    assert th.equal(loaded._demo_obs, model._demo_obs) and th.equal(loaded._demo_actions, model._demo_actions)
    assert loaded.replay_buffer.n_transitions() == 0


def test_noisy_demonstrations_store_the_random_actions_and_clone_the_demonstrators_choices():
    from maac_sb3.maac import demonstrations as D

    model = demo_model()
    env = model.get_env()
    demo = Reactive(config=env.config)
    obs, chosen = D.collect(env, demo, 400, model.replay_buffer, noise=0.5, seed=1)
    np.testing.assert_array_equal(chosen, demo.predict(obs)[0])  # what the actors are cloned to
    done = model.replay_buffer.actions[:100].reshape(chosen.shape)  # what was done and stored
    assert 0.3 < np.mean(done != chosen) < 0.5  # half of them random, a fifth of those the same action


@pytest.mark.parametrize("field,value", [("demonstrator", "oracle"), ("demo_transitions", 0), ("critic_warmup", -1),
                                         ("demo_env_kwargs", "big"), ("demo_noise", 1.5),
                                         ("demo_bc_weight", 1.0)])
def test_bad_demonstration_settings_are_refused_by_name(field, value):
    with pytest.raises(ValueError, match=f"MAAC.{field}={value!r} is not allowed"):
        small_model(**{field: value})
