import numpy as np
import pytest
from stable_baselines3.common.evaluation import evaluate_policy

from maac_sb3.common import ForagingVecEnv
from maac_sb3.scripted import DDSA, ParameterError, run_episodes
from maac_sb3.scripted.ddsa import RETURN_TO_NEST, RETURN_TO_SEARCH, SEARCHING, spiral_corners

from .helpers import ObservationOnlyVecEnv, scene, velocity_config


def test_ddsa_corner_sequence_robot1_of_6():
    corners = spiral_corners(1, 6, 3)
    assert corners[:9] == [(0, 1), (1, 1), (1, -1), (-1, -1), (-1, 7), (7, 7), (7, -7), (-7, -7), (-7, 13)]


def test_ddsa_state_walks_the_same_corners():
    """Consuming moves one by one from the state gives the analytic corners, in units of g."""
    model = DDSA(velocity_config(), gap_m=0.18)
    s = model.initial_state(1)
    seen, legs = [], []
    for _ in range(200):
        legs.append(int(s.leg[0, 0]))
        seen.append(tuple(np.rint(s.waypoint[0, 0] / 0.18).astype(int)))
        s.advance(np.array([0]))  # agent 0 = robot 1
    # the reset already made the first move, (0, 1), which ends robot 1's one-move N leg
    turns = [seen[0]] + [seen[t] for t in range(1, len(seen)) if legs[t] != legs[t - 1]]
    assert turns[:8] == spiral_corners(1, 6, 2)


def test_ddsa_every_track_is_driven_by_exactly_one_robot():
    n, circuits = 6, 6
    owners = {}
    for i in range(1, n + 1):
        pts = [(0, 0)] + spiral_corners(i, n, circuits)
        for (x0, y0), (x1, y1) in zip(pts, pts[1:]):
            track = ("y", y0) if y0 == y1 else ("x", x0)
            owners.setdefault(track, set()).add(i)
    for m in range(1, 4 * n):  # tracks well inside what 6 circuits reach on every side
        for axis in ("x", "y"):
            for coord in (m, -m):
                assert owners[(axis, coord)] == {(m - 1) % n + 1}, (axis, coord)


def test_ddsa_returns_to_the_find_point_and_resumes():
    model = DDSA(velocity_config("ForagingClustered-v0", max_steps=1000))
    env = ForagingVecEnv(1, config=model.config, seed=2)
    obs = env.reset()
    state, found, log = None, {}, []
    for t in range(1000):
        prev_mode = None if state is None else state.mode.copy()
        actions, state = model.predict(obs, state, episode_start=np.array([t == 0]))
        for a in range(model.n_agents):
            if a not in found and prev_mode is not None and state.mode[0, a] == RETURN_TO_NEST \
                    and prev_mode[0, a] == SEARCHING:
                found[a] = (obs[0, a, 0:2].copy(), state.waypoint[0, a].copy(), t)
        log.append((state.mode.copy(), obs[0, :, 0:2].copy(), state.waypoint.copy()))
        obs, _, _, infos = env.step(actions)
    assert found and infos[0]["collected"] > 0
    for a, (spot, waypoint, t0) in found.items():
        modes = [m[0, a] for m, _, _ in log[t0:]]
        assert RETURN_TO_SEARCH in modes, "never headed back out"
        t_back = t0 + modes.index(RETURN_TO_SEARCH)
        resumed = [t for t in range(t_back, len(log)) if log[t][0][0, a] == SEARCHING]
        if not resumed:
            continue  # the episode ended on the way back
        t1 = resumed[0]
        assert np.linalg.norm(log[t1][1][a] - spot) < model.return_tolerance_m + 1e-6
        trip = [log[t][2][0, a] for t in range(t0, t1)]
        assert all(np.allclose(w, waypoint) for w in trip), "the stored waypoint changed during the trip"
        if not np.allclose(log[t1][2][0, a], waypoint):  # already within the hit radius: the next move
            assert np.linalg.norm(log[t1][1][a] - waypoint) < model.hit_radius_m


def _at_top_wall(edge_mode):
    """Robot 1 on the N leg of circuit 5 (x = -25 g), standing on its waypoint at y = 27 g, the last
    lattice row inside the arena; the leg goes on to 31 g, the rest of circuit 5 lies outside."""
    config = velocity_config()
    model = DDSA(config, edge_mode=edge_mode, gap_m=0.18)
    s = model.initial_state(1)
    s.circuit[0, 0], s.leg[0, 0], s.moves_done[0, 0] = 5, 0, 52
    s.waypoint[0, 0] = (-25 * 0.18, 27 * 0.18)
    obs = scene(config, pos=np.array([s.waypoint[0, 0]] + [[3.0, 0.0]] * 5))
    _, s = model.predict(obs, s)
    return s, config.wall_limit_m


def test_ddsa_argos_edge_rule_uses_up_the_leg_at_the_wall():
    s, R = _at_top_wall("argos")
    # the remaining N moves are consumed standing at the wall; the E leg then runs from the robot's spot
    assert (s.circuit[0, 0], s.leg[0, 0], s.moves_done[0, 0]) == (5, 1, 1)
    np.testing.assert_allclose(s.waypoint[0, 0], (-24 * 0.18, 27 * 0.18))


def test_ddsa_clean_edge_mode_skips_outside_moves_and_restarts():
    s, R = _at_top_wall("clean")
    # E, S and W legs of circuit 5 lie outside and circuit 6 starts outside: the spiral starts again
    assert (s.circuit[0, 0], s.leg[0, 0], s.moves_done[0, 0]) == (0, 0, 0)
    np.testing.assert_allclose(s.waypoint[0, 0], (0.0, 0.0))


def test_ddsa_validates_its_parameters():
    with pytest.raises(ParameterError, match=r"DDSA.gap_m=0.5 .*\[0.001, 0.2\]"):
        DDSA(velocity_config(), gap_m=0.5)
    with pytest.raises(ParameterError, match="edge_mode='wavy'.*'argos', 'clean'"):
        DDSA(velocity_config(), edge_mode="wavy")


def test_ddsa_needs_velocity_actions():
    from maac_sb3.common import config_for
    from maac_sb3.scripted import ScriptedModelError

    with pytest.raises(ScriptedModelError, match="action_mode='discrete'"):
        DDSA(config_for("ForagingRandom-v0"))


def test_ddsa_sees_only_observations():
    """The same episode through a VecEnv that exposes nothing but observations."""
    model = DDSA(velocity_config("ForagingRandom-v0", max_steps=150))
    plain = run_episodes(model, [5, 6])
    hidden = ObservationOnlyVecEnv(ForagingVecEnv(2, config=model.config))
    with pytest.raises(AttributeError):
        hidden.world  # noqa: B018
    hidden.venv._seeds = [5, 6]
    obs, state, total = hidden.reset(), None, np.zeros(2)
    starts = np.ones(2, bool)
    for _ in range(150):
        actions, state = model.predict(obs, state, starts)
        obs, _, starts, infos = hidden.step(actions)
        total = np.where(starts, [i["collected"] for i in infos], total)
    np.testing.assert_array_equal(total, plain.collected)


def test_ddsa_with_evaluate_policy_and_single_obs():
    config = velocity_config("ForagingRandom-v0", max_steps=60)
    model = DDSA(config)
    env = ForagingVecEnv(2, config=config, seed=0)
    mean, std = evaluate_policy(model, env, n_eval_episodes=4, warn=False)
    assert np.isfinite(mean)
    obs = env.reset()
    action, state = model.predict(obs[0])
    assert action.shape == (6, 2) and np.all(np.linalg.norm(action, axis=-1) <= config.max_speed_per_step_m + 1e-6)


def test_ddsa_is_deterministic_and_collects():
    model = DDSA(velocity_config("ForagingSemiClustered-v0", max_steps=300))
    a, b = run_episodes(model, [1, 2, 3]), run_episodes(model, [1, 2, 3])
    np.testing.assert_array_equal(a.collected, b.collected)
    assert (a.collected > 0).all()
    assert (np.diff(a.collected_at, axis=1) >= 0).all()
