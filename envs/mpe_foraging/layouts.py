"""Resource and block layouts, after the ARGoS loop-function generator (CPFA-ARGoS, shared by DDSA-ARGoS).

* random: singles, uniform.
* semi_clustered ("power law"): a quarter of the resources in each size class 8x8, 4x4, 2x2, 1x1
  (1, 4, 16 and 64 piles for 256 resources), big piles placed first.
* clustered: 4 piles (8x8 each for 256 resources).

Piles are square grids ``pile_spacing_m`` apart. A pile is redrawn if it leaves the reachable square, comes
within ``pile_clearance_m`` of an item already placed or of a block, or reaches the nest. Blocks (the
obstacles scenario, paper Fig. 7) come in rows of ``blocks_per_row`` in the central region and are placed
before the resources. A layout is a function of its 63-bit seed alone: the generator runs its own
splitmix64 stream inside numba, so resetting 1000 worlds costs microseconds, not a Python loop per pile.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from numba import njit, prange

from .config import ForagingConfig


class LayoutError(RuntimeError):
    """The generator could not place every pile or block within ``placement_tries`` redraws."""


def pile_plan(layout: str, n_resources: int) -> np.ndarray:
    """(n_piles, 2) int array of (side, count) in placement order; count <= side**2 (a partial pile fills
    rows from its anchor). For 256 resources this is exactly the ARGoS split."""
    piles: list[tuple[int, int]] = []
    if layout == "random":
        piles = [(1, 1)] * n_resources
    elif layout == "clustered":
        base, extra = divmod(n_resources, 4)
        for k in range(4):
            count = base + (1 if k < extra else 0)
            if count:
                piles.append((math.ceil(math.sqrt(count)), count))
    elif layout == "semi_clustered":
        quota, extra = divmod(n_resources, 4)
        carry = 0
        for side in (8, 4, 2):
            pool = quota + carry
            full, carry = divmod(pool, side * side)
            piles += [(side, side * side)] * full
        piles += [(1, 1)] * (quota + carry + extra)
    else:  # pragma: no cover - the config validates the name
        raise ValueError(layout)
    return np.asarray(piles, dtype=np.int64).reshape(-1, 2)


@lru_cache(maxsize=64)
def _cached_plan(layout: str, n_resources: int) -> np.ndarray:
    return pile_plan(layout, n_resources)


_MID_EPISODE_STREAM = 0x6D696465  # the mid-episode draw's own stream of a layout seed (never the layout's)
_RESOURCE_COUNT_STREAM = 0x6E726573  # the resource count's own stream of a layout seed


def resource_counts(config: ForagingConfig, seeds) -> np.ndarray:
    """(W,) int64: each world's resource count. ``n_resources``, unless ``n_resources_min`` > 0: then drawn
    uniformly from [n_resources_min, n_resources], a function of the layout seed alone (its own stream)."""
    seeds = np.asarray(seeds, dtype=np.uint64).reshape(-1)
    if config.n_resources_min <= 0:
        return np.full(seeds.size, config.n_resources, np.int64)
    return np.array([np.random.default_rng(np.random.SeedSequence([int(s), _RESOURCE_COUNT_STREAM])).integers(
        config.n_resources_min, config.n_resources + 1) for s in seeds], dtype=np.int64)


def drawn_layouts(config: ForagingConfig, seeds) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``generate_layouts`` with each world's resource count (``resource_counts``): (resources, blocks, counts).
    A world of k < n_resources resources has the layout made for k (its pile plan, e.g. 48's for 48) in its first
    k slots and SENTINEL-far positions in the rest; its blocks are those of the full layout (placed first, from
    the same stream, so the same)."""
    from ._kernels import SENTINEL

    seeds = np.asarray(seeds, dtype=np.uint64).reshape(-1)
    res, blocks = generate_layouts(config, seeds)
    counts = resource_counts(config, seeds)
    for k in np.unique(counts[counts < config.n_resources]):
        rows = np.flatnonzero(counts == k)
        res[rows] = SENTINEL
        res[rows, :k] = generate_layouts(config.replace(n_resources=int(k), n_resources_min=0), seeds[rows])[0]
    return res, blocks, counts


def mid_episode_starts(config: ForagingConfig, seeds, res: np.ndarray, blocks: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Which of the worlds of ``seeds`` start as if in the middle of a long episode (``mid_episode_starts``),
    and how: (chosen (W,) bool, taken (W, M) bool, positions (W, N, 2) float32).

    A chosen world has a fraction drawn uniformly from [0, ``mid_episode_max_taken``] of its resources already
    taken, the nearest to the nest first (ties by index), and its robots stand, empty, at positions drawn
    uniformly in the arena, clear of each other and of the blocks. Each draw is a function of its layout seed
    alone (its own stream, so the layout is the same as without it)."""
    seeds = np.asarray(seeds, dtype=np.uint64).reshape(-1)
    W, N, M = seeds.size, config.n_agents, config.n_resources
    chosen = np.zeros(W, bool)
    taken = np.zeros((W, M), bool)
    pos = np.zeros((W, N, 2), np.float32)
    if config.mid_episode_starts <= 0:
        return chosen, taken, pos
    lim = config.wall_limit_m
    gap_aa = 2 * config.agent_radius_m + config.contact_margin_m
    gap_ab = config.agent_radius_m + config.block_radius_m + config.contact_margin_m
    for w, seed in enumerate(seeds):
        rng = np.random.default_rng(np.random.SeedSequence([int(seed), _MID_EPISODE_STREAM]))
        if rng.random() >= config.mid_episode_starts:
            continue
        chosen[w] = True
        k = int(rng.uniform(0.0, config.mid_episode_max_taken) * M)
        d2 = np.sum(res[w].astype(np.float64) ** 2, axis=1)
        taken[w, np.lexsort((np.arange(M), d2))[:k]] = True
        for i in range(N):
            for _ in range(config.placement_tries):
                xy = rng.uniform(-lim, lim, 2)
                if (np.all(np.sum((pos[w, :i] - xy) ** 2, axis=1) >= gap_aa ** 2)
                        and np.all(np.sum((blocks[w] - xy) ** 2, axis=1) >= gap_ab ** 2)):
                    pos[w, i] = xy
                    break
            else:
                raise LayoutError(f"could not place agent {i} of a mid-episode start within placement_tries="
                                  f"{config.placement_tries} draws; use fewer agents or blocks or a larger arena")
    return chosen, taken, pos


def start_positions(config: ForagingConfig) -> np.ndarray:
    """(n_agents, 2) float32: agents evenly spread on a ring just outside the deposit boundary, agent 0 on +x."""
    angles = 2 * np.pi * np.arange(config.n_agents) / config.n_agents
    ring = config.start_radius_m
    return np.stack([ring * np.cos(angles), ring * np.sin(angles)], axis=1).astype(np.float32)


# --------------------------------------------------------------------------------------------------------
# numba generator

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_S30, _S27, _S31, _S11 = np.uint64(30), np.uint64(27), np.uint64(31), np.uint64(11)
_INV53 = 1.0 / 9007199254740992.0


@njit(inline="always", cache=True)
def _uniform(rng, lo, hi):
    """splitmix64 step on rng[0]; returns a float64 uniform in [lo, hi)."""
    rng[0] += _GOLDEN
    z = rng[0]
    z = (z ^ (z >> _S30)) * _MIX1
    z = (z ^ (z >> _S27)) * _MIX2
    z = z ^ (z >> _S31)
    return lo + (hi - lo) * (float(z >> _S11) * _INV53)


@njit(cache=True)
def _generate_one(seed, plan, n_blocks, geo, res_out, block_out):
    """Fill res_out (M, 2) and block_out (K, 2) for one world. Returns 0, or 1 / 2 when resources / blocks
    could not be placed. geo = float64 geometry (see generate_layouts)."""
    limit, spacing, clearance, nest_keep, block_r = geo[0], geo[1], geo[2], geo[3], geo[4]
    per_row, block_gap, region, keepout, block_sep = int(geo[5]), geo[6], geo[7], geo[8], geo[9]
    tries = int(geo[10])
    rng = np.empty(1, np.uint64)
    rng[0] = np.uint64(seed)
    # blocks: rows of per_row blocks, horizontal or vertical, centre inside the central region
    step = 2.0 * block_r + block_gap
    placed_b = 0
    while placed_b < n_blocks:
        in_row = min(per_row, n_blocks - placed_b)
        ok = False
        for _ in range(tries):
            cx = _uniform(rng, -region, region)
            cy = _uniform(rng, -region, region)
            vertical = _uniform(rng, 0.0, 1.0) < 0.5
            ok = True
            for k in range(in_row):
                off = (k - 0.5 * (in_row - 1)) * step
                bx = cx + (0.0 if vertical else off)
                by = cy + (off if vertical else 0.0)
                if abs(bx) > region or abs(by) > region or bx * bx + by * by < keepout * keepout:
                    ok = False
                    break
                for j in range(placed_b):
                    dx = bx - block_out[j, 0]
                    dy = by - block_out[j, 1]
                    if dx * dx + dy * dy < block_sep * block_sep:
                        ok = False
                        break
                if not ok:
                    break
            if ok:
                for k in range(in_row):
                    off = (k - 0.5 * (in_row - 1)) * step
                    block_out[placed_b + k, 0] = cx + (0.0 if vertical else off)
                    block_out[placed_b + k, 1] = cy + (off if vertical else 0.0)
                break
        if not ok:
            return 2
        placed_b += in_row
    # resource piles, in plan order (largest first)
    block_keep = block_r + clearance
    placed = 0
    for p in range(plan.shape[0]):
        side = plan[p, 0]
        count = plan[p, 1]
        span = (side - 1) * spacing
        ok = False
        for _ in range(tries):
            ax = _uniform(rng, -limit, limit - span)
            ay = _uniform(rng, -limit, limit - span)
            ok = True
            for k in range(count):
                x = ax + (k % side) * spacing
                y = ay + (k // side) * spacing
                if x * x + y * y < nest_keep * nest_keep:
                    ok = False
                    break
                for j in range(placed):
                    dx = x - res_out[j, 0]
                    dy = y - res_out[j, 1]
                    if dx * dx + dy * dy < clearance * clearance:
                        ok = False
                        break
                if not ok:
                    break
                for j in range(n_blocks):
                    dx = x - block_out[j, 0]
                    dy = y - block_out[j, 1]
                    if dx * dx + dy * dy < block_keep * block_keep:
                        ok = False
                        break
                if not ok:
                    break
            if ok:
                for k in range(count):
                    res_out[placed + k, 0] = ax + (k % side) * spacing
                    res_out[placed + k, 1] = ay + (k // side) * spacing
                placed += count
                break
        if not ok:
            return 1
    return 0


@njit(parallel=True, cache=True)
def _generate_many(seeds, plan, n_blocks, geo, res_out, block_out, status):
    for w in prange(seeds.shape[0]):
        status[w] = _generate_one(seeds[w], plan, n_blocks, geo, res_out[w], block_out[w])


def _geometry(config: ForagingConfig) -> np.ndarray:
    return np.array([
        config.placement_limit_m,
        config.pile_spacing_m,
        config.pile_clearance_m,
        config.nest_radius_m + config.resource_radius_m,  # a pile "reaches the nest"
        config.block_radius_m,
        config.blocks_per_row,
        config.block_gap_m,
        config.block_region_half_m,
        config.block_keepout_m,
        2 * config.block_radius_m + 4 * config.agent_radius_m,  # rows leave a two-agent-wide passage
        config.placement_tries,
    ], dtype=np.float64)


def generate_layouts(config: ForagingConfig, seeds) -> tuple[np.ndarray, np.ndarray]:
    """Layouts for a batch of seeds: resources (len(seeds), n_resources, 2) and blocks (len(seeds), n_blocks, 2),
    float32 metres. Raises LayoutError when the config leaves too little room."""
    seeds = np.asarray(seeds, dtype=np.uint64).reshape(-1)
    res = np.zeros((seeds.size, config.n_resources, 2), np.float64)
    blocks = np.zeros((seeds.size, config.n_blocks, 2), np.float64)
    status = np.zeros(seeds.size, np.int64)
    plan = _cached_plan(config.layout, config.n_resources)
    _generate_many(seeds, plan, config.n_blocks, _geometry(config), res, blocks, status)
    if status.any():
        what = "resources" if (status == 1).any() else "blocks"
        raise LayoutError(
            f"could not place the {what} of layout {config.layout!r} (n_resources={config.n_resources}, "
            f"n_blocks={config.n_blocks}) within placement_tries={config.placement_tries} redraws; "
            "use fewer or smaller piles, fewer blocks or a larger arena"
        )
    return res.astype(np.float32), blocks.astype(np.float32)
