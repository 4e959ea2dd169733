import json
import math
import zipfile

import numpy as np
import pytest
from scipy.stats import poisson
from stable_baselines3.common.evaluation import evaluate_policy

from maac_sb3.common import ForagingVecEnv
from maac_sb3.scripted import (CPFA, DDSA, PRESETS, CPFAParams, ParameterError, ScriptedModelError, poisson_cdf,
                               run_episodes)
from maac_sb3.scripted.cpfa import (DEPARTING, RETURNING, SEARCHING, SURVEYING, pheromone_weight)
from maac_sb3.scripted.base import WALL_TURN_RAD

from .helpers import ObservationOnlyVecEnv, scene, velocity_config

FAR = [3.0, 3.0]  # agent 1 parks out of the way in the synthetic scenes


def params(**kw):
    base = dict(p_s=0.0, p_r=0.0, omega=0.0, lambda_id=0.3, lambda_sf=0.0, lambda_lp=0.0, lambda_pd=0.03)
    return CPFAParams(**{**base, **kw})


def model_with(**kw):
    config = velocity_config("ForagingRandom-v0", n_agents=2)
    return CPFA(config, params=params(**kw), survey_steps=3, seed=0), config


def test_cpfa_poisson_cdf_values():
    assert poisson_cdf(0, 2.0) == pytest.approx(math.exp(-2))
    assert poisson_cdf(2, 1.0) == pytest.approx(math.exp(-1) * 2.5)
    assert poisson_cdf(5, 0.0) == pytest.approx(1.0)
    k, lam = np.arange(10)[:, None], np.array([0.5, 3.75, 4.27, 10.8, 20.0])[None]
    np.testing.assert_allclose(poisson_cdf(k, lam), poisson.cdf(k, lam), rtol=1e-12)


def test_cpfa_pheromone_decay_values():
    # lambda_pd per second, one env step = a 0.5 s decision: w = exp(-lambda * 0.5 * steps)
    assert pheromone_weight(10, 0.2) == pytest.approx(math.exp(-1.0))
    lam = 0.0336
    life = math.log(1000) / (lam * 0.5)  # steps until the weight reaches the 0.001 floor
    assert pheromone_weight(math.floor(life), lam) > 0.001 >= pheromone_weight(math.ceil(life), lam)


def test_cpfa_pheromone_is_removed_at_the_floor():
    model, config = model_with(lambda_sf=20.0, lambda_pd=2.0)  # lifetime ln(1000) / (2 * 0.5) = 6.9 steps
    s = model.initial_state(1)
    s.pher_pos[0, 0], s.pher_laid[0, 0], s.pher_active[0, 0] = (1.0, 1.0), 0, True
    home = np.zeros((1, 2), bool)
    home[0, 0] = True
    s.step[0] = 6
    follow, chosen = model._choose_pheromones(s, home, np.full((1, 2), 0.5))
    assert follow[0, 0] and np.allclose(chosen[0, 0], (1.0, 1.0))
    s.step[0] = 7
    follow, _ = model._choose_pheromones(s, home, np.full((1, 2), 0.5))
    assert not follow[0, 0] and not s.pher_active[0, 0]


def test_cpfa_pheromone_choice_is_weight_proportional():
    model, _ = model_with(lambda_pd=0.2)
    s = model.initial_state(1)
    s.pher_pos[0, :2] = [(1.0, 0.0), (0.0, 1.0)]
    s.pher_laid[0, :2] = [10, 0]  # weights 1 and exp(-1) at step 10
    s.pher_active[0, :2] = True
    s.step[0] = 10
    home = np.ones((1, 2), bool)
    u = np.random.default_rng(0).random((4000, 1, 2))
    picks = [model._choose_pheromones(s, home, ui)[1][0, 0, 0] for ui in u[:, :, :]]
    share = np.mean(np.array(picks) == 1.0)
    assert share == pytest.approx(1 / (1 + math.exp(-1)), abs=0.03)


def test_cpfa_departing_switches_to_search_with_p_s():
    model, config = model_with(p_s=1.0)
    obs = scene(config, pos=np.array([[0.7, 0.0], FAR]))
    action, s = model.predict(obs)
    assert s.mode[0, 0] == SEARCHING and np.linalg.norm(action[0, 0]) == pytest.approx(config.max_speed_per_step_m)
    model, _ = model_with(p_s=0.0)
    action, s = model.predict(obs)
    assert s.mode[0, 0] == DEPARTING
    to_target = s.target[0, 0] - obs[0, 0, 0:2]
    assert np.allclose(action[0, 0], 0.17 * to_target / np.linalg.norm(to_target), atol=1e-6)
    assert np.abs(s.target[0, 0]).max() == pytest.approx(config.wall_limit_m), "a boundary point"


def test_cpfa_uninformed_walk_and_wall_rule():
    model, config = model_with(p_s=1.0, omega=0.0)
    obs = scene(config, pos=np.array([[1.0, 1.0], FAR]))
    _, s = model.predict(obs)
    s.heading[0, 0] = 0.3
    action, s = model.predict(obs, s)  # omega = 0: straight on
    np.testing.assert_allclose(action[0, 0], 0.17 * np.array([math.cos(0.3), math.sin(0.3)]), atol=1e-6)
    R = config.wall_limit_m
    obs = scene(config, pos=np.array([[R - 0.05, 0.0], FAR]))
    s.heading[0, 0] = 0.0
    action, s = model.predict(obs, s)  # the step would leave the range: stand and turn 37.5 deg right
    assert np.allclose(action[0, 0], 0.0) and s.heading[0, 0] == pytest.approx(-WALL_TURN_RAD)


def test_cpfa_gives_up_with_p_r():
    model, config = model_with(p_s=1.0, p_r=1.0)
    obs = scene(config, pos=np.array([[2.0, 0.0], FAR]))
    _, s = model.predict(obs)  # starts searching (no give-up on the first search step)
    action, s = model.predict(obs, s)
    assert s.mode[0, 0] == RETURNING and not s.update_fidelity[0, 0]
    np.testing.assert_allclose(action[0, 0], (-0.17, 0.0), atol=1e-6)


def test_cpfa_find_survey_return_and_site_fidelity():
    model, config = model_with(p_s=1.0, lambda_sf=0.0, lambda_lp=0.0)  # F(k; 0) = 1: fidelity and a pheromone
    site = np.array([2.0, 1.0])
    obs = scene(config, pos=np.array([site, FAR]))
    _, s = model.predict(obs)
    near = [(0.1, 0.0), (0.0, -0.2), (0.15, 0.15), (0.5, 0.0)]  # 3 within 0.283 m, one beyond
    obs = scene(config, pos=np.array([site, FAR]), holding=np.array([1.0, 0.0]), resources=near)
    action, s = model.predict(obs, s)
    assert s.mode[0, 0] == SURVEYING and s.density[0, 0] == 4 and np.allclose(s.site[0, 0], site)
    assert np.allclose(action[0, 0], 0.0)
    for _ in range(2):
        action, s = model.predict(obs, s)
        assert s.mode[0, 0] == SURVEYING and np.allclose(action[0, 0], 0.0)
    action, s = model.predict(obs, s)  # three survey steps done: home
    assert s.mode[0, 0] == RETURNING
    np.testing.assert_allclose(action[0, 0], -0.17 * site / np.linalg.norm(site), atol=1e-6)
    # the world deposits at the nest: the holding flag falls
    obs = scene(config, pos=np.array([[0.5, 0.2], FAR]), holding=np.array([0.0, 0.0]))
    action, s = model.predict(obs, s)
    assert s.mode[0, 0] == DEPARTING and s.informed[0, 0] and np.allclose(s.target[0, 0], site)
    assert s.pher_active[0].sum() == 1 and np.allclose(s.pher_pos[0, np.argmax(s.pher_active[0])], site)
    # informed robots drive all the way, then search with the widest turns, whose std decays per step
    obs = scene(config, pos=np.array([site, FAR]))
    _, s = model.predict(obs, s)
    assert s.mode[0, 0] == SEARCHING and s.informed[0, 0] and s.search_t[0, 0] == 1
    _, s = model.predict(obs, s)
    assert s.search_t[0, 0] == 2


def test_cpfa_follows_a_pheromone_when_fidelity_fails():
    model, config = model_with(lambda_sf=20.0, lambda_lp=20.0)  # F(4; 20) ~ 1e-5: neither fires
    s = model.initial_state(1)
    s.pher_pos[0, 0], s.pher_active[0, 0] = (-2.0, 3.0), True
    s.mode[0, 0], s.prev_holding[0, 0], s.update_fidelity[0, 0], s.density[0, 0] = RETURNING, True, True, 4
    obs = scene(config, pos=np.array([[0.5, 0.0], FAR]))
    _, s = model.predict(obs, s)
    assert s.mode[0, 0] == DEPARTING and s.informed[0, 0] and np.allclose(s.target[0, 0], (-2.0, 3.0))
    assert s.pher_active[0].sum() == 1, "no pheromone laid"


def test_cpfa_after_giving_up_departs_uninformed_without_pheromones():
    model, config = model_with()
    s = model.initial_state(1)
    s.mode[0, 0], s.update_fidelity[0, 0] = RETURNING, False
    obs = scene(config, pos=np.array([[0.3, 0.3], FAR]))
    _, s = model.predict(obs, s)
    assert s.mode[0, 0] == DEPARTING and not s.informed[0, 0]
    assert np.abs(s.target[0, 0]).max() == pytest.approx(config.wall_limit_m)


def test_cpfa_validates_parameters():
    with pytest.raises(ParameterError, match=r"CPFAParams.p_s=1.5 is not allowed: must be a number in \[0, 1\]"):
        params(p_s=1.5)
    with pytest.raises(ParameterError, match=r"omega=13.0 .*\[0, 12.5664\] \(radians\)"):
        params(omega=13.0)
    with pytest.raises(ParameterError, match="lambda_pd=nan"):
        params(lambda_pd=float("nan"))
    with pytest.raises(ParameterError, match="one of the presets"):
        CPFA(velocity_config(), params="best")
    with pytest.raises(ParameterError, match="unknown: p_x"):
        CPFAParams.from_dict({**params().as_dict(), "p_x": 1})
    with pytest.raises(ParameterError, match=r"CPFA.mutation_prob=2 .*\[0, 1\]"):
        CPFA(velocity_config(), mutation_prob=2)
    with pytest.raises(ParameterError, match="population_size=1"):
        CPFA(velocity_config(), population_size=1)


def test_cpfa_presets_are_the_published_sets():
    assert PRESETS["fh16"].omega == pytest.approx(math.radians(7.0)) and PRESETS["fh16"].p_r == 0.001
    assert PRESETS["iant_power_law"].lambda_pd == pytest.approx(0.033607)
    assert CPFA(velocity_config("ForagingClustered-v0"), params="layout").params == PRESETS["iant_clustered"]


def test_cpfa_collects_reproducibly_and_sees_only_observations():
    config = velocity_config("ForagingSemiClustered-v0", max_steps=200)
    a = run_episodes(CPFA(config, seed=3), [1, 2])
    b = run_episodes(CPFA(config, seed=3), [1, 2])
    np.testing.assert_array_equal(a.collected, b.collected)
    assert (a.collected > 0).all()
    hidden = ObservationOnlyVecEnv(ForagingVecEnv(2, config=config))
    c = run_episodes(CPFA(config, seed=3), [1, 2], env=_Seedable(hidden))
    np.testing.assert_array_equal(c.collected, a.collected)


class _Seedable:
    """Lets run_episodes seed the wrapped worlds while the controller side sees only observations."""

    def __init__(self, hidden):
        self.hidden = hidden

    def __setattr__(self, name, value):
        if name == "_seeds":
            self.hidden.venv._seeds = value
        else:
            object.__setattr__(self, name, value)

    def reset(self):
        return self.hidden.reset()

    def step(self, actions):
        return self.hidden.step(actions)


def test_cpfa_with_evaluate_policy():
    config = velocity_config("ForagingRandom-v0", max_steps=50)
    model = CPFA(config, seed=0)
    mean, _ = evaluate_policy(model, ForagingVecEnv(2, config=config, seed=0), n_eval_episodes=4, warn=False)
    assert np.isfinite(mean)


@pytest.mark.parametrize("cls", [CPFA, DDSA], ids=["cpfa", "ddsa"])
def test_cpfa_ddsa_save_load_round_trip(cls, tmp_path):
    config = velocity_config("ForagingClustered-v0", max_steps=80)
    kw = {"params": "iant_random", "survey_steps": 4} if cls is CPFA else {"gap_m": 0.16, "edge_mode": "clean"}
    model = cls(config, seed=5, **kw)
    model.save(tmp_path / "m")
    assert (tmp_path / "m.zip").exists()
    loaded = cls.load(tmp_path / "m.zip", env=ForagingVecEnv(1, config=config))
    assert loaded.config == config
    for name in cls._saved_kwargs:
        assert getattr(loaded, name) == getattr(model, name)
    np.testing.assert_array_equal(run_episodes(loaded, [4]).collected,
                                  run_episodes(cls.load(tmp_path / "m"), [4]).collected)


def test_cpfa_ddsa_load_refuses_bad_files(tmp_path):
    config = velocity_config()
    CPFA(config).save(tmp_path / "good.zip")
    raw = (tmp_path / "good.zip").read_bytes()
    (tmp_path / "cut.zip").write_bytes(raw[: len(raw) // 2])
    with pytest.raises(ScriptedModelError, match="not a readable zip file"):
        CPFA.load(tmp_path / "cut.zip")
    (tmp_path / "noise.zip").write_bytes(b"not a zip at all")
    with pytest.raises(ScriptedModelError, match="not a readable zip file"):
        CPFA.load(tmp_path / "noise.zip")
    with zipfile.ZipFile(tmp_path / "sb3.zip", "w") as zf:  # the shape of an SB3 model file
        zf.writestr("data", "{}")
        zf.writestr("policy.pth", b"")
    with pytest.raises(ScriptedModelError, match="looks like an SB3 model"):
        CPFA.load(tmp_path / "sb3.zip")
    with pytest.raises(ScriptedModelError, match="holds a CPFA model, not a DDSA"):
        DDSA.load(tmp_path / "good.zip")
    payload = json.loads(zipfile.ZipFile(tmp_path / "good.zip").read("data.json"))
    for name, change, message in [("newer", {"format_version": 99}, "format_version 99"),
                                  ("bad_params", {"kwargs": {**payload["kwargs"], "params": {
                                      **payload["kwargs"]["params"], "p_r": 7}}}, r"p_r=7"),
                                  ("bad_world", {"config": {**payload["config"], "n_agents": 0}}, "n_agents=0"),
                                  ("foreign", {"format": "something.else"}, "not a maac_sb3 scripted model")]:
        with zipfile.ZipFile(tmp_path / f"{name}.zip", "w") as zf:
            zf.writestr("data.json", json.dumps({**payload, **change}))
        with pytest.raises((ScriptedModelError, ParameterError), match=message):
            CPFA.load(tmp_path / f"{name}.zip")
    with pytest.raises(ScriptedModelError, match="no such model file"):
        CPFA.load(tmp_path / "missing.zip")
    with pytest.raises(ScriptedModelError, match="does not match"):
        CPFA.load(tmp_path / "good.zip", env=ForagingVecEnv(1, "ForagingRandom-v0", action_mode="velocity", n_agents=4))
