"""One contract for every algorithm we ship, as SB3's tests hold each of theirs to one: a model trains (or is
built), saves, loads through the harness, predicts the same joint actions before and after, and the evaluation
harness runs it on seeded test worlds with the same numbers twice."""

import numpy as np
import pytest

from maac_sb3.common.vec_env import ForagingVecEnv
from maac_sb3.evaluate import evaluate
from maac_sb3.zoo import harness_env_kwargs, load_for_predict, make_venv, SharedPolicy

ENV = "ForagingSemiClustered-v0"
WORLD = {"max_steps": 50, "n_resources": 48}


def build(algo: str):
    """A model of ``algo``, trained for a few hundred transitions where it learns."""
    if algo == "maac":
        from maac_sb3 import MAAC

        model = MAAC("MlpPolicy", make_venv(algo, ENV, 4, seed=0, env_kwargs=WORLD), batch_size=64,
                     learning_starts=64, buffer_size=2000, seed=0)
        return model.learn(400)
    if algo == "ppo":
        from stable_baselines3 import PPO

        model = PPO("MlpPolicy", make_venv(algo, ENV, 1, seed=0, env_kwargs=WORLD), n_steps=64, batch_size=64,
                    n_epochs=1, seed=0)
        return model.learn(384)
    from maac_sb3 import scripted

    config = ForagingVecEnv(1, ENV, **harness_env_kwargs(algo, WORLD)).config
    return getattr(scripted, algo.upper())(config, seed=0)  # a seeded model evaluates the same every time


@pytest.mark.parametrize("algo", ["maac", "ppo", "cpfa", "ddsa"])
def test_save_load_predict_evaluate(tmp_path, algo):
    model = build(algo)
    path = tmp_path / f"{algo}.zip"
    model.save(path)
    loaded = load_for_predict(algo, str(path))

    env = ForagingVecEnv(3, ENV, seed=5, **harness_env_kwargs(algo, WORLD))
    obs = env.reset()
    # the scripted controllers keep a memory and draw their random walks from it: both start from the same one
    state = (lambda m: m.initial_state(3, seed=0) if algo in ("cpfa", "ddsa") else None)
    before = (SharedPolicy(model) if algo == "ppo" else model).predict(obs, state=state(model),
                                                                       deterministic=True)[0]
    after = loaded.predict(obs, state=state(loaded), deterministic=True)[0]
    assert np.asarray(after).shape == np.asarray(before).shape == (3, env.config.n_agents, *(
        (2,) if env.config.action_mode == "velocity" else ()))
    np.testing.assert_array_equal(np.asarray(after), np.asarray(before))
    assert env.action_space.contains(np.asarray(after)[0])

    runs = [evaluate(algo, str(path), None, ENV, episodes=2, max_steps=100, seed=1000, progress=False)
            for _ in range(2)]
    for res in runs:
        assert res.collected_at.shape == (2, 1) and np.all(res.collected_at <= res.ceiling_at)
    np.testing.assert_array_equal(runs[0].collected_at, runs[1].collected_at)  # seeded and deterministic
