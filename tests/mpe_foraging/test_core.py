import numpy as np
import pytest

from mpe_foraging import ActionError, ForagingWorld, make_config
from mpe_foraging.core import step as pure_step
from mpe_foraging.observation import ObservationLayout

from .helpers import scene
from .reference import reference_observe, reference_step

R_DIS = make_config().r_dis  # the distance weight (docs/environment.md, Reward)

NOOP, PX, MX, PY, MY = range(5)


def run(world, action, n=1):
    for _ in range(n):
        res = world.step(np.full((1, world.config.n_agents), action) if np.ndim(action) == 0 else action)
    return res


# ---------------------------------------------------------------------------------------------- physics
def test_speed_cap_per_step_and_acceleration():
    w = scene([[-4.0, 2.0]])
    x0 = w.state.pos[0, 0].copy()
    res = run(w, PX)
    # one step from rest: v = 11.25 * 0.1 = 1.125 m/s, dx = 0.1125 m
    assert w.state.vel[0, 0, 0] == pytest.approx(1.125, rel=1e-5)
    assert w.state.pos[0, 0, 0] - x0[0] == pytest.approx(0.1125, rel=1e-5)
    prev = w.state.pos[0, 0].copy()
    for _ in range(20):
        run(w, PX)
        moved = np.linalg.norm(w.state.pos[0, 0] - prev)
        assert moved <= 0.2 + 1e-6
        prev = w.state.pos[0, 0].copy()
    assert moved == pytest.approx(0.2, rel=1e-5), "the cap is reached within a few steps"
    assert res.obs.shape == (1, 1, w.layout.dim)


def test_scripted_speed_cap():
    w = scene([[0.0, 2.0]], action_mode="velocity")
    prev = w.state.pos[0, 0].copy()
    for _ in range(10):
        w.step(np.array([[[5.0, 0.0]]]))  # asks for far more than the cap
        moved = np.linalg.norm(w.state.pos[0, 0] - prev)
        assert moved <= 0.17 + 1e-6
        prev = w.state.pos[0, 0].copy()
    assert moved == pytest.approx(0.17, rel=1e-4)


def test_walls_hold():
    w = scene([[4.8, 0.0]])
    for _ in range(30):
        run(w, PX)
        assert w.state.pos[0, 0, 0] <= w.config.wall_limit_m + 1e-6
    assert w.state.pos[0, 0, 0] == pytest.approx(w.config.wall_limit_m)
    assert w.state.vel[0, 0, 0] == 0.0


def test_contacts_separate_agents():
    w = scene([[2.0, 2.0], [2.05, 2.0]])  # overlapping by 0.12 m
    run(w, NOOP, 15)
    d = np.linalg.norm(w.state.pos[0, 0] - w.state.pos[0, 1])
    assert d >= 2 * w.config.agent_radius_m - 0.01
    assert w.state.pos[0, 0, 0] < 2.0 < 2.05 < w.state.pos[0, 1, 0], "pushed apart along the line of centres"


def test_blocks_are_solid():
    w = scene([[1.0, 3.0]], blocks=[[2.0, 3.0]])
    run(w, PX, 40)
    gap = np.linalg.norm(w.state.pos[0, 0] - w.state.blocks[0, 0]) - w.config.agent_radius_m - w.config.block_radius_m
    assert gap >= -1e-5, "an agent driving into a block stays outside it"
    assert np.allclose(w.state.blocks[0, 0], [2.0, 3.0]), "blocks don't move"


# ------------------------------------------------------------------------------------ pick-up / deposit
def test_swept_pickup_between_two_positions():
    w = scene([[1.0, 3.0]], resources=[[1.31, 3.0]], vel=[[2.0, 0.0]])  # moves 0.2 m/step along +x
    run(w, PX)
    assert w.state.held[0, 0] == -1
    # second step moves from 1.2 to 1.4: the resource at 1.31 lies between the two positions, > 0.1 from both
    res = run(w, PX)
    assert w.state.held[0, 0] == 0 and res.pickups[0] == 1
    assert w.state.res_status[0, 0] == 1


def test_no_pickup_when_passing_beyond_reach():
    w = scene([[1.0, 3.0]], resources=[[1.3, 3.101]], vel=[[2.0, 0.0]])
    run(w, PX, 2)
    assert w.state.held[0, 0] == -1


def test_one_resource_per_agent_and_one_agent_per_resource():
    # two agents sweep over the same two resources: agent 0 (lower index) takes the lower index
    w = scene([[1.0, 3.0], [1.0, 3.02]], resources=[[1.05, 3.01], [1.06, 3.01], [1.07, 3.01]], contact_force=0.0)
    res = run(w, PX)
    assert list(w.state.held[0]) == [0, 1] and res.pickups[0] == 2
    run(w, PX)
    assert list(w.state.held[0]) == [0, 1], "a holding agent never picks up a second resource"
    assert w.state.res_status[0].tolist() == [1, 1, 0]


def test_deposit_counts_and_frees_the_agent():
    w = scene([[0.7, 0.0]], resources=[[3.0, 3.0]], held=[1], vel=[[-2.0, 0.0]])
    res = run(w, MX)
    assert res.deposits[0] == 1 and w.state.held[0, 0] == -1
    assert w.state.res_status[0, 1] == 2 and w.state.counter("collected")[0] == 1
    assert res.pickups[0] == 0


def test_no_deposit_and_pickup_in_one_step():
    w = scene([[0.65, 0.0]], resources=[[0.55, 0.0]], held=[1], vel=[[-2.0, 0.0]])
    res = run(w, MX)
    assert res.deposits[0] == 1 and res.pickups[0] == 0 and w.state.held[0, 0] == -1


def test_site_memory_observes_the_last_pickup_site_and_its_richness():
    # agent 0 picks up the resource at (2.05, 0) with two more on the ground within sensing (0.85 m) and one
    # beyond; agent 1 has picked nothing up: its site entries stay zero
    w = scene([[2.0, 0.0], [-3.0, -3.0]], resources=[[2.05, 0.0], [2.5, 0.3], [2.0, -0.6], [3.5, 0.0]],
              contact_force=0.0, site_memory=True)
    L = w.layout
    assert L.dim == L.blocks.stop + 4 and L.names()[-4:] == ["site_dx", "site_dy", "site_known", "site_richness"]
    assert np.all(w.obs[0, :, L.site] == 0)
    res = run(w, NOOP)
    assert res.pickups[0] == 1
    dx, dy, known, rich = w.obs[0, 0, L.site]
    np.testing.assert_allclose([dx, dy], np.array([2.05, 0.0]) - w.state.pos[0, 0], atol=1e-6)
    assert known == 1.0 and rich == 2.0
    assert np.all(w.obs[0, 1, L.site] == 0)
    run(w, PX, 5)  # the site stays where it was while the agent moves on
    np.testing.assert_allclose(w.obs[0, 0, L.site][:2], np.array([2.05, 0.0]) - w.state.pos[0, 0], atol=1e-5)
    w.reset([1])
    assert np.all(w.obs[0, :, L.site] == 0)  # a new episode forgets it
    assert make_config().site_memory is False  # off by default: the paper's observation


def test_site_forget_m_forgets_a_site_found_empty_and_keeps_the_others():
    # four agents, each with a known site (x, y, known, richness), site_forget_m 0.3, sensing 0.85 m:
    # 0 stands 0.2 m from its site with nothing sensed: forgets it; 1 stands 0.5 m from its site: keeps it;
    # 2 stands 0.2 m from its site but senses a resource 0.6 m away: keeps it; 3 holds a resource 0.2 m from its
    # site (a holding agent is on its way home): keeps it
    w = scene([[2.2, 0.0], [-2.5, 0.0], [0.0, 2.2], [0.0, -2.2]], resources=[[0.6, 2.2]], held=[-1, -1, -1, 1],
              contact_force=0.0, site_memory=True, site_forget_m=0.3)
    sites = np.array([[2.0, 0.0, 1.0, 3.0], [-3.0, 0.0, 1.0, 2.0], [0.0, 2.0, 1.0, 4.0], [0.0, -2.0, 1.0, 5.0]])
    w.state.site[0] = sites
    run(w, NOOP)
    np.testing.assert_array_equal(w.state.site[0, 0], 0.0)
    np.testing.assert_allclose(w.state.site[0, 1:], sites[1:])
    L = w.layout
    assert np.all(w.obs[0, 0, L.site] == 0) and w.obs[0, 1, L.site][2] == 1.0
    assert make_config().site_forget_m == 0.0  # off by default: a site is kept until the next pick-up


def test_site_min_richness_keeps_only_rich_sites_and_drops_the_last_at_a_poor_one():
    # site_min_richness 2, sensing 0.85 m: agent 0 picks up at (2.05, 0) with two others within sensing (2.5, 0.3)
    # and (2.0, -0.6): its site is kept, richness 2; agent 1 picks up at (-2.95, -3) with one other within sensing
    # (-3.5, -3): it keeps no site, and the rich one it knew is dropped
    w = scene([[2.0, 0.0], [-3.0, -3.0]], resources=[[2.05, 0.0], [2.5, 0.3], [2.0, -0.6], [-2.95, -3.0],
                                                      [-3.5, -3.0]],
              contact_force=0.0, site_memory=True, site_min_richness=2)
    w.state.site[0, 1] = [1.0, 1.0, 1.0, 5.0]
    res = run(w, NOOP)
    assert res.pickups[0] == 2
    np.testing.assert_allclose(w.state.site[0, 0], [2.05, 0.0, 1.0, 2.0], atol=1e-6)
    np.testing.assert_array_equal(w.state.site[0, 1], 0.0)
    assert np.all(w.obs[0, 1, w.layout.site] == 0)
    assert make_config().site_min_richness == 0  # off by default: every pick-up's site is kept


def test_team_map_observes_the_visited_fraction_around_each_agent():
    # 0.5 m cells on the default 10 m arena (20 x 20); agent 0 at (0.25, 0.25) is in cell (10, 10), agent 1 at
    # (1.75, 0.25) in cell (13, 10): the middle of the block east of agent 0's (columns 12-14, rows 9-11)
    w = scene([[0.25, 0.25], [1.75, 0.25], [-4.9, -4.9]], resources=[[3.0, 3.0]], contact_force=0.0, team_map=True)
    L = w.layout
    assert L.dim == L.blocks.stop + 8 and L.names()[-8:] == ["team_sw", "team_s", "team_se", "team_w", "team_e",
                                                            "team_nw", "team_n", "team_ne"]
    s = w.state
    assert s.visited.shape == (1, 20, 20)
    s.visited[0] = 0
    s.visited[0, 13, 10] = 1  # agent 1's cell
    s.visited[0, 9, 13] = s.visited[0, 11, 13] = 1  # two cells of the block north of agent 0's (rows 12-14)
    obs = w.observe()
    np.testing.assert_allclose(obs[0, 0, L.team], [0, 0, 0, 0, 1 / 9, 0, 2 / 9, 0], atol=1e-7)
    # agent 2 in the corner cell (0, 0): the blocks to its south and west lie outside the arena and count as
    # visited; those east and north are 2 of their 3 rows and columns inside (6 cells), the north-east one 9
    np.testing.assert_allclose(obs[0, 2, L.team], [1, 1, 1, 1, 0, 1, 0, 0], atol=1e-7)
    # moving marks the cells the agents reach; a reset clears the map and marks the start ring only
    run(w, PX, 3)
    assert s.visited[0].sum() >= 5
    w.reset([1])
    cells = np.floor((s.pos[0] + 5.0) / 0.5).astype(int)
    assert s.visited[0].sum() == len({tuple(c) for c in cells}) and np.all(s.visited[0, cells[:, 0], cells[:, 1]])
    assert make_config().team_map is False  # off by default: the paper's observation


def test_mid_episode_starts_take_the_resources_nearest_the_nest_and_scatter_the_robots():
    # 8 worlds of 48 resources, every episode a mid-episode start with up to half of them taken
    cfg = make_config(n_resources=48, max_steps=100, mid_episode_starts=1.0, mid_episode_max_taken=0.5)
    plain = ForagingWorld(make_config(n_resources=48, max_steps=100), 8)
    w = ForagingWorld(cfg, 8)
    plain.reset(np.arange(8) + 50)
    w.reset(np.arange(8) + 50)
    s = w.state
    taken = s.counter("taken_at_start")
    assert np.all((0 <= taken) & (taken <= 24)) and taken.sum() > 0 and len(set(taken.tolist())) > 1
    for b in range(8):
        layout = plain.state.res_pos[b]  # the same layout as without the option: its draw has its own stream
        gone = s.res_status[b] == 2
        assert gone.sum() == taken[b] and np.all(s.res_status[b][~gone] == 0)
        np.testing.assert_array_equal(s.res_pos[b][~gone], layout[~gone])
        d = np.linalg.norm(layout, axis=1)
        if 0 < taken[b] < 48:  # the taken ones are the nearest to the nest
            assert d[gone].max() <= d[~gone].min()
        gaps = np.linalg.norm(s.pos[b][:, None] - s.pos[b][None], axis=-1)[np.triu_indices(6, 1)]
        assert gaps.min() >= 2 * cfg.agent_radius_m and np.all(np.abs(s.pos[b]) <= cfg.wall_limit_m)
    assert np.linalg.norm(s.pos, axis=-1).max() > 2.0  # not the start ring
    assert np.all(s.held == -1) and np.all(s.vel == 0) and np.all(s.counter("collected") == 0)
    # a function of the layout seed alone; the observation sees the robots where they stand
    again = ForagingWorld(cfg, 8)
    again.reset(np.arange(8) + 50)
    np.testing.assert_array_equal(again.state.pos, s.pos)
    np.testing.assert_array_equal(again.state.res_status, s.res_status)
    np.testing.assert_allclose(w.obs[:, :, :2], s.pos)
    # off by default and at probability 0; a reset without it starts at the ring with nothing taken
    assert make_config().mid_episode_starts == 0.0
    some = ForagingWorld(cfg.replace(mid_episode_starts=0.5), 64)
    some.reset(np.arange(64))
    ring = np.all(np.isclose(np.linalg.norm(some.state.pos, axis=-1), cfg.start_radius_m, atol=1e-5), axis=1)
    assert 10 < ring.sum() < 54 and np.all(some.state.counter("taken_at_start")[ring] == 0)


def test_a_drawn_resource_count_lays_out_that_many_and_leaves_the_other_slots_empty():
    # 12 worlds of up to 96 resources, each episode drawing its count from [24, 96]
    from mpe_foraging.layouts import generate_layouts, resource_counts

    cfg = make_config(n_resources=96, n_resources_min=24, max_steps=100)
    seeds = np.arange(12) + 70
    w = ForagingWorld(cfg, 12)
    w.reset(seeds)
    s = w.state
    counts = resource_counts(cfg, seeds)
    assert np.all((24 <= counts) & (counts <= 96)) and len(set(counts.tolist())) > 6
    np.testing.assert_array_equal(s.counter("taken_at_start"), 96 - counts)  # the episode ends when k are collected
    for b, (seed, k) in enumerate(zip(seeds, counts)):
        # the first k slots: the layout made for k resources (its own pile plan), as a k-resource world has it
        alone = generate_layouts(make_config(n_resources=int(k), max_steps=100), [seed])[0][0]
        np.testing.assert_array_equal(s.res_pos[b, :k], alone)
        assert np.all(s.res_status[b, :k] == 0) and np.all(s.res_status[b, k:] == 2)
        assert np.all(s.res_pos[b, k:] == 1.0e4)
    # a function of the layout seed alone; off by default (every world has n_resources)
    again = ForagingWorld(cfg, 12)
    again.reset(seeds)
    np.testing.assert_array_equal(again.state.res_pos, s.res_pos)
    assert make_config().n_resources_min == 0
    np.testing.assert_array_equal(resource_counts(make_config(n_resources=96), seeds), 96)
    # the kernels and the numpy reference agree on such a world (sensing skips the empty slots)
    picks, *_ = _compare(make_config(layout="semi_clustered", n_resources=64, n_resources_min=8,
                                       arena_half_size_m=2.4, nest_radius_m=0.3, max_steps=60, metrics_interval=20),
                           worlds=8, steps=80)
    assert picks > 0


def test_a_mid_episode_start_ends_when_what_was_left_is_collected():
    # 3 resources; the two nearest the nest were taken before the start, so one deposit ends the episode
    w = scene([[0.7, 0.0]], resources=[[3.0, 3.0], [0.9, 0.9], [1.0, -1.0]], held=None)
    s = w.state
    s.res_status[0, 1:] = 2
    s.res_pos[0, 1:] = 1.0e4
    s.counters[0, 5] = 2
    s.held[0, 0] = 0
    s.res_status[0, 0] = 1
    s.res_pos[0, 0] = 1.0e4
    s.vel[0] = [-2.0, 0.0]
    res = run(w, MX)
    assert res.deposits[0] == 1 and res.terminated[0] and not res.truncated[0]
    assert w.state.counter("collected")[0] == 1  # what this episode collected, not what was taken before it


def test_recruitment_observes_the_nearest_live_report_of_a_rich_site():
    # agent 0 holds a resource it picked up at (1.5, 1.5), where it sensed 4 others: depositing reports that site;
    # agent 1 holds one from a poor site (1 other sensed): its deposit reports nothing
    w = scene([[0.7, 0.0], [-0.7, 0.0], [3.0, -3.0]], resources=[[4.0, 4.0]], held=[1, 2, -1],
              vel=[[-2.0, 0.0], [2.0, 0.0], [0.0, 0.0]], contact_force=0.0, recruitment=True,
              recruit_decay_per_step=0.1)
    L, s = w.layout, w.state
    assert L.dim == L.blocks.stop + 4 and L.names()[-4:] == ["recruit_dx", "recruit_dy", "recruit_present",
                                                            "recruit_strength"]
    s.site[0, 0] = [1.5, 1.5, 1.0, 4.0]
    s.site[0, 1] = [-2.0, 0.5, 1.0, 1.0]
    assert np.all(w.observe()[0, :, L.recruit] == 0)
    res = run(w, [[MX, PX, NOOP]])
    assert res.deposits[0] == 2
    assert s.reports[0, 0].tolist() == [1.5, 1.5, 1.0, 1.0] and s.reports[0, 1, 2] == 0  # made at step 1
    for i in range(3):  # every agent sees it, at full strength on the step it is made
        np.testing.assert_allclose(w.obs[0, i, L.recruit], [1.5 - s.pos[0, i, 0], 1.5 - s.pos[0, i, 1], 1, 1],
                                   atol=1e-6)
    run(w, NOOP, 10)  # 10 steps old: strength exp(-0.1 x 10)
    np.testing.assert_allclose(w.obs[0, 2, L.recruit][3], np.exp(-1.0), rtol=1e-6)
    # a second report nearer agent 2 wins for agent 2, the first stays nearest for agent 0
    s.reports[0, 1] = [3.0, -2.5, 1.0, 11.0]
    obs = w.observe()
    np.testing.assert_allclose(obs[0, 2, L.recruit], [0.0, 0.5, 1, 1], atol=1e-6)
    np.testing.assert_allclose(obs[0, 0, L.recruit][:2], [1.5 - s.pos[0, 0, 0], 1.5 - s.pos[0, 0, 1]], atol=1e-6)
    # a report is gone once its strength is below 0.05: after floor(ln 20 / 0.1) = 29 steps
    s.reports[0, 1, 2] = 0
    run(w, NOOP, 18)  # step 29: age 28
    assert w.obs[0, 0, L.recruit][2] == 1
    run(w, NOOP)  # age 29: exp(-2.9) = 0.055
    np.testing.assert_allclose(w.obs[0, 0, L.recruit][3], np.exp(-2.9), rtol=1e-5)
    run(w, NOOP)  # age 30: exp(-3.0) = 0.0498
    assert np.all(w.obs[0, :, L.recruit] == 0)
    w.reset([1])
    assert np.all(w.state.reports == 0) and make_config().recruitment is False  # off by default


def test_search_plan_follows_each_robots_spiral_and_runs_along_walls():
    # robot r = i + 1 of 2 drives circuit 0 as legs N, E, S, W of r, r, 2r, 2r moves of 1 m (DDSA's spirals)
    w = scene([[3.0, -3.0], [-3.0, -3.0]], contact_force=0.0, search_plan=True, search_plan_gap_m=1.0)
    L, s = w.layout, w.state
    assert L.dim == L.blocks.stop + 2 and L.names()[-2:] == ["plan_dx", "plan_dy"]
    w.reset([0])  # every spiral starts at the nest with its first move out taken: waypoint (0, 1)
    np.testing.assert_allclose(s.plan[0, :, :2], [[0, 1], [0, 1]])
    np.testing.assert_allclose(s.plan[0, :, 2:], [[0, 1, 0], [0, 0, 1]])  # robot 1's N leg (1 move) is done
    np.testing.assert_allclose(w.obs[0, :, L.plan], [[0, 1] - s.pos[0, 0], [0, 1] - s.pos[0, 1]], atol=1e-6)

    def visit(i, xy):  # put robot i within the hit radius (0.25 m) of xy and step once
        s.pos[0, i] = xy
        s.vel[0] = 0.0
        run(w, NOOP)
        return s.plan[0, i, :2].tolist()

    s.pos[0, 1] = [-3.0, -3.0]
    assert visit(0, [0.1, 0.9]) == [1.0, 1.0]  # reached: robot 1 turns east
    assert visit(0, [0.0, 0.0]) == [1.0, 1.0]  # 1 m away: nothing happens
    assert visit(0, [1.0, 1.2]) == [1.0, 0.0]  # then 2 moves south
    assert visit(0, [1.0, 0.0]) == [1.0, -1.0]
    assert visit(0, [1.0, -1.0]) == [0.0, -1.0]  # then 2 west
    assert visit(0, [0.0, -1.0]) == [-1.0, -1.0]
    assert visit(0, [-1.0, -1.0]) == [-1.0, 0.0]  # circuit 1 of robot 1 of 2: legs of 4, 4, 6, 6 moves
    np.testing.assert_allclose(s.plan[0, 0, 2:], [1, 0, 1])
    assert visit(1, [0.0, 1.0]) == [0.0, 2.0]  # robot 2: N leg of 2 moves
    np.testing.assert_allclose(w.obs[0, 1, L.plan], [0.0, 1.0], atol=1e-6)
    # out of reach: at the wall the waypoint becomes the robot's position, and the next move is taken from there
    s.plan[0, 1] = [4.5, 4.5, 3, 1, 0]  # circuit 3, leg E of 2 x 2 + 5 x 2 = 14 moves
    assert visit(1, [4.6, 4.6]) == [pytest.approx(4.6), pytest.approx(3.6)]  # E moves all fall outside: the
    # leg's 14 moves are used up where it stands, then the S leg (16) starts from there
    np.testing.assert_allclose(s.plan[0, 1, 2:], [3, 2, 1])
    w.reset([0])
    np.testing.assert_allclose(s.plan[0, :, :2], [[0, 1], [0, 1]])
    assert make_config().search_plan is False and ForagingWorld(make_config(), 1).layout.dim == 50  # off by default


def test_search_plan_rotate_turns_robot_i_by_i_quarter_turns():
    # with search_plan_rotate robot r = i + 1 drives its legs turned clockwise by i quarter turns: N, E, S, W for
    # robot 1, E, S, W, N for robot 2, and so on, so the four set out north, east, south and west
    w = scene([[3.0, -3.0], [-3.0, -3.0], [3.0, 3.0], [-3.0, 3.0]], contact_force=0.0, search_plan=True,
              search_plan_gap_m=1.0, search_plan_rotate=True)
    s = w.state
    w.reset([0])
    np.testing.assert_allclose(s.plan[0, :, :2], [[0, 1], [1, 0], [0, -1], [-1, 0]])

    def visit(i, xy):  # put robot i within the hit radius (0.25 m) of xy, the others far off, and step once
        s.pos[0] = [[3.0, -3.0], [-3.0, -3.0], [3.0, 3.0], [-3.0, 3.0]]
        s.pos[0, i] = xy
        s.vel[0] = 0.0
        run(w, NOOP)
        return s.plan[0, i, :2].tolist()

    # robot 2's circuit 0: legs E, S, W, N of 2, 2, 4, 4 moves (its first move was taken at the reset)
    assert visit(1, [1.0, 0.1]) == [2.0, 0.0]
    assert visit(1, [2.0, 0.0]) == [2.0, -1.0]  # the E leg done: south
    assert visit(1, [2.0, -1.0]) == [2.0, -2.0]
    assert visit(1, [2.0, -2.0]) == [1.0, -2.0]  # then west
    assert visit(3, [-1.0, 0.0]) == [-2.0, 0.0]  # robot 4 (three quarter turns: legs W, N, E, S of 4, 4, 8, 8)
    np.testing.assert_allclose(s.plan[0, 3, 2:], [0, 0, 2])  # circuit 0, its W leg, 2 of 4 moves done
    assert make_config().search_plan_rotate is False  # off by default


def test_plan_reward_pays_an_empty_robot_per_waypoint_reached_and_none_at_walls():
    # no resource on the ground: an empty robot's reward is r_plan per waypoint reached, a holding one's only its
    # distance to the nest (it passes its waypoints unrewarded)
    w = scene([[3.0, -3.0], [-3.0, -3.0]], held=[-1, 0], contact_force=0.0, search_plan=True, search_plan_gap_m=1.0,
              r_plan=0.5)
    s = w.state
    s.plan[0, 1] = [2.0, 2.0, 0, 0, 0]  # robot 2's first N leg (2 moves), at (2, 2)

    def visit(xy0, xy1):
        s.pos[0] = [xy0, xy1]
        s.vel[0] = 0.0
        return run(w, NOOP).rewards[0]

    r = visit([0.1, 0.9], [2.1, 2.0])  # both reach their waypoints: (0, 1) -> (1, 1), (2, 2) -> (2, 3)
    assert r[0] == pytest.approx(0.5) and r[1] == pytest.approx(R_DIS * np.hypot(2.1, 2.0), abs=1e-5)
    np.testing.assert_allclose(s.plan[0, :, :2], [[1, 1], [2, 3]])
    assert visit([0.0, 0.0], [-3.0, -3.0])[0] == 0.0  # 1 m from its waypoint: nothing
    # at the wall: circuit 3's E leg of robot 1 of 2 (2 + 5 x 2 = 12 moves) falls outside and is used up unrewarded;
    # the S leg's first move, back within reach, is the one waypoint reached
    s.plan[0, 0] = [4.5, 4.5, 3, 1, 0]
    assert visit([4.6, 4.6], [-3.0, -3.0])[0] == pytest.approx(0.5)
    np.testing.assert_allclose(s.plan[0, 0], [4.6, 3.6, 3, 2, 1], atol=1e-5)
    assert visit([4.6, 3.6], [-3.0, -3.0])[0] == pytest.approx(0.5)  # reached on the S leg: (4.6, 2.6)


# -------------------------------------------------------------------------------------------- reward
def test_reward_hand_computed_empty_and_holding():
    # agent 0 empty, nearest resource 0.5 m away; agent 1 holding at 3 m from the nest; no contacts
    w = scene([[2.0, 0.0], [0.0, -3.0]], resources=[[2.5, 0.0]], held=[-1, 1], contact_force=0.0)
    res = run(w, NOOP)
    assert res.rewards[0, 0] == pytest.approx(R_DIS * 0.5, abs=1e-5)
    assert res.rewards[0, 1] == pytest.approx(R_DIS * 3.0, abs=1e-5)


def test_reward_pickup_event_is_shared():
    w = scene([[2.0, 0.0], [0.0, -3.0]], resources=[[2.05, 0.0], [4.0, 4.0]], contact_force=0.0)
    res = run(w, NOOP)
    assert res.pickups[0] == 1
    d1 = np.linalg.norm(np.array([4.0, 4.0]) - np.array([0.0, -3.0]))
    assert res.rewards[0, 0] == pytest.approx(R_DIS * 2.0 + 5.0, abs=1e-4)  # now holding: distance to the nest
    assert res.rewards[0, 1] == pytest.approx(R_DIS * d1 + 5.0, abs=1e-4)
    # literal eq. 6 reading: +5 per agent holding, on every step
    w = scene([[2.0, 0.0]], resources=[[2.05, 0.0], [4.0, 4.0]], hold_reward="holding")
    run(w, NOOP)
    res = run(w, NOOP)
    assert res.rewards[0, 0] == pytest.approx(R_DIS * 2.0 + 5.0, abs=1e-4)


def test_reward_deposit_and_collision():
    w = scene([[0.55, 0.0], [2.0, 2.0], [2.1, 2.0]], resources=[[4.0, 4.0]], held=[1, -1, -1], contact_force=0.0)
    res = run(w, NOOP)
    d = np.linalg.norm(np.array([4.0, 4.0]) - w.state.pos[0], axis=1)
    assert res.deposits[0] == 1
    assert res.rewards[0, 0] == pytest.approx(R_DIS * d[0] + 5.0, abs=1e-4)
    assert res.rewards[0, 1] == pytest.approx(-3.0 + R_DIS * d[1] + 5.0, abs=1e-4)
    assert res.rewards[0, 2] == pytest.approx(-3.0 + R_DIS * d[2] + 5.0, abs=1e-4)


def test_no_resource_left_means_no_distance_term():
    w = scene([[2.0, 0.0]], resources=[], contact_force=0.0)
    assert run(w, NOOP).rewards[0, 0] == 0.0


# ------------------------------------------------------------------------------------------ collisions
def test_long_contact_is_one_collision():
    w = scene([[2.0, 2.0], [2.1, 2.0]], contact_force=0.0)
    run(w, NOOP, 10)
    assert w.state.counter("agent_collisions")[0] == 1
    w.state.pos[0, 1] = [3.0, 2.0]
    run(w, NOOP)
    w.state.pos[0, 1] = [2.1, 2.0]
    run(w, NOOP, 3)
    assert w.state.counter("agent_collisions")[0] == 2, "a new contact after separating counts again"


def test_block_contact_is_one_collision():
    w = scene([[1.65, 3.0]], blocks=[[2.0, 3.0]], contact_force=0.0)
    run(w, NOOP, 5)
    assert w.state.counter("block_collisions")[0] == 1 and w.state.counter("agent_collisions")[0] == 0


# ------------------------------------------------------------------------------------- observation
def test_observation_layout_and_sorting():
    w = scene([[1.0, 1.0], [3.0, 1.0], [1.5, 1.0]], resources=[[1.3, 1.0], [1.0, 1.2], [4.0, 4.0]], held=[-1, 3, -1])
    obs = w.obs[0, 0]
    L = w.layout
    assert np.allclose(obs[L.own_pos], [1.0, 1.0]) and obs[L.own_holding] == 0
    others = L.other_agents(obs)
    assert np.allclose(others[:, :2], [[0.5, 0.0], [2.0, 0.0]]) and list(others[:, 2]) == [0, 1]
    sensed = L.sensed_resources(obs)
    assert np.allclose(sensed[:2], [[0.0, 0.2, 1.0], [0.3, 0.0, 1.0]], atol=1e-6)
    assert np.all(sensed[2:] == 0), "far resources are not sensed; the rest is zero padding"
    assert np.all(L.sensed_blocks(obs) == 0)
    assert len(L.names()) == L.dim == 5 + 3 * 2 + 3 * 7 + 3 * 3


def test_same_dim_for_every_layout():
    dims = {ObservationLayout.from_config(make_config(layout=lay, n_blocks=nb)).dim
            for lay in ("random", "semi_clustered", "clustered") for nb in (0, 12)}
    assert dims == {50}


# ----------------------------------------------------------------------------------------- actions
@pytest.mark.parametrize("bad,match", [
    (np.zeros((1, 5), int), r"shape \(1, 5\).*\(1, 6\)"),
    (np.full((1, 6), 5), "action value 5 is out of range"),
    (np.full((1, 6), -1), "action value -1 is out of range"),
    (np.full((1, 6), 1.5), "dtype float64.*integers"),
    (np.array([["a"] * 6]), "dtype"),
])
def test_bad_discrete_actions(bad, match):
    w = ForagingWorld(make_config(), 1)
    w.reset([0])
    with pytest.raises(ActionError, match=match):
        w.step(bad)


@pytest.mark.parametrize("bad,match", [
    (np.zeros((1, 6)), r"shape \(1, 6\).*\(1, 6, 2\)"),
    (np.full((1, 6, 2), np.nan), "non-finite"),
])
def test_bad_velocity_actions(bad, match):
    w = ForagingWorld(make_config(action_mode="velocity"), 1)
    w.reset([0])
    with pytest.raises(ActionError, match=match):
        w.step(bad)


def test_integral_floats_are_accepted():
    w = ForagingWorld(make_config(), 1)
    w.reset([0])
    w.step(np.ones((1, 6), dtype=np.float32))


# ------------------------------------------------------------------------- pinned to the numpy reference
def _canonical(cfg, obs):
    """Sort the listed agents / resources / blocks by (distance rounded to 1e-4, dx, dy): exact distance ties
    (the start ring is symmetric) may be broken differently by float32 and float64 arithmetic."""
    L = ObservationLayout.from_config(cfg)
    out = np.array(obs, dtype=np.float64, copy=True)
    for sl, n in ((L.agents, cfg.n_agents - 1), (L.resources, L.n_resources), (L.blocks, L.n_blocks)):
        ent = out[..., sl].reshape(*out.shape[:-1], n, 3)
        flat = ent.reshape(-1, n, 3)
        for row in flat:
            dist = np.round(np.hypot(row[:, 0], row[:, 1]), 4)
            # padding (flag 0) stays last for resources and blocks; for agents the flag is "holding"
            padding = (row[:, 2] == 0) if sl != L.agents else np.zeros(n, bool)
            row[:] = row[np.lexsort((row[:, 1], row[:, 0], dist, padding))]
        out[..., sl] = flat.reshape(*out.shape[:-1], 3 * n)
    return out


def _compare(cfg, worlds=16, steps=120, seed=0):
    rng = np.random.default_rng(seed)
    for parallel in (False, True):
        w = ForagingWorld(cfg, worlds, parallel=parallel)
        w.reset(np.arange(worlds) + 100)
        np.testing.assert_allclose(_canonical(cfg, w.obs), _canonical(cfg, reference_observe(cfg, w.state)), atol=2e-5)
        picks = deps = forgets = poor = moves = 0
        for t in range(steps):
            if cfg.action_mode == "velocity":
                act = rng.uniform(-0.25, 0.25, (worlds, cfg.n_agents, 2)).astype(np.float32)
            else:
                act = rng.integers(0, 5, (worlds, cfg.n_agents))
            before = w.state.copy()
            ref = reference_step(cfg, before, act)
            res = w.step(act)
            s_ref = ref[0]
            np.testing.assert_array_equal(w.state.held, s_ref.held)
            np.testing.assert_array_equal(w.state.res_status, s_ref.res_status)
            np.testing.assert_array_equal(w.state.counters, s_ref.counters)
            np.testing.assert_array_equal(w.state.collected_at, s_ref.collected_at)
            np.testing.assert_array_equal(w.state.contact_aa, s_ref.contact_aa)
            np.testing.assert_array_equal(w.state.contact_ab, s_ref.contact_ab)
            np.testing.assert_allclose(w.state.site, s_ref.site, atol=2e-5)
            np.testing.assert_array_equal(w.state.visited, s_ref.visited)
            np.testing.assert_allclose(w.state.plan, s_ref.plan, atol=2e-5)
            np.testing.assert_allclose(w.state.pos, s_ref.pos, atol=2e-5)
            np.testing.assert_allclose(w.state.vel, s_ref.vel, atol=2e-4)
            np.testing.assert_allclose(_canonical(cfg, res.obs), _canonical(cfg, ref[1]), atol=5e-5)
            np.testing.assert_allclose(res.rewards, ref[2], atol=2e-4)
            np.testing.assert_array_equal(res.terminated, ref[3])
            np.testing.assert_array_equal(res.truncated, ref[4])
            picks += res.pickups.sum()
            deps += res.deposits.sum()
            forgets += int(((before.site[..., 2] > 0.5) & (s_ref.site[..., 2] < 0.5)).sum())
            poor += int(((before.held < 0) & (s_ref.held >= 0) & (s_ref.site[..., 2] < 0.5)).sum())  # no site kept
            moves += int((before.plan[..., 2:] != s_ref.plan[..., 2:]).any(axis=-1).sum())  # plans moved on
            # lockstep: continue both from the reference state, so stiff contacts cannot amplify rounding
            w.state = s_ref
    return picks, deps, forgets, poor, moves


def test_kernel_matches_reference_semi_clustered():
    picks, *_ = _compare(make_config(layout="semi_clustered", max_steps=60, metrics_interval=20))
    assert picks > 0


def test_kernel_matches_reference_dense_with_blocks_and_sharing():
    # a small crowded world: many pick-ups, deposits, contacts and sensed blocks
    cfg = make_config(layout="clustered", n_resources=64, n_blocks=6, arena_half_size_m=2.4, nest_radius_m=0.3,
                      block_region_half_m=1.6, share_detections=True, site_memory=True, site_forget_m=1.0,
                      team_map=True,
                      recruitment=True, recruit_min_richness=1, recruit_decay_per_step=0.1, search_plan=True,
                      search_plan_gap_m=0.3, search_plan_hit_m=0.15, r_plan=0.5, max_steps=40,
                      metrics_interval=10)
    picks, deps, forgets, *_ = _compare(cfg, worlds=8, steps=80)
    assert picks > 10 and deps > 0 and forgets > 0  # site_forget_m 1 m: random walkers forget a few sites


def test_kernel_matches_reference_with_site_min_richness():
    # a crowded semi-clustered world: pick-ups among singles sense fewer than 3 others, in piles more
    # (and the search plan, its spirals turned: search_plan_rotate)
    cfg = make_config(layout="semi_clustered", n_resources=64, arena_half_size_m=2.4, nest_radius_m=0.3,
                      site_memory=True, site_forget_m=0.5, site_min_richness=3, search_plan=True,
                      search_plan_gap_m=0.3, search_plan_hit_m=0.15, search_plan_rotate=True, max_steps=40,
                      metrics_interval=10)
    picks, _, _, poor, moves = _compare(cfg, worlds=8, steps=80)
    assert picks > poor > 0  # some sites kept, some pick-ups too poor to keep one
    assert moves > 0  # random walkers reach some waypoints of their turned spirals


def test_kernel_matches_reference_velocity_and_holding_reward():
    # with mid-episode starts: robots scattered, resources taken, the episode's end counting them
    cfg = make_config(layout="random", action_mode="velocity", hold_reward="holding", arena_half_size_m=2.0,
                      nest_radius_m=0.3, n_resources=40, mid_episode_starts=0.5, mid_episode_max_taken=0.9)
    picks, *_ = _compare(cfg, worlds=8, steps=80)
    assert picks > 0


def test_pure_step_leaves_state_unchanged():
    w = ForagingWorld(make_config(), 2)
    w.reset([1, 2])
    before = w.state.copy()
    new, res = pure_step(w.config, w.state, np.ones((2, 6), int))
    np.testing.assert_array_equal(w.state.pos, before.pos)
    assert not np.allclose(new.pos, before.pos) and res.obs.shape == (2, 6, 50)
