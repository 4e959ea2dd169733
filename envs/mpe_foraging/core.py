"""The batched core: B foraging worlds stepped at once.

The rules, in the order one step applies them (all positions in metres, velocities in m/s):

1. forces on the pre-move positions: the action (``discrete``: one of no-op, +x, -x, +y, -y times
   ``accel_m_s2``; ``velocity``: the acceleration that reaches the desired velocity, capped at ``accel_m_s2``)
   plus MPE's softplus contact forces between agents (equal and opposite) and from blocks (blocks don't move);
2. MPE integration ``v <- (1 - damping) v + F/m dt``, the speed clipped to ``max_speed_per_step_m / dt``,
   ``x <- x + v dt``; walls clamp the centre to the arena less one agent radius and stop the normal velocity;
3. deposit: an agent that held a resource at the start of the step and now overlaps the nest drops it; it
   counts as collected;
4. pick-up: each agent that was empty at the start of the step, in index order, takes the lowest-index
   resource on the ground within ``agent + resource radius`` of the segment it moved along this step (so a
   0.2 m/step agent cannot skip a 0.015 m resource); one resource per agent, one agent per resource;
5. contacts on the new positions: C_i = agents and blocks agent i overlaps; a pair that stays in contact
   over consecutive steps is one collision;
6. the observation (observation.py) and the reward (paper eq. 5 and 6) on the new state;
7. counters and checkpoints; ``terminated`` when every resource is collected (or was off the ground at the start:
   taken before a mid-episode start, or a slot past a drawn count), ``truncated`` at ``max_steps``.

The core never resets a world by itself: the views do, so each owns its seeding and autoreset.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from . import _kernels as K
from .config import ForagingConfig
from .layouts import drawn_layouts, mid_episode_starts, start_positions
from .observation import ObservationLayout

N_ACTIONS = 5  # no-op, +x, -x, +y, -y
COUNTERS = ("step", "collected", "pickups", "agent_collisions", "block_collisions", "taken_at_start")
# the parallel kernel splits the worlds into chunks of K.CHUNK (16): with fewer than two chunks it has nothing to
# share out and pays its dispatch, so below 32 worlds the serial kernel is faster (2x faster above, on 2 cores)
PARALLEL_MIN_WORLDS = 2 * K.CHUNK


class ActionError(ValueError):
    """An action has the wrong shape, type or value. The message names what is wrong."""


@dataclass
class WorldState:
    """State of B worlds. Arrays have the batch of worlds as leading axis.

    held[b, i] is the index of the resource agent i carries, or -1. res_xy (and its view res_pos) holds the ground
    position of each resource, or a far sentinel once it is carried or collected; res_status is 0 on the ground,
    1 carried, 2 collected. counters columns are COUNTERS. collected_at[b, k] is the number collected at step
    (k + 1) * metrics_interval, -1 until that step is reached.
    """

    pos: np.ndarray  # (B, N, 2) float32
    vel: np.ndarray  # (B, N, 2) float32
    held: np.ndarray  # (B, N) int64
    res_xy: np.ndarray  # (B, 2, M) float32: x row and y row (the kernels' distance pass vectorises over M)
    res_status: np.ndarray  # (B, M) int8
    blocks: np.ndarray  # (B, K, 2) float32
    site: np.ndarray  # (B, N, 4) float32: last pick-up site x, y, known, other resources sensed there
    visited: np.ndarray  # (B, G, G) uint8: the team map (team_map), 1 where an agent's centre has been; G = 1 when off
    reports: np.ndarray  # (B, N, 4) float32: each agent's last report of a rich site (recruitment): x, y, made, step
    plan: np.ndarray  # (B, N, 5) float32: each agent's search plan (search_plan): waypoint x, y, circuit, leg, moves
    contact_aa: np.ndarray  # (B, N, N) bool, upper triangle used
    contact_ab: np.ndarray  # (B, N, K) bool
    counters: np.ndarray  # (B, 6) int32
    collected_at: np.ndarray  # (B, C) int32

    @classmethod
    def zeros(cls, config: ForagingConfig, n_worlds: int) -> "WorldState":
        B, N, M, Kb = n_worlds, config.n_agents, config.n_resources, config.n_blocks
        return cls(
            pos=np.zeros((B, N, 2), np.float32),
            vel=np.zeros((B, N, 2), np.float32),
            held=np.full((B, N), -1, np.int64),
            res_xy=np.full((B, 2, M), K.SENTINEL, np.float32),
            res_status=np.zeros((B, M), np.int8),
            blocks=np.zeros((B, Kb, 2), np.float32),
            site=np.zeros((B, N, 4), np.float32),
            visited=np.zeros((B, *(team_map_size(config),) * 2), np.uint8),
            reports=np.zeros((B, N, 4), np.float32),
            plan=np.zeros((B, N, 5), np.float32),
            contact_aa=np.zeros((B, N, N), np.bool_),
            contact_ab=np.zeros((B, N, Kb), np.bool_),
            counters=np.zeros((B, len(COUNTERS)), np.int32),
            collected_at=np.full((B, config.n_checkpoints), -1, np.int32),
        )

    def copy(self) -> "WorldState":
        return WorldState(**{f.name: getattr(self, f.name).copy() for f in dataclasses.fields(self)})

    @property
    def res_pos(self) -> np.ndarray:
        """(B, M, 2) writable view of the resources' ground positions."""
        return self.res_xy.transpose(0, 2, 1)

    def counter(self, name: str) -> np.ndarray:
        """(B,) view of one counter column, by name (see COUNTERS)."""
        return self.counters[:, COUNTERS.index(name)]

    @property
    def n_worlds(self) -> int:
        return self.pos.shape[0]


@dataclass
class StepResult:
    """What one step returns for B worlds. Arrays are owned by the world and overwritten by the next step."""

    obs: np.ndarray  # (B, N, D) float32
    rewards: np.ndarray  # (B, N) float32, per agent (eq. 5 + eq. 6)
    terminated: np.ndarray  # (B,) bool: every resource collected
    truncated: np.ndarray  # (B,) bool: max_steps reached
    pickups: np.ndarray  # (B,) int32, this step
    deposits: np.ndarray  # (B,) int32, this step


def kernel_params(config: ForagingConfig) -> np.ndarray:
    """The float32 parameter vector the kernels read (indices in _kernels.P_*)."""
    p = np.zeros(K.N_PARAMS, np.float32)
    p[K.P_DT] = config.dt_s
    p[K.P_DAMP] = config.damping
    p[K.P_INV_MASS] = 1.0 / config.agent_mass_kg
    p[K.P_ACCEL] = config.accel_m_s2
    p[K.P_VMAX] = config.max_speed_m_s
    p[K.P_CF] = config.contact_force
    p[K.P_MARGIN] = config.contact_margin_m
    p[K.P_R_AGENT] = config.agent_radius_m
    p[K.P_R_BLOCK] = config.block_radius_m
    p[K.P_WALL] = config.wall_limit_m
    p[K.P_DEPOSIT] = config.deposit_radius_m
    p[K.P_PICKUP] = config.pickup_radius_m
    p[K.P_SENSE] = config.sensing_radius_m
    p[K.P_R_COLL] = config.r_coll
    p[K.P_R_DIS] = config.r_dis
    p[K.P_R_HOLD] = config.r_hold
    p[K.P_R_DEP] = config.r_dep
    p[K.P_HOLD_MODE] = 1.0 if config.hold_reward == "holding" else 0.0
    p[K.P_SHARE] = 1.0 if config.share_detections else 0.0
    p[K.P_MAX_STEPS] = config.max_steps
    p[K.P_INTERVAL] = config.metrics_interval
    p[K.P_SITE] = 1.0 if config.site_memory else 0.0
    p[K.P_SITE_FORGET] = config.site_forget_m
    p[K.P_SITE_MIN] = config.site_min_richness
    p[K.P_TEAM] = 1.0 if config.team_map else 0.0
    p[K.P_TEAM_CELL] = config.team_map_cell_m
    p[K.P_HALF_SIZE] = config.arena_half_size_m
    p[K.P_RECRUIT] = 1.0 if config.recruitment else 0.0
    p[K.P_RECRUIT_MIN] = config.recruit_min_richness
    p[K.P_RECRUIT_DECAY] = config.recruit_decay_per_step
    p[K.P_RECRUIT_AGE] = recruit_lifetime(config)
    p[K.P_PLAN] = 1.0 if config.search_plan else 0.0
    p[K.P_PLAN_GAP] = config.search_plan_gap_m
    p[K.P_PLAN_HIT] = config.search_plan_hit_m
    p[K.P_PLAN_ROT] = 1.0 if config.search_plan_rotate else 0.0
    p[K.P_R_PLAN] = config.r_plan
    return p


def recruit_lifetime(config: ForagingConfig) -> int:
    """The oldest a report of a rich site is observed, in steps: its strength exp(-decay x age) stays >= 0.05."""
    return int(math.floor(math.log(1 / K.RECRUIT_FLOOR) / config.recruit_decay_per_step + 1e-9))


def team_map_size(config: ForagingConfig) -> int:
    """Cells per side of the team map: the arena in cells of ``team_map_cell_m`` (1 when the map is off)."""
    return int(math.ceil(2 * config.arena_half_size_m / config.team_map_cell_m - 1e-9)) if config.team_map else 1


def reset_worlds(config: ForagingConfig, state: WorldState, layout_seeds, idx=None) -> None:
    """Reset worlds ``idx`` (all when None) in place to fresh layouts drawn from ``layout_seeds`` (one each).
    With ``mid_episode_starts`` some start as if in the middle of a long episode (layouts.mid_episode_starts);
    with ``n_resources_min`` each draws its resource count (layouts.drawn_layouts)."""
    idx = np.arange(state.n_worlds) if idx is None else np.asarray(idx, dtype=np.int64).reshape(-1)
    seeds = np.asarray(layout_seeds, dtype=np.uint64).reshape(-1)
    if seeds.size != idx.size:
        raise ValueError(f"layout_seeds has {seeds.size} entries for {idx.size} worlds")
    res, blocks, counts = drawn_layouts(config, seeds)
    state.pos[idx] = start_positions(config)
    state.vel[idx] = 0.0
    state.held[idx] = -1
    state.res_pos[idx] = res
    state.res_status[idx] = 0
    state.blocks[idx] = blocks
    state.site[idx] = 0.0
    state.reports[idx] = 0.0
    state.visited[idx] = 0
    state.counters[idx] = 0
    if config.n_resources_min > 0:  # a drawn count: the slots past it start empty, as taken resources do
        state.res_status[idx] = np.where(np.arange(config.n_resources)[None] >= counts[:, None], 2, 0)
        state.counters[idx, COUNTERS.index("taken_at_start")] = config.n_resources - counts
    if config.mid_episode_starts > 0:
        chosen, taken, pos = mid_episode_starts(config, seeds, res, blocks)
        for w, world in enumerate(idx):
            if chosen[w]:
                state.pos[world] = pos[w]
                state.res_pos[world][taken[w]] = K.SENTINEL
                state.res_status[world][taken[w]] = 2
                state.counters[world, COUNTERS.index("taken_at_start")] = taken[w].sum()
    if config.team_map:  # where the agents start is where the team has been (the kernels' own cell rule)
        K.mark_visited(kernel_params(config), state.pos, state.visited, idx)
    state.plan[idx] = 0.0
    if config.search_plan:  # every spiral starts at the nest, its first move out consumed
        K.start_plans(kernel_params(config), state.plan, idx)
    state.contact_aa[idx] = False
    state.contact_ab[idx] = False
    state.collected_at[idx] = -1


class ForagingWorld:
    """B worlds of one config with preallocated outputs. ``step`` mutates ``state`` in place.

    ``parallel``: None picks the numba kernel by batch size; True/False forces the parallel/serial kernel.
    """

    def __init__(self, config: ForagingConfig, n_worlds: int = 1, parallel: bool | None = None):
        if isinstance(n_worlds, bool) or not isinstance(n_worlds, (int, np.integer)) or n_worlds < 1:
            raise ValueError(f"n_worlds={n_worlds!r} is not allowed: must be an integer >= 1")
        self.config = config
        self.n_worlds = int(n_worlds)
        self.layout = ObservationLayout.from_config(config)
        self.params = kernel_params(config)
        self.state = WorldState.zeros(config, self.n_worlds)
        use_parallel = self.n_worlds >= PARALLEL_MIN_WORLDS if parallel is None else bool(parallel)
        self._step_kernel = K.step_parallel if use_parallel else K.step_serial
        self._observe_kernel = K.observe_parallel if use_parallel else K.observe_serial
        B, N = self.n_worlds, config.n_agents
        self.obs = np.zeros((B, N, self.layout.dim), np.float32)
        self.rewards = np.zeros((B, N), np.float32)
        self._done = np.zeros((B, 2), np.bool_)
        self._events = np.zeros((B, 2), np.int32)
        self._dmin = np.zeros((B, N), np.float32)
        self._no_discrete = np.zeros((1, 1), np.int64)
        self._no_velocity = np.zeros((1, 1, 2), np.float32)
        self.velocity_actions = config.action_mode == "velocity"

    # --------------------------------------------------------------------------------------------------
    def reset(self, layout_seeds, idx=None) -> np.ndarray:
        """Reset worlds ``idx`` (all when None) from one layout seed each; returns the (B, N, D) obs buffer."""
        reset_worlds(self.config, self.state, layout_seeds, idx)
        self.observe()
        return self.obs

    def observe(self) -> np.ndarray:
        """Recompute the observation of every world from the current state into the obs buffer."""
        s = self.state
        self._observe_kernel(self.params, self.layout.n_resources, self.layout.n_blocks, s.pos, s.vel, s.held,
                             s.res_xy, s.blocks, s.site, s.visited, s.reports, s.plan, s.counters, self.obs,
                             self._dmin)
        return self.obs

    def check_actions(self, actions) -> np.ndarray:
        """Validate and convert a batch of actions: (B, N) ints in [0, 5) or (B, N, 2) finite floats (m/step)."""
        B, N = self.n_worlds, self.config.n_agents
        arr = np.asarray(actions)
        if self.velocity_actions:
            if arr.shape != (B, N, 2):
                raise ActionError(f"action has shape {arr.shape}; velocity actions need shape {(B, N, 2)} "
                                  "(worlds, agents, desired velocity in m/step)")
            if not np.issubdtype(arr.dtype, np.number) or not np.all(np.isfinite(arr)):
                raise ActionError("action contains non-finite or non-numeric values; velocity actions must be "
                                  "finite numbers (m/step)")
            return np.ascontiguousarray(arr, dtype=np.float32)
        if arr.shape != (B, N):
            raise ActionError(f"action has shape {arr.shape}; discrete actions need shape {(B, N)} "
                              f"(worlds, agents) with values in 0..{N_ACTIONS - 1}")
        if not np.issubdtype(arr.dtype, np.integer):
            if np.issubdtype(arr.dtype, np.floating) and np.all(np.isfinite(arr)) and np.all(arr == np.round(arr)):
                arr = arr.astype(np.int64)
            else:
                raise ActionError(f"action has dtype {arr.dtype}; discrete actions must be integers in "
                                  f"0..{N_ACTIONS - 1}")
        if arr.size and (arr.min() < 0 or arr.max() >= N_ACTIONS):
            bad = arr[(arr < 0) | (arr >= N_ACTIONS)].ravel()[0]
            raise ActionError(f"action value {bad} is out of range; discrete actions must be in "
                              f"0..{N_ACTIONS - 1} (no-op, +x, -x, +y, -y)")
        return np.ascontiguousarray(arr, dtype=np.int64)

    def step(self, actions) -> StepResult:
        """Advance every world by one step in place. Finished worlds keep stepping until a view resets them."""
        act = self.check_actions(actions)
        s = self.state
        act_d = self._no_discrete if self.velocity_actions else act
        act_v = act if self.velocity_actions else self._no_velocity
        self._step_kernel(self.params, self.layout.n_resources, self.layout.n_blocks, self.velocity_actions,
                          act_d, act_v, s.pos, s.vel, s.held, s.res_xy, s.res_status, s.blocks, s.site, s.visited,
                          s.reports, s.plan, s.contact_aa, s.contact_ab, s.counters, s.collected_at, self.obs,
                          self.rewards,
                          self._done, self._events)
        return StepResult(self.obs, self.rewards, self._done[:, 0], self._done[:, 1], self._events[:, 0],
                          self._events[:, 1])


def step(config: ForagingConfig, state: WorldState, actions) -> tuple[WorldState, StepResult]:
    """Pure form of one step: returns a new state and fresh outputs; ``state`` is left unchanged."""
    world = ForagingWorld(config, state.n_worlds, parallel=False)
    world.state = state.copy()
    result = world.step(actions)
    return world.state, StepResult(*(np.copy(a) for a in dataclasses.astuple(result)))


def world_info(state: WorldState, b: int, agent_rewards: np.ndarray, interval: int) -> dict:
    """The info dict of world ``b``: per-agent rewards and the foraging metrics (docs/environment.md, Metrics)."""
    c = state.counters[b]
    reached = state.collected_at[b]
    return {
        "agent_rewards": np.array(agent_rewards, dtype=np.float32),
        "collected": int(c[1]),
        "collected_at": {(k + 1) * interval: int(v) for k, v in enumerate(reached) if v >= 0},
        "pickups": int(c[2]),
        "agent_collisions": int(c[3]),
        "block_collisions": int(c[4]),
        "taken_at_start": int(c[5]),
        "step": int(c[0]),
    }
