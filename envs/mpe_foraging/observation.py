"""The observation layout: one object with named slices, used by the core, policies, controllers and tests.

Agent i observes, in this order (metres, m/s, flags in {0, 1}):

* ``own_pos`` (2): its position, which is its offset from the nest centre;
* ``own_vel`` (2): its velocity in m/s;
* ``own_holding`` (1): 1 while it carries a resource;
* ``agents`` ((n_agents - 1) x 3): every other agent as (dx, dy, holding), nearest first (ties by index);
* ``resources`` (n_observed_resources x 3): the nearest sensed resources on the ground as (dx, dy, present),
  nearest first, zero-padded;
* ``blocks`` (n_observed_blocks x 3): the nearest blocks whose edge lies within sensing, as (dx, dy, present)
  of their centre, nearest first, zero-padded (all zeros in worlds without blocks);
* ``site`` (4, only with ``site_memory``): its last pick-up site as (dx, dy, known, richness): the offset to
  where it last picked up a resource, 1 once it has picked one up, and how many other resources on the ground
  it sensed at that moment, up to 20 (CPFA's site fidelity, to be learned); all zeros before its first pick-up;
* ``team`` (8, only with ``team_map``): where the team has been: the arena is a map of ``team_map_cell_m``
  cells, a cell counts as visited once any agent's centre has been in it this episode (the start ring from the
  start), and the entries are the visited fraction of each of the 8 blocks of 3 x 3 cells around the agent's own
  cell, south-west to north-east row by row (a block wholly outside the arena counts as visited);
* ``recruit`` (4, only with ``recruitment``): the nearest site that any agent reported rich, as
  (dx, dy, present, strength): an agent that deposits a resource picked up where it sensed at least
  ``recruit_min_richness`` others reports that site; the report's strength is exp(-``recruit_decay_per_step`` x
  its age in steps), and it is gone once that is below 0.05 (CPFA's pheromone, to be learned); zeros when none;
* ``plan`` (2, only with ``search_plan``): the offset (dx, dy) to its next waypoint on a square spiral of its own
  out of the nest, DDSA's interleaved spirals with track spacing ``search_plan_gap_m``: a waypoint within
  ``search_plan_hit_m`` of the agent is passed and the next one taken; one beyond the agents' reach becomes the
  agent's own position and is passed at once (so a spiral that has left the arena runs along the walls); with
  ``search_plan_rotate`` agent i's spiral is turned clockwise by i quarter turns.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import ForagingConfig

ENTRY = 3  # (dx, dy, flag) for every listed entity


SITE_ENTRIES = 4  # dx, dy, known, richness
TEAM_ENTRIES = 8  # the visited fraction of the 8 neighbouring blocks
TEAM_NAMES = ("team_sw", "team_s", "team_se", "team_w", "team_e", "team_nw", "team_n", "team_ne")
RECRUIT_ENTRIES = 4  # dx, dy, present, strength
RECRUIT_NAMES = ("recruit_dx", "recruit_dy", "recruit_present", "recruit_strength")
PLAN_ENTRIES = 2  # dx, dy to the next waypoint
PLAN_NAMES = ("plan_dx", "plan_dy")


@dataclass(frozen=True)
class ObservationLayout:
    n_agents: int
    n_resources: int
    n_blocks: int
    site_memory: bool = False
    team_map: bool = False
    recruitment: bool = False
    search_plan: bool = False

    @classmethod
    def from_config(cls, config: ForagingConfig) -> "ObservationLayout":
        return cls(config.n_agents, config.n_observed_resources, config.n_observed_blocks, config.site_memory,
                   config.team_map, config.recruitment, config.search_plan)

    # offsets ------------------------------------------------------------------------------------------
    @property
    def own_pos(self) -> slice:
        return slice(0, 2)

    @property
    def own_vel(self) -> slice:
        return slice(2, 4)

    @property
    def own_holding(self) -> int:
        return 4

    @property
    def agents(self) -> slice:
        return slice(5, 5 + ENTRY * (self.n_agents - 1))

    @property
    def resources(self) -> slice:
        start = self.agents.stop
        return slice(start, start + ENTRY * self.n_resources)

    @property
    def blocks(self) -> slice:
        start = self.resources.stop
        return slice(start, start + ENTRY * self.n_blocks)

    @property
    def site(self) -> slice:
        start = self.blocks.stop
        return slice(start, start + (SITE_ENTRIES if self.site_memory else 0))

    @property
    def team(self) -> slice:
        start = self.site.stop
        return slice(start, start + (TEAM_ENTRIES if self.team_map else 0))

    @property
    def recruit(self) -> slice:
        start = self.team.stop
        return slice(start, start + (RECRUIT_ENTRIES if self.recruitment else 0))

    @property
    def plan(self) -> slice:
        start = self.recruit.stop
        return slice(start, start + (PLAN_ENTRIES if self.search_plan else 0))

    @property
    def dim(self) -> int:
        return self.plan.stop

    # views --------------------------------------------------------------------------------------------
    def other_agents(self, obs: np.ndarray) -> np.ndarray:
        """(..., n_agents - 1, 3) view: dx, dy, holding of the other agents, nearest first."""
        return obs[..., self.agents].reshape(*obs.shape[:-1], self.n_agents - 1, ENTRY)

    def sensed_resources(self, obs: np.ndarray) -> np.ndarray:
        """(..., n_observed_resources, 3) view: dx, dy, present of the nearest sensed resources."""
        return obs[..., self.resources].reshape(*obs.shape[:-1], self.n_resources, ENTRY)

    def sensed_blocks(self, obs: np.ndarray) -> np.ndarray:
        """(..., n_observed_blocks, 3) view: dx, dy, present of the nearest sensed blocks."""
        return obs[..., self.blocks].reshape(*obs.shape[:-1], self.n_blocks, ENTRY)

    def names(self) -> list[str]:
        """One name per observation entry, for tables and debugging."""
        out = ["own_x", "own_y", "own_vx", "own_vy", "own_holding"]
        for prefix, n in (("agent", self.n_agents - 1), ("resource", self.n_resources), ("block", self.n_blocks)):
            flag = "holding" if prefix == "agent" else "present"
            for k in range(n):
                out += [f"{prefix}{k}_dx", f"{prefix}{k}_dy", f"{prefix}{k}_{flag}"]
        if self.site_memory:
            out += ["site_dx", "site_dy", "site_known", "site_richness"]
        if self.team_map:
            out += list(TEAM_NAMES)
        if self.recruitment:
            out += list(RECRUIT_NAMES)
        if self.search_plan:
            out += list(PLAN_NAMES)
        return out
