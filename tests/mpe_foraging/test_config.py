import dataclasses

import pytest

from mpe_foraging import ConfigError, ForagingConfig, make_config
from mpe_foraging.config import FIELD_NAMES

# one bad value per field (every field must appear: a new field without a bad case fails test_all_covered)
BAD = {
    "layout": "spiral",
    "n_agents": 0,
    "n_resources": 0,
    "n_blocks": -1,
    "arena_half_size_m": 0.4,
    "nest_radius_m": -0.5,
    "resource_radius_m": 0.0,
    "agent_radius_m": -1.0,
    "block_radius_m": 0.0,
    "pile_spacing_m": 0.0,
    "pile_clearance_m": -0.1,
    "placement_margin_m": -1.0,
    "blocks_per_row": 0,
    "block_gap_m": -0.1,
    "block_region_half_m": 0.0,
    "start_gap_m": -0.5,
    "placement_tries": 0,
    "max_steps": 0,
    "metrics_interval": 0,
    "mid_episode_starts": 1.5,
    "mid_episode_max_taken": 1.0,
    "n_resources_min": 300,
    "dt_s": 0.0,
    "damping": 1.0,
    "agent_mass_kg": 0.0,
    "accel_m_s2": -1.0,
    "contact_force": -100.0,
    "contact_margin_m": 0.0,
    "action_mode": "continuous",
    "max_speed_per_step_m": -0.2,
    "sensing_radius_m": 0.0,
    "n_observed_resources": 0,
    "n_observed_blocks": -1,
    "share_detections": "yes",
    "site_memory": 1,
    "site_forget_m": 0.3,  # without site_memory
    "site_min_richness": 3,  # without site_memory
    "team_map": 1,
    "team_map_cell_m": 0.0,
    "recruitment": "on",
    "recruit_min_richness": 21,
    "recruit_decay_per_step": 0.0,
    "search_plan": "spiral",
    "search_plan_gap_m": 0.25,  # not more than the hit radius (0.25)
    "search_plan_hit_m": -0.1,
    "search_plan_rotate": True,  # without search_plan
    "r_coll": float("nan"),
    "r_dis": float("inf"),
    "r_hold": "5",
    "r_dep": None,
    "hold_reward": "always",
    "r_plan": 0.5,  # without search_plan
}


def test_all_covered():
    assert set(BAD) == set(FIELD_NAMES)


@pytest.mark.parametrize("name", sorted(BAD))
def test_bad_field_names_field_and_value(name):
    with pytest.raises(ConfigError) as err:
        make_config(**{name: BAD[name]})
    msg = str(err.value)
    assert name in msg and repr(BAD[name]) in msg and "allowed" in msg


@pytest.mark.parametrize("name,value", [("n_agents", 2.5), ("max_steps", True), ("layout", 3)])
def test_wrong_types(name, value):
    with pytest.raises(ConfigError, match=name):
        make_config(**{name: value})


def test_unknown_field_lists_valid_ones():
    with pytest.raises(ConfigError, match="unknown ForagingConfig field.*'n_robots'.*valid fields: layout"):
        make_config(n_robots=6)


def test_too_many_agents_round_the_nest():
    with pytest.raises(ConfigError, match="n_agents=40.*agents fit"):
        make_config(n_agents=40)


def test_defaults_follow_the_paper():
    c = ForagingConfig()
    assert (c.n_agents, c.n_resources, c.nest_radius_m, c.resource_radius_m, c.agent_radius_m) == \
        (6, 256, 0.5, 0.015, 0.085)
    assert c.arena_half_size_m == 5.0 and c.sensing_radius_m == pytest.approx(10 * c.agent_radius_m)
    assert c.max_speed_per_step_m == 0.2 and make_config(action_mode="velocity").max_speed_per_step_m == 0.17
    assert c.max_speed_m_s == pytest.approx(2.0)
    assert (c.r_coll, c.r_dis, c.r_hold, c.r_dep) == (-3.0, -0.1, 5.0, 5.0)
    assert c.r_plan == 0.0  # beyond the paper, off
    with pytest.raises(ConfigError, match="r_plan=-0.5.*>= 0"):
        make_config(search_plan=True, r_plan=-0.5)
    with pytest.raises(ConfigError, match="site_forget_m=-0.3.*>= 0"):
        make_config(site_memory=True, site_forget_m=-0.3)
    for bad in (-1, 21):
        with pytest.raises(ConfigError, match=f"site_min_richness={bad}.*0..20"):
            make_config(site_memory=True, site_min_richness=bad)


def test_frozen_and_replace():
    c = ForagingConfig()
    with pytest.raises(dataclasses.FrozenInstanceError):
        c.n_agents = 3
    v = c.replace(action_mode="velocity")
    assert v.max_speed_per_step_m == 0.17 and c.max_speed_per_step_m == 0.2
    with pytest.raises(ConfigError, match="n_agents"):
        c.replace(n_agents=-2)


def test_blocks_leave_a_passage_to_the_walls():
    with pytest.raises(ConfigError, match="block_region_half_m=4.5.*two-agent passage"):
        make_config(n_blocks=12, block_region_half_m=4.5)
    make_config(n_blocks=0, block_region_half_m=4.5)  # irrelevant without blocks


def test_a_drawn_resource_count_and_mid_episode_starts_are_not_combined():
    with pytest.raises(ConfigError, match="n_resources_min.*mid_episode_starts"):
        make_config(n_resources_min=24, mid_episode_starts=0.5)
    assert make_config(n_resources=48, n_resources_min=48).n_resources_min == 48
