"""The physical ceiling: the most resources any controller could collect on a layout by step T.

One resource per trip, and each trip costs at least a straight radial round trip between the deposit boundary
(nest radius + agent radius: a holding agent whose centre ends a step inside it deposits) and the pick-up
reach of the resource (agent radius + resource radius: an empty agent whose swept centre passes that close
picks it up). Each leg is whole steps at the controller's maximum speed v (a step moves along one straight
segment, so the agent cannot turn back within the step it picks up), and pick-up and deposit are decided on
the holding state at the start of a step, so they never share a step: a resource at distance d from the nest
centre costs ``max(2, 2 ceil((d - reach - boundary) / v))`` steps. The swarm has ``n_agents * T`` agent-steps
by step T, plus at most ``ceil(start_gap / v)`` per agent because agents start a little outside the deposit
boundary; no controller can have finished more trips than the largest k whose k cheapest trips fit into that
budget. The bound ignores turning, collisions, blocks, walls and that an agent cannot split its steps among
trips, so it is loose but never exceeded (tests/test_ceiling.py checks it against every controller).
"""

from __future__ import annotations

import numpy as np

from mpe_foraging import ForagingConfig


def trip_steps(config: ForagingConfig, resource_xy: np.ndarray) -> np.ndarray:
    """The fewest whole steps a pick-up-and-deposit round trip can take, per resource (..., M) from
    positions (..., M, 2) in metres, nest at the origin."""
    d = np.linalg.norm(np.asarray(resource_xy, dtype=np.float64), axis=-1)
    one_way = np.maximum(d - config.pickup_radius_m - config.deposit_radius_m, 0.0)
    # a tiny tolerance so that a distance that is a whole number of steps is not rounded up by float error
    leg = np.ceil(one_way / config.max_speed_per_step_m - 1e-9)
    return np.maximum(2.0 * leg, 2.0).astype(np.int64)


def ceiling(config: ForagingConfig, resource_xy: np.ndarray, steps) -> np.ndarray:
    """Upper bound on resources collected by each step in ``steps``, for one layout (M, 2) or a batch
    (E, M, 2) of layouts; returns (..., len(steps)) integers."""
    costs = np.sort(trip_steps(config, resource_xy), axis=-1)
    cumulative = np.cumsum(costs, axis=-1)  # cost of the k cheapest trips, k = 1..M
    head_start = int(np.ceil(config.start_gap_m / config.max_speed_per_step_m - 1e-9))
    budget = config.n_agents * (np.asarray(steps, dtype=np.int64) + head_start)  # agent-steps by each T
    # largest k with cumulative[k-1] <= budget
    flat = cumulative.reshape(-1, cumulative.shape[-1])
    out = np.stack([np.searchsorted(row, budget, side="right") for row in flat])
    return out.reshape(*cumulative.shape[:-1], len(budget))
