"""The reactive forager: MAAC's discrete actions and speed, no memory, no learning.

A robot holding a resource heads home; one that senses a resource heads for the nearest; one that does neither
heads for its search plan's waypoint in a world with ``search_plan``, and takes a uniformly random move
without it; in a world whose robots observe their last pick-up site and forget one found empty (``site_memory``,
``site_forget_m``), one that neither holds nor senses goes back to that site first if it was rich. Each move goes
along the axis of the larger offset (MAAC's actions: no-op, +x, -x, +y, -y). It reads
only the public observation (``ObservationLayout``'s slices). It is the reference of benchmarks/paper/maac_traps.py
and search_plan_diagnostic.py, and a demonstrator MAAC can start from (``MAAC(demonstrator="reactive")``,
docs/maac.md).

:class:`Lookahead` has the same goals and steers by one step of lookahead instead (``demonstrator="lookahead"``):
of the four moves it takes the one whose next position, from the velocity it observes under MPE's damping and
speed cap, lies closest to its goal's zone, where the zone is what the world counts as arriving (the deposit
radius round the nest, the pick-up radius round the swept path for a resource, the plan's hit radius round a
waypoint); among moves that all arrive it takes the one closest to where it will head next (its waypoint after a
deposit, the nest after a pick-up). The axis rule ignores the robot's momentum: at 2 m/s a robot that turns keeps
most of its old velocity for several steps.
"""

from __future__ import annotations

import numpy as np

NOOP, PLUS_X, MINUS_X, PLUS_Y, MINUS_Y = range(5)
MOVES = np.array([[0, 0], [1, 0], [-1, 0], [0, 1], [0, -1]], np.float64)  # each action's unit acceleration
HOME, RESOURCE, WAYPOINT, SEARCH, SITE = range(5)  # a goal's kind (Reactive.goals)


class Reactive:
    """The reactive forager (module docstring), with SB3's ``predict``; seeded, for joint (B, N, D) observations of
    ``config``'s layout (default: the default world's)."""

    def __init__(self, seed: int = 0, config=None, site_min_richness: int = 3):
        from mpe_foraging import ForagingConfig, ObservationLayout

        self.config = config or ForagingConfig()
        if self.config.action_mode != "discrete":
            raise ValueError(f"{type(self).__name__} drives MAAC's discrete actions; the world has action_mode="
                             f"{self.config.action_mode!r}")
        self.layout = ObservationLayout.from_config(self.config)
        self.rng = np.random.default_rng(seed)
        self.site_min_richness = site_min_richness
        # its last pick-up site is a goal only where the world forgets a site found empty (site_forget_m): a robot
        # without memory of its own would otherwise return to an emptied site for ever
        self.returns = bool(self.config.site_memory and self.config.site_forget_m > 0)

    def goals(self, obs):
        """Each robot's goal offset (..., 2), its kind (..., ): HOME, RESOURCE, WAYPOINT, SEARCH (a random move, no
        plan) or SITE, and the offset it heads for after reaching it (..., 2): the waypoint after home (the nest
        without a plan), the nest after a resource, a waypoint or a site. In a world with ``site_memory`` and
        ``site_forget_m`` an empty robot that senses nothing heads back to its last pick-up site (SITE) while the
        world keeps it, if it sensed at least ``site_min_richness`` other resources there; that site is also where
        it heads after home."""
        L = self.layout
        nearest = L.sensed_resources(obs)[..., 0, :]
        holding = obs[..., L.own_holding] > 0.5
        sensing = nearest[..., 2] > 0
        home = -obs[..., :2]
        planned = L.plan.stop > L.plan.start
        search = obs[..., L.plan] if planned else np.zeros_like(home)
        kind = np.where(holding, HOME, np.where(sensing, RESOURCE, WAYPOINT if planned else SEARCH))
        after = np.where(holding[..., None], search if planned else home, home)
        if self.returns:
            site = obs[..., L.site]
            back = (site[..., 2] > 0.5) & (site[..., 3] >= self.site_min_richness)
            search = np.where((back & ~holding & ~sensing)[..., None], site[..., :2], search)
            kind = np.where(back & ~holding & ~sensing, SITE, kind)
            after = np.where((back & holding)[..., None], site[..., :2], after)
        goal = np.where((kind == HOME)[..., None], home, np.where((kind == RESOURCE)[..., None], nearest[..., :2],
                                                                  search))
        return goal, kind, after

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        goal, kind, _ = self.goals(obs)
        toward = axis_moves(goal)
        if self.layout.plan.stop > self.layout.plan.start:
            return toward, state
        return np.where(kind == SEARCH, self.rng.integers(1, 5, toward.shape), toward), state


def axis_moves(goal):
    """:class:`Reactive`'s steering: per robot, the move along the axis of the larger offset of ``goal`` (..., 2)."""
    dx, dy = goal[..., 0], goal[..., 1]
    return np.where(np.abs(dx) >= np.abs(dy), np.where(dx > 0, PLUS_X, MINUS_X), np.where(dy > 0, PLUS_Y, MINUS_Y))


def next_velocity(config, vel, move):
    """The velocity (..., 2) after one step of ``move`` (an action 0-4, or an array of them) from ``vel`` (..., 2) in
    m/s, under MPE's damping and the speed cap, as the world steps it (without collisions)."""
    v = (1.0 - config.damping) * vel + config.accel_m_s2 * config.dt_s * MOVES[move]
    speed = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.where(speed > config.max_speed_m_s, v * (config.max_speed_m_s / np.maximum(speed, 1e-12)), v)


def goal_zone(config, kind):
    """The radius (..., ) round a goal of kind ``kind`` within which the world counts an arrival, with a margin inside
    it (float32 rounding in the world must not decide an arrival): the deposit radius for HOME, the plan's hit radius
    for a WAYPOINT, ``site_forget_m`` for a SITE (what the world needs to forget a site found empty); 0 for a
    RESOURCE, which :func:`shortfall` measures against the pick-up radius round the swept path."""
    zone = np.select([kind == HOME, kind == WAYPOINT, kind == SITE],
                     [config.deposit_radius_m, config.search_plan_hit_m, config.site_forget_m], 0.0)
    return zone * 0.9


def shortfall(config, goal, kind, zone, step):
    """How far (..., ) a step ``step`` (..., 2) from the robot ends short of arriving at its goal offset ``goal``
    (..., 2): 0 where it arrives. A resource is picked up where the swept path passes within the pick-up radius."""
    end = np.linalg.norm(goal - step, axis=-1)
    t = np.clip((goal * step).sum(-1) / np.maximum((step * step).sum(-1), 1e-12), 0.0, 1.0)
    swept = np.linalg.norm(goal - t[..., None] * step, axis=-1)
    return np.where(kind == RESOURCE, np.where(swept < 0.9 * config.pickup_radius_m, 0.0, end),
                    np.maximum(end - zone, 0.0))


def lookahead_moves(config, goal, kind, after, vel, rng=None):
    """:class:`Lookahead`'s steering for goal offsets ``goal`` (..., 2) of kind ``kind`` (..., ), the offsets
    ``after`` (..., 2) it heads for next and velocities ``vel`` (..., 2) in m/s: the move (1-4) per robot whose
    next position arrives at the goal's zone (:func:`goal_zone`) or ends nearest it, ties towards ``after``. A
    SEARCH goal (no plan) gets a uniformly random move from ``rng`` (without one, the steering's move towards
    ``goal``)."""
    zone = goal_zone(config, kind)
    goal, after, vel = (np.asarray(a, np.float64) for a in (goal, after, vel))
    best = arg = None
    for a in range(1, 5):
        step = next_velocity(config, vel, a) * config.dt_s
        cost = 1000.0 * shortfall(config, goal, kind, zone, step) + np.linalg.norm(after - step, axis=-1)
        if best is None:
            best, arg = cost, np.full(cost.shape, a)
        else:
            arg = np.where(cost < best, a, arg)
            best = np.minimum(cost, best)
    if rng is not None and np.any(kind == SEARCH):
        arg = np.where(kind == SEARCH, rng.integers(1, 5, arg.shape), arg)
    return arg


class Lookahead(Reactive):
    """The reactive forager's goals, steered by one step of lookahead (module docstring)."""

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        goal, kind, after = self.goals(obs)
        return lookahead_moves(self.config, goal, kind, after, obs[..., self.layout.own_vel], self.rng), state
