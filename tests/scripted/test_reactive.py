"""The reactive foragers' steering against hand-computed cases (maac_sb3/scripted/reactive.py)."""

import numpy as np
import pytest

from maac_sb3.scripted import Lookahead, Reactive
from maac_sb3.scripted.reactive import (HOME, MINUS_X, MINUS_Y, PLUS_X, PLUS_Y, RESOURCE, SITE, WAYPOINT,
                                        goal_zone, lookahead_moves, next_velocity, shortfall)
from mpe_foraging import ForagingConfig, ObservationLayout


def plan_obs(cfg, n_agents):
    return np.zeros((1, n_agents, ObservationLayout.from_config(cfg).dim), np.float32)


def test_goals_name_home_the_nearest_resource_or_the_waypoint_and_what_follows():
    cfg = ForagingConfig(search_plan=True)
    L = ObservationLayout.from_config(cfg)
    obs = plan_obs(cfg, 3)
    obs[0, :, :2] = [[2.0, 0.5], [1.0, 1.0], [-1.0, 0.0]]
    obs[0, 0, L.own_holding] = 1
    obs[0, 1, L.resources][:3] = [0.1, -0.3, 1.0]
    obs[0, :, L.plan] = [[0.5, -2.0], [0.0, 1.0], [-1.0, 0.2]]
    goal, kind, after = Reactive(config=cfg).goals(obs)
    assert kind.tolist() == [[HOME, RESOURCE, WAYPOINT]]
    np.testing.assert_allclose(goal[0], [[-2.0, -0.5], [0.1, -0.3], [-1.0, 0.2]], atol=1e-6)
    np.testing.assert_allclose(after[0], [[0.5, -2.0], [-1.0, -1.0], [1.0, 0.0]], atol=1e-6)


def test_lookahead_takes_the_move_whose_next_position_is_nearest_the_goal():
    cfg = ForagingConfig(search_plan=True)
    # at rest, a resource 1 m east and 0.2 m north: +x ends 0.910 m from it ((1 - 0.1125, 0.2)), +y 1.004 m
    assert lookahead_moves(cfg, [[1.0, 0.2]], np.array([RESOURCE]), [[0.0, 0.0]], [[0.0, 0.0]]).tolist() == [PLUS_X]
    # moving north at the 2 m/s cap, a resource 0.5 m east and 0.45 m south: the axis rule says +x, which ends at
    # (0.1125, 0.15) (v = (1.125, 1.5)), 0.714 m from it; -y brakes to 0.375 m/s north and ends at (0, 0.0375),
    # 0.698 m from it; -x 0.857 m, +y (capped) 0.820 m
    moves = lookahead_moves(cfg, [[0.5, -0.45]], np.array([RESOURCE]), [[0.0, 0.0]], [[0.0, 2.0]])
    assert moves.tolist() == [MINUS_Y]


def test_next_velocity_damps_accelerates_and_caps_as_the_world_does():
    cfg = ForagingConfig()
    # moving north at the 2 m/s cap: 0.75 x 2 = 1.5 m/s kept, 11.25 m/s^2 x 0.1 s = 1.125 m/s added
    v = next_velocity(cfg, np.array([[0.0, 2.0]] * 3), np.array([PLUS_X, MINUS_Y, PLUS_Y]))
    np.testing.assert_allclose(v, [[1.125, 1.5], [0.0, 0.375], [0.0, 2.0]])  # 2.625 north is capped to 2


def test_shortfall_is_zero_where_the_world_counts_an_arrival():
    cfg = ForagingConfig(search_plan=True)
    kind = np.array([RESOURCE, RESOURCE, HOME, WAYPOINT])
    zone = goal_zone(cfg, kind)
    np.testing.assert_allclose(zone, [0.0, 0.0, 0.9 * 0.585, 0.9 * 0.25])
    goal = np.array([[0.5, 0.08], [1.5, 0.0], [-1.0, 0.0], [0.0, 0.5]])
    step = np.array([[1.0, 0.0], [1.0, 0.0], [-0.2, 0.0], [0.0, 0.2]])
    # the swept path passes 0.08 m from the first resource (inside 0.9 x the 0.1 m pick-up radius); the second lies
    # 0.5 m beyond the step's end; home is 0.8 m away after the step, 0.2735 m outside its zone; the waypoint 0.3 m,
    # 0.075 m outside its zone
    np.testing.assert_allclose(shortfall(cfg, goal, kind, zone, step), [0.0, 0.5, 0.8 - 0.5265, 0.3 - 0.225])


def test_lookahead_breaks_ties_between_arrivals_towards_where_it_heads_next():
    cfg = ForagingConfig(search_plan=True)
    L = ObservationLayout.from_config(cfg)
    obs = plan_obs(cfg, 1)
    obs[0, 0, :2] = [0.4, 0.0]  # holding, 0.4 m east of the nest centre, at rest
    obs[0, 0, L.own_holding] = 1
    obs[0, 0, L.plan] = [1.0, 0.0]  # its waypoint 1 m further east
    # every move ends within 0.9 x the deposit radius (0.9 x 0.585 = 0.527 m; +x ends 0.5125 m out): all arrive,
    # and +x ends nearest the waypoint; the axis rule heads for the centre (-x)
    assert Lookahead(config=cfg).predict(obs)[0].tolist() == [[PLUS_X]]
    assert Reactive(config=cfg).predict(obs)[0].tolist() == [[MINUS_X]]


def test_lookahead_searches_at_random_without_a_plan_and_only_then():
    cfg = ForagingConfig()
    L = ObservationLayout.from_config(cfg)
    obs = plan_obs(cfg, 6)
    obs[0, 0, :2] = [2.0, 0.0]  # holding, 2 m east of the nest: heads west whatever the seed
    obs[0, 0, L.own_holding] = 1
    obs[0, 1, L.resources][:3] = [0.0, 0.5, 1.0]  # senses a resource 0.5 m north: heads north
    actions = np.concatenate([Lookahead(seed=s, config=cfg).predict(obs)[0] for s in range(20)])
    assert np.all(actions[:, 0] == MINUS_X) and np.all(actions[:, 1] == PLUS_Y)
    assert set(np.unique(actions[:, 2:])) == {1, 2, 3, 4}


def test_the_reactive_forager_without_a_plan_keeps_its_moves_and_its_random_stream():
    # pinned: two calls of a seeded Reactive on robots that hold, sense and search (the search's moves are the
    # seed's stream, one draw of the whole (B, N) shape per call)
    cfg = ForagingConfig()
    L = ObservationLayout.from_config(cfg)
    obs = plan_obs(cfg, 4)
    obs[0, 0, :2] = [2.0, 0.5]
    obs[0, 0, L.own_holding] = 1
    obs[0, 1, L.resources][:3] = [0.1, -0.3, 1.0]
    model = Reactive(seed=7, config=cfg)
    draws = np.random.default_rng(7).integers(1, 5, (2, 1, 4))
    for k in range(2):
        actions, _ = model.predict(obs)
        assert actions[0, :2].tolist() == [MINUS_X, 4] and actions[0, 2:].tolist() == draws[k, 0, 2:].tolist()


@pytest.mark.parametrize("cls", [Reactive, Lookahead])
def test_the_reactive_foragers_refuse_velocity_actions(cls):
    with pytest.raises(ValueError, match="action_mode"):
        cls(config=ForagingConfig(action_mode="velocity"))


def test_a_robot_goes_back_to_its_rich_site_only_where_the_world_forgets_an_empty_one():
    cfg = ForagingConfig(search_plan=True, site_memory=True, site_forget_m=0.3)
    L = ObservationLayout.from_config(cfg)
    obs = plan_obs(cfg, 3)
    obs[0, :, L.plan] = [0.0, 2.0]
    obs[0, 0, L.site] = [1.0, -1.0, 1.0, 3.0]  # empty, nothing sensed, a site where it sensed 3 others: back there
    obs[0, 1, L.site] = [1.0, -1.0, 1.0, 2.0]  # a poorer site (2 < site_min_richness 3): on with the plan
    obs[0, 2, L.site] = [1.0, -1.0, 1.0, 3.0]  # holding: home, and the rich site after the deposit
    obs[0, 2, L.own_holding] = 1
    obs[0, 2, :2] = [1.5, 0.0]
    goal, kind, after = Lookahead(config=cfg).goals(obs)
    assert kind.tolist() == [[SITE, WAYPOINT, HOME]]
    np.testing.assert_allclose(goal[0], [[1.0, -1.0], [0.0, 2.0], [-1.5, 0.0]])
    np.testing.assert_allclose(after[0, 2], [1.0, -1.0])
    # a robot that senses a resource heads for it, and one that has no site yet keeps to its plan
    obs[0, 0, L.resources][:3] = [0.0, 0.5, 1.0]
    obs[0, 1, L.site] = 0.0
    goal, kind, _ = Lookahead(config=cfg).goals(obs)
    assert kind[0, :2].tolist() == [RESOURCE, WAYPOINT]
    np.testing.assert_allclose(goal[0, :2], [[0.0, 0.5], [0.0, 2.0]])
    obs[0, 0, L.resources][:3] = 0.0
    # the same observation where the world keeps sites found empty: the site is no goal (the robot would return
    # to an emptied site for ever)
    obs[0, 1, L.site] = [1.0, -1.0, 1.0, 2.0]
    keep = ForagingConfig(search_plan=True, site_memory=True)
    goal, kind, _ = Lookahead(config=keep).goals(obs)
    np.testing.assert_allclose(goal[0, 0], [0.0, 2.0])
    assert kind[0, 0] == WAYPOINT


def test_a_site_counts_as_reached_within_site_forget_m():
    # at rest, its site 0.3 m east, site_forget_m 0.4 (zone 0.9 x 0.4 = 0.36 m), the nest 1 m west: +x ends
    # 0.1875 m from the site, +y and -y 0.320 m (inside), -x 0.4125 m (outside); of the arrivals +y and -y end
    # nearest the nest (1.006 m against +x's 1.1125 m). A waypoint's zone (0.9 x 0.25 m) would leave only +x
    cfg = ForagingConfig(search_plan=True, site_memory=True, site_forget_m=0.4)
    moves = lookahead_moves(cfg, [[0.3, 0.0]], np.array([SITE]), [[-1.0, 0.0]], [[0.0, 0.0]])
    assert moves[0] in (PLUS_Y, MINUS_Y)
    assert lookahead_moves(cfg, [[0.3, 0.0]], np.array([WAYPOINT]), [[-1.0, 0.0]], [[0.0, 0.0]])[0] == PLUS_X
