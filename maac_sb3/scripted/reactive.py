"""The reactive forager: MAAC's discrete actions and speed, no memory, no learning.

A robot holding a resource heads home; one that senses a resource heads for the nearest; one that does neither
heads for its search plan's waypoint in a world with ``search_plan``, and takes a uniformly random move
without it. Each move goes along the axis of the larger offset (MAAC's actions: no-op, +x, -x, +y, -y). It reads
only the public observation (``ObservationLayout``'s slices). It is the reference of benchmarks/paper/maac_traps.py
and search_plan_diagnostic.py, and a demonstrator MAAC can start from (``MAAC(demonstrator="reactive")``,
docs/maac.md).
"""

from __future__ import annotations

import numpy as np

NOOP, PLUS_X, MINUS_X, PLUS_Y, MINUS_Y = range(5)


class Reactive:
    """The reactive forager (module docstring), with SB3's ``predict``; seeded, for joint (B, N, D) observations of
    ``config``'s layout (default: the default world's)."""

    def __init__(self, seed: int = 0, config=None):
        from mpe_foraging import ForagingConfig, ObservationLayout

        self.config = config or ForagingConfig()
        if self.config.action_mode != "discrete":
            raise ValueError(f"Reactive drives MAAC's discrete actions; the world has action_mode="
                             f"{self.config.action_mode!r}")
        self.layout = ObservationLayout.from_config(self.config)
        self.rng = np.random.default_rng(seed)

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        L = self.layout
        nearest = L.sensed_resources(obs)[..., 0, :]
        holding = obs[..., L.own_holding] > 0.5
        sensing = nearest[..., 2] > 0
        dx = np.where(holding, -obs[..., 0], nearest[..., 0])
        dy = np.where(holding, -obs[..., 1], nearest[..., 1])
        planned = L.plan.stop > L.plan.start
        if planned:  # nothing held or sensed: on to the plan's waypoint
            dx = np.where(holding | sensing, dx, obs[..., L.plan.start])
            dy = np.where(holding | sensing, dy, obs[..., L.plan.start + 1])
        toward = np.where(np.abs(dx) >= np.abs(dy), np.where(dx > 0, PLUS_X, MINUS_X),
                          np.where(dy > 0, PLUS_Y, MINUS_Y))
        if planned:
            return toward, state
        return np.where(holding | sensing, toward, self.rng.integers(1, 5, toward.shape)), state
