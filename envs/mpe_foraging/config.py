"""The world's configuration: one frozen dataclass that validates itself.

Units are metres, seconds and environment steps. The paper mixes metres and MPE's native units; its code
uses 1 MPE unit = 5 m (Table I's radii are the code's sizes x 5), see docs/environment.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

LAYOUTS = ("random", "semi_clustered", "clustered")
ACTION_MODES = ("discrete", "velocity")
HOLD_REWARDS = ("pickup", "holding")

#: default per-step speed caps (paper §III.B: 0.04 / 0.034 MPE units per step x 5 m)
MAX_SPEED_LEARNED_M = 0.2
MAX_SPEED_SCRIPTED_M = 0.17


class ConfigError(ValueError):
    """A configuration field has a value that is not allowed. The message names the field."""


def _fail(name: str, value, allowed: str) -> None:
    raise ConfigError(f"ForagingConfig.{name}={value!r} is not allowed: {allowed}")


SITE_RICHNESS_CAP = 20  # site memory counts the other sensed resources up to this (inside the observation bound)


@dataclass(frozen=True)
class ForagingConfig:
    """Every parameter of the foraging world. Construct with keywords; invalid values raise ConfigError."""

    # --- layout ---------------------------------------------------------------------------------------
    layout: str = "semi_clustered"  # ARGoS FoodDistribution: random / clustered / power law
    n_agents: int = 6  # paper Table I
    n_resources: int = 256  # paper Table I
    n_blocks: int = 0  # paper Fig. 7 uses 12 (ForagingRandomBlocks-v0)
    arena_half_size_m: float = 5.0  # paper Table I: 10 m x 10 m, solid walls
    nest_radius_m: float = 0.5  # paper Table I
    resource_radius_m: float = 0.015  # paper Table I
    agent_radius_m: float = 0.085  # paper Table I (= MPE size 0.017 x 5)
    block_radius_m: float = 0.3  # our choice: "bigger than agents" (paper §IV.D); 3.5 agent radii
    pile_spacing_m: float = 0.15  # ARGoS: 3 x FoodRadius between pile neighbours
    pile_clearance_m: float = 0.10  # ARGoS: a pile is redrawn within 2 x FoodRadius of a placed item
    placement_margin_m: float = 0.10  # items stay this far inside the agents' reachable square
    blocks_per_row: int = 3  # paper Fig. 7: "3 in a row"
    block_gap_m: float = 0.10  # gap between blocks of a row, narrower than an agent: a row is a wall
    block_region_half_m: float = 2.5  # paper Fig. 7: blocks in the central region
    start_gap_m: float = 0.05  # agents start this far outside the deposit boundary, spread round it
    placement_tries: int = 1000  # redraws per pile before the layout is declared impossible
    # --- episode --------------------------------------------------------------------------------------
    max_steps: int = 1000  # paper: 1000-step evaluation episodes (it trained on 100)
    metrics_interval: int = 100  # paper Fig. 5 reports collected every 100 steps
    mid_episode_starts: float = 0.0  # beyond the paper (training): the chance that an episode starts mid-episode
    mid_episode_max_taken: float = 0.75  # such a start has up to this fraction taken, the nearest to the nest first
    n_resources_min: int = 0  # beyond the paper (training): > 0 draws each episode's resource count from
    # [n_resources_min, n_resources], its layout made for that count (the other slots start empty)
    # --- physics (MPE, in metres) -----------------------------------------------------------------------
    dt_s: float = 0.1  # MPE
    damping: float = 0.25  # MPE: v <- (1 - damping) v + a dt
    agent_mass_kg: float = 1.0  # MPE
    accel_m_s2: float = 11.25  # paper code's effective 1.5^2 = 2.25 MPE units/s^2, x 5 m
    contact_force: float = 100.0  # MPE contact_force 1e2; force/penetration is unit-free under scaling
    contact_margin_m: float = 0.005  # MPE contact_margin 1e-3 units x 5
    action_mode: str = "discrete"  # discrete (learned agents) or velocity (scripted controllers)
    max_speed_per_step_m: float | None = None  # None: 0.2 for discrete, 0.17 for velocity (paper §III.B)
    # --- sensing and observation ----------------------------------------------------------------------
    sensing_radius_m: float = 0.85  # paper: 10 x the agent's size
    n_observed_resources: int = 7  # paper: "max is 7"
    n_observed_blocks: int = 3  # nearest blocks within sensing (zeros where none)
    share_detections: bool = False  # paper: agents pass each other what they detect
    site_memory: bool = False  # beyond the paper: each agent observes where it last picked up, and how rich it was
    site_forget_m: float = 0.0  # beyond the paper: > 0: an empty agent this close to its site that senses no resource
    # on the ground forgets it (CPFA's robot giving up on a site it finds empty); 0: kept until the next pick-up
    site_min_richness: int = 0  # beyond the paper: a pick-up with fewer others sensed keeps no site (drops the last)
    team_map: bool = False  # beyond the paper: each agent observes how much of the ground around it the team visited
    team_map_cell_m: float = 0.5  # the visited map's cell; each of the 8 neighbouring blocks is 3 x 3 cells
    recruitment: bool = False  # beyond the paper: each agent observes the nearest rich site any agent reported
    recruit_min_richness: int = 3  # a deposit reports its pick-up site when it sensed at least this many others there
    recruit_decay_per_step: float = 0.01  # a report's strength is exp(-this x its age); it is gone below 0.05
    search_plan: bool = False  # beyond the paper: each agent observes its next waypoint on a spiral of its own
    search_plan_gap_m: float = 0.5  # the spirals' track spacing (DDSA's interleaved spirals, at a sensing agent's g)
    search_plan_hit_m: float = 0.25  # a waypoint this close counts as reached: the plan moves on
    search_plan_rotate: bool = False  # agent i's spiral turned clockwise by i quarter turns (N, E, S, W, N, ...)
    # --- reward (paper eq. 5 and 6) -------------------------------------------------------------------
    r_coll: float = -3.0
    r_dis: float = -0.1  # per m: the paper's -0.5 per MPE unit of distance (1 unit = 5 m), as its code computes it
    r_hold: float = 5.0
    r_dep: float = 5.0
    hold_reward: str = "pickup"  # pickup: pick-up events (paper code); holding: agents holding (literal eq. 6)
    r_plan: float = 0.0  # beyond the paper (training): to an agent, per search-plan waypoint it reaches while empty

    def __post_init__(self) -> None:
        if self.max_speed_per_step_m is None:
            default = MAX_SPEED_LEARNED_M if self.action_mode == "discrete" else MAX_SPEED_SCRIPTED_M
            object.__setattr__(self, "max_speed_per_step_m", default)
        self._validate()

    # ---------------------------------------------------------------------------------------------------
    def _validate(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            kind = f.type if isinstance(f.type, str) else f.type.__name__
            if kind == "bool":
                if not isinstance(value, bool):
                    _fail(f.name, value, "must be True or False")
            elif kind == "int":
                if isinstance(value, bool) or not isinstance(value, int):
                    _fail(f.name, value, "must be an integer")
            elif kind.startswith("float"):
                if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                    _fail(f.name, value, "must be a finite number")
            elif kind == "str" and not isinstance(value, str):
                _fail(f.name, value, "must be a string")
        choices = {"layout": LAYOUTS, "action_mode": ACTION_MODES, "hold_reward": HOLD_REWARDS}
        for name, allowed in choices.items():
            if getattr(self, name) not in allowed:
                _fail(name, getattr(self, name), f"one of {', '.join(allowed)}")
        positive = ("arena_half_size_m", "nest_radius_m", "resource_radius_m", "agent_radius_m",
                    "block_radius_m", "pile_spacing_m", "dt_s", "agent_mass_kg", "accel_m_s2",
                    "contact_margin_m", "max_speed_per_step_m", "sensing_radius_m", "block_region_half_m",
                    "team_map_cell_m", "recruit_decay_per_step", "search_plan_gap_m", "search_plan_hit_m")
        for name in positive:
            if getattr(self, name) <= 0:
                _fail(name, getattr(self, name), "must be > 0")
        non_negative = ("pile_clearance_m", "placement_margin_m", "block_gap_m", "start_gap_m",
                        "contact_force", "n_blocks", "n_observed_blocks")
        for name in non_negative:
            if getattr(self, name) < 0:
                _fail(name, getattr(self, name), "must be >= 0")
        at_least_one = ("n_agents", "n_resources", "max_steps", "metrics_interval", "n_observed_resources",
                        "blocks_per_row", "placement_tries", "recruit_min_richness")
        for name in at_least_one:
            if getattr(self, name) < 1:
                _fail(name, getattr(self, name), "must be >= 1")
        if self.team_map and 2 * self.arena_half_size_m / self.team_map_cell_m > 256:
            _fail("team_map_cell_m", self.team_map_cell_m, f"must be >= {2 * self.arena_half_size_m / 256:.4g} m: the "
                  "team map has at most 256 x 256 cells per world")
        if self.recruit_min_richness > SITE_RICHNESS_CAP:
            _fail("recruit_min_richness", self.recruit_min_richness, f"must be <= {SITE_RICHNESS_CAP}, the most a "
                  "site's richness counts")
        if self.search_plan_gap_m <= self.search_plan_hit_m:
            _fail("search_plan_gap_m", self.search_plan_gap_m, f"must exceed search_plan_hit_m="
                  f"{self.search_plan_hit_m:g}: a next waypoint inside the hit radius would be passed at once")
        if self.site_forget_m < 0 or (self.site_forget_m and not self.site_memory):
            _fail("site_forget_m", self.site_forget_m, "must be >= 0, and 0 without site_memory (it forgets the site "
                  "that site_memory observes)")
        if not 0 <= self.site_min_richness <= SITE_RICHNESS_CAP or (self.site_min_richness and not self.site_memory):
            _fail("site_min_richness", self.site_min_richness, f"must be in 0..{SITE_RICHNESS_CAP} (the most a site's "
                  "richness counts), and 0 without site_memory (it decides which sites site_memory keeps)")
        if self.search_plan_rotate and not self.search_plan:
            _fail("search_plan_rotate", self.search_plan_rotate, "must be False without search_plan (it turns the "
                  "plan's spirals)")
        if self.r_plan and not self.search_plan:
            _fail("r_plan", self.r_plan, "must be 0 without search_plan (it rewards the plan's waypoints reached)")
        if self.r_plan < 0:
            _fail("r_plan", self.r_plan, "must be >= 0 (a reward for following the plan; 0 is off)")
        if not 0 <= self.mid_episode_starts <= 1:
            _fail("mid_episode_starts", self.mid_episode_starts, "must be in [0, 1] (a probability per episode)")
        if not 0 <= self.mid_episode_max_taken < 1:
            _fail("mid_episode_max_taken", self.mid_episode_max_taken,
                  "must be in [0, 1) (a fraction of the resources)")
        if self.n_resources_min and not 1 <= self.n_resources_min <= self.n_resources:
            _fail("n_resources_min", self.n_resources_min,
                  f"must be 0 (off) or in [1, n_resources={self.n_resources}]: the fewest resources an episode draws")
        if self.n_resources_min and self.mid_episode_starts > 0:
            _fail("n_resources_min", self.n_resources_min, "cannot be combined with mid_episode_starts (each takes "
                  "resources off the ground at reset); use one of them")
        if not 0 <= self.damping < 1:
            _fail("damping", self.damping, "must be in [0, 1)")
        if self.n_agents > 64:
            _fail("n_agents", self.n_agents, "must be <= 64")
        reach = self.arena_half_size_m - self.agent_radius_m - self.placement_margin_m
        if reach <= self.nest_radius_m + self.resource_radius_m:
            _fail("arena_half_size_m", self.arena_half_size_m,
                  "leaves no room for resources outside the nest; make the arena larger")
        ring = self.start_radius_m + self.agent_radius_m
        if ring >= self.arena_half_size_m:
            _fail("nest_radius_m", self.nest_radius_m, "leaves no room to start the agents inside the arena")
        spacing = 2 * math.pi * self.start_radius_m / self.n_agents
        if self.n_agents > 1 and spacing <= 2 * self.agent_radius_m:
            _fail("n_agents", self.n_agents,
                  f"at most {int(2 * math.pi * self.start_radius_m / (2 * self.agent_radius_m))} agents fit "
                  "round the nest without touching")
        if self.n_blocks:
            room = self.wall_limit_m - self.block_radius_m - 4 * self.agent_radius_m
            if self.block_region_half_m > room:
                # a block closer to a wall than two agent widths would trap agents between it and the wall
                _fail("block_region_half_m", self.block_region_half_m,
                      f"must be <= {room:.3f} m so that a two-agent passage stays between blocks and walls")
            if self.block_region_half_m < self.block_keepout_m:
                _fail("block_region_half_m", self.block_region_half_m,
                      f"must exceed {self.block_keepout_m:.3f} m, the blocks' keep-out round the start ring")

    # --- derived quantities (one place each) ----------------------------------------------------------
    @property
    def max_speed_m_s(self) -> float:
        """Speed cap in m/s: the per-step cap divided by dt."""
        return self.max_speed_per_step_m / self.dt_s

    @property
    def deposit_radius_m(self) -> float:
        """A holding agent whose centre is closer than this to the nest centre deposits (overlap)."""
        return self.nest_radius_m + self.agent_radius_m

    @property
    def pickup_radius_m(self) -> float:
        """An empty agent whose swept centre passes closer than this to a resource picks it up."""
        return self.agent_radius_m + self.resource_radius_m

    @property
    def start_radius_m(self) -> float:
        """Agents start on this circle round the nest centre."""
        return self.nest_radius_m + self.agent_radius_m + self.start_gap_m

    @property
    def wall_limit_m(self) -> float:
        """Agent centres stay within [-wall_limit_m, wall_limit_m] on each axis (the body stays inside)."""
        return self.arena_half_size_m - self.agent_radius_m

    @property
    def placement_limit_m(self) -> float:
        """Resources lie within [-placement_limit_m, placement_limit_m] on each axis."""
        return self.wall_limit_m - self.placement_margin_m

    @property
    def block_keepout_m(self) -> float:
        """Block centres stay at least this far from the nest centre, so the start ring stays free."""
        return self.start_radius_m + 2 * self.agent_radius_m + self.block_radius_m + 0.2

    @property
    def n_checkpoints(self) -> int:
        """Number of 'collected at step k * metrics_interval' checkpoints in an episode."""
        return self.max_steps // self.metrics_interval

    def replace(self, **changes) -> "ForagingConfig":
        """A copy with some fields changed (validated). Unknown names raise ConfigError listing valid ones."""
        return make_config(base=self, **changes)


FIELD_NAMES = tuple(f.name for f in fields(ForagingConfig))


def make_config(base: ForagingConfig | None = None, **kwargs) -> ForagingConfig:
    """Build a config from keyword arguments, rejecting unknown field names with the list of valid ones."""
    unknown = sorted(set(kwargs) - set(FIELD_NAMES))
    if unknown:
        raise ConfigError(
            f"unknown ForagingConfig field(s) {', '.join(map(repr, unknown))}; valid fields: {', '.join(FIELD_NAMES)}"
        )
    if base is not None:
        values = {f.name: getattr(base, f.name) for f in fields(base)}
        if "action_mode" in kwargs and "max_speed_per_step_m" not in kwargs:
            values["max_speed_per_step_m"] = None  # re-derive the default for the new mode
        values.update(kwargs)
        return ForagingConfig(**values)
    return ForagingConfig(**kwargs)


__all__ = ["ForagingConfig", "ConfigError", "make_config", "LAYOUTS", "ACTION_MODES", "FIELD_NAMES",
           "MAX_SPEED_LEARNED_M", "MAX_SPEED_SCRIPTED_M"]
