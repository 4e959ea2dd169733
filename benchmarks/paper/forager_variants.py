"""What else the plan-following forager could do with what its robots observe: variants on the validation worlds.

    python benchmarks/paper/forager_variants.py [--episodes 30]

Issue 16 asks for 170 by step 1000 on the semi-clustered test worlds. The best script so far, the lookahead forager
with the search plan and site return (maac_sb3.scripted.Lookahead in a world with ``search_plan``, ``site_memory``
and ``site_forget_m`` 0.3; benchmarks/paper/forager_bounds.py), collects 168.5 there (177.2 with the plan that
forager_bounds.py chooses for it; the variants here keep the world's plan), and MAAC cloned from a
forager holds its level without adding to it (docs/results.md §6). So a learned forager at 170 needs a better
forager to learn from, or a policy that finds what the script misses. This tries, on the validation worlds only
(semi-clustered, seeds 20000 onwards; the test worlds choose nothing), one change at a time to that forager:

* **deeper steering**: each of the four first moves followed by greedy one-step-lookahead moves for ``H`` steps in
  all, the move that arrives soonest taken (the omniscient forager of forager_bounds.py too, which knows where every
  resource is, so steering is all that differs);
* **site return's threshold**: the least number of other resources sensed at a pick-up that sends a robot back
  (3 by default); and the world keeping only such sites (world option ``site_min_richness``), which should change
  no move;
* **nest-weighted choice**: among the sensed resources, the one with the least distance from the robot plus ``w``
  times its distance from the nest, instead of the nearest;
* **following recruitment** (world option ``recruitment``): a robot that would head for its waypoint takes the
  nearest rich site a teammate reported as its target, when the report's strength is at least a threshold (fresh
  reports only at 0.95) and it lies within ``d`` m, and keeps it (the script remembers it) until it picks a resource
  up or reaches the site and senses nothing there; a site it found empty it does not take again (the world keeps a
  report until it fades);
* **a memory of sightings** (kept by the script, as a recurrent actor could): a robot carrying a resource home
  remembers the sensed resource nearest the nest on its way when it senses at least ``k`` at once, keeps the one
  nearest the nest, heads there after the deposit in its waypoint's place (or before its site too), and forgets it
  when it finds nothing there;
* **pooled detections**, used greedily (it reads the world's state, which no observation carries): a robot that
  would head for its waypoint takes the nearest resource within ``d`` m that any teammate senses and no other robot
  is heading for.

Writes benchmarks/results/paper/forager_variants.{md,csv}.
"""

from __future__ import annotations

from functools import partial

import numpy as np

from benchmarks.paper import common as C
from benchmarks.paper.forager_bounds import Omniscient
from maac_sb3.scripted.reactive import (RESOURCE, SITE, WAYPOINT, Lookahead, goal_zone, lookahead_moves,
                                        next_velocity, shortfall)

ENV_ID = C.LAYOUT_IDS["semi-clustered"]
WORLD = dict(max_steps=C.MAX_STEPS, search_plan=True, site_memory=True, site_forget_m=0.3)  # forager_bounds' choice


def rollout_moves(config, goal, kind, after, vel, horizon: int):
    """Per robot, the first move (1-4) that, followed by ``lookahead_moves`` for ``horizon`` steps in all, reaches
    the goal's zone soonest (ties towards ``after`` at arrival); where none arrives, the one that ends nearest."""
    zone = goal_zone(config, kind)
    goal, after, vel = (np.asarray(a, np.float64) for a in (goal, after, vel))
    best = arg = None
    for a in range(1, 5):
        g, af, v = goal, after, vel
        arrived = np.full(kind.shape, np.inf)
        left = np.zeros(kind.shape)
        for h in range(horizon):
            move = np.full(kind.shape, a) if h == 0 else lookahead_moves(config, g, kind, af, v)
            v = next_velocity(config, v, move)
            step = v * config.dt_s
            new = (shortfall(config, g, kind, zone, step) == 0) & ~np.isfinite(arrived)
            left = np.where(new, np.linalg.norm(af - step, axis=-1), left)
            arrived = np.where(new, h, arrived)
            g, af = g - step, af - step
        rest = np.maximum(np.linalg.norm(g, axis=-1) - zone, 0.0) / (config.max_speed_m_s * config.dt_s)
        cost = np.where(np.isfinite(arrived), arrived + 0.01 * left, horizon + rest)
        if best is None:
            best, arg = cost, np.full(cost.shape, a)
        else:
            arg = np.where(cost < best - 1e-9, a, arg)
            best = np.minimum(cost, best)
    return arg


class Variant(Lookahead):
    """The lookahead forager with one of the changes of the module docstring (the defaults change nothing)."""

    def __init__(self, config, horizon=1, site_min_richness=3, nest_weight=0.0, recruit=None, pooled_m=None,
                 sightings=None, venv=None):
        super().__init__(config=config, site_min_richness=site_min_richness)
        self.horizon, self.nest_weight, self.recruit, self.pooled_m, self.venv = (horizon, nest_weight, recruit,
                                                                                 pooled_m, venv)
        self.sightings = sightings  # (before the site too, least sensed at once)
        self.memory = self.target = None  # (B, N, 3): x, y, held; the sighting, and the recruited site (with the
        self.emptied = None  # (B, N, 2): the last recruited site found empty)

    def _reset(self, shape, episode_start):
        if self.memory is None or self.memory.shape[:2] != shape:
            self.memory, self.target = np.zeros(shape + (3,)), np.zeros(shape + (3,))
            self.emptied = np.full(shape + (2,), np.inf)
        elif episode_start is not None:
            start = np.asarray(episode_start, bool)
            self.memory[start], self.target[start], self.emptied[start] = 0.0, 0.0, np.inf

    def goals(self, obs):
        goal, kind, after = super().goals(obs)
        L = self.layout
        if self.nest_weight:
            sensed = L.sensed_resources(obs)
            to_nest = np.hypot(sensed[..., 0] + obs[..., None, 0], sensed[..., 1] + obs[..., None, 1])
            cost = np.where(sensed[..., 2] > 0, np.hypot(sensed[..., 0], sensed[..., 1]) + self.nest_weight * to_nest,
                            np.inf)
            pick = np.take_along_axis(sensed[..., :2], np.argmin(cost, -1)[..., None, None], -2)[..., 0, :]
            goal = np.where((kind == RESOURCE)[..., None], pick, goal)
        if self.recruit is not None:
            goal, kind = self._recruited(obs, goal, kind)
        if self.pooled_m is not None:
            self._pool(goal, kind)
        if self.sightings is not None:
            goal, kind, after = self._sighted(obs, goal, kind, after)
        return goal, kind, after

    def _recruited(self, obs, goal, kind):
        L = self.layout
        strength, within = self.recruit
        pos = obs[..., :2].astype(np.float64)
        rec = obs[..., L.recruit].astype(np.float64)
        tgt = self.target
        holding = obs[..., L.own_holding] > 0.5
        sensing = L.sensed_resources(obs)[..., 0, 2] > 0
        site = pos + rec[..., :2]
        fresh = np.hypot(*(site - self.emptied).transpose(2, 0, 1)) > self.config.site_forget_m
        take = ((kind == WAYPOINT) & (tgt[..., 2] < 0.5) & (rec[..., 2] > 0.5) & (rec[..., 3] >= strength)
                & (np.hypot(rec[..., 0], rec[..., 1]) < within) & fresh)
        tgt[..., :2] = np.where(take[..., None], site, tgt[..., :2])
        tgt[..., 2] = np.where(take | (tgt[..., 2] > 0.5), 1.0, 0.0)
        offset = tgt[..., :2] - pos
        empty = (tgt[..., 2] > 0.5) & ~holding & ~sensing & (np.hypot(offset[..., 0], offset[..., 1])
                                                             < self.config.site_forget_m)
        self.emptied = np.where(empty[..., None], tgt[..., :2], self.emptied)
        tgt[..., 2] = np.where(empty | holding, 0.0, tgt[..., 2])
        use = (tgt[..., 2] > 0.5) & (kind == WAYPOINT)
        return np.where(use[..., None], offset, goal), np.where(use, SITE, kind)

    def _sighted(self, obs, goal, kind, after):
        L = self.layout
        first, least = self.sightings
        pos = obs[..., :2].astype(np.float64)
        mem = self.memory
        sensed = L.sensed_resources(obs)
        holding = obs[..., L.own_holding] > 0.5
        seen = sensed[..., 2] > 0
        at = pos[..., None, :] + sensed[..., :2]
        to_nest = np.where(seen, np.hypot(at[..., 0], at[..., 1]), np.inf)
        k = np.argmin(to_nest, -1)
        spot = np.take_along_axis(at, k[..., None, None], -2)[..., 0, :]
        nearer = np.take_along_axis(to_nest, k[..., None], -1)[..., 0] < np.hypot(mem[..., 0], mem[..., 1])
        new = holding & (seen.sum(-1) >= least) & ((mem[..., 2] < 0.5) | nearer)
        mem[..., :2] = np.where(new[..., None], spot, mem[..., :2])
        mem[..., 2] = np.where(new, 1.0, mem[..., 2])
        offset = mem[..., :2] - pos
        there = np.hypot(offset[..., 0], offset[..., 1]) < self.config.site_forget_m
        mem[..., 2] = np.where(~holding & ~seen.any(-1) & there, 0.0, mem[..., 2])
        known = mem[..., 2] > 0.5
        use = known & ((kind == WAYPOINT) | ((kind == SITE) & first))
        heads_on = holding & known & (first | (after == obs[..., L.plan]).all(-1))  # after the deposit
        return (np.where(use[..., None], offset, goal), np.where(use, SITE, kind),
                np.where(heads_on[..., None], offset, after))

    def _pool(self, goal, kind):
        st = self.venv.world.state
        radius = self.config.sensing_radius_m
        for b in range(st.pos.shape[0]):
            ground = st.res_pos[b][st.res_status[b] == 0]
            if not ground.size:
                continue
            offset = ground[None] - st.pos[b][:, None]
            d = np.hypot(offset[..., 0], offset[..., 1])  # (N, ground)
            free = (d < radius).any(0)
            for i in np.flatnonzero(kind[b] == RESOURCE):  # what the sensing robots head for is taken
                free[np.argmin(np.where(free, d[i], np.inf))] = False
            for i in np.flatnonzero(kind[b] == WAYPOINT):
                dist = np.where(free & (d[i] < self.pooled_m), d[i], np.inf)
                k = int(np.argmin(dist))
                if np.isfinite(dist[k]):
                    free[k] = False
                    goal[b, i], kind[b, i] = offset[i, k], RESOURCE

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        self._reset(obs.shape[:2], episode_start)
        if self.horizon == 1:
            return super().predict(obs, state)
        goal, kind, after = self.goals(obs)
        return rollout_moves(self.config, goal, kind, after, obs[..., self.layout.own_vel], self.horizon), state


# (group, label, world options beyond WORLD, the forager's options; "omniscient": the forager_bounds one)
VARIANTS = [
    ("baseline", "lookahead + plan + site return (forager_bounds' best)", {}, {}),
    *(("deeper steering", f"{h}-step rollout steering", {}, dict(horizon=h)) for h in (2, 3, 6)),
    ("deeper steering", "omniscient, one-step lookahead", {}, dict(omniscient=1)),
    ("deeper steering", "omniscient, 4-step rollout steering", {}, dict(omniscient=4)),
    *(("site return", f"back to a site with at least {k} other{'s' if k > 1 else ''} sensed", {},
       dict(site_min_richness=k)) for k in (1, 2, 5, 8)),
    ("site return", "the world keeps only sites with at least 3 others sensed (site_min_richness 3)",
     dict(site_min_richness=3), {}),
    *(("nest-weighted choice", f"nearest by distance + {w} x distance to the nest", {}, dict(nest_weight=w))
      for w in (0.5, 1.0)),
    *(("recruitment", f"reports of strength >= {s} within {d} m", dict(recruitment=True), dict(recruit=(s, d)))
      for s in (0.95, 0.85, 0.7, 0.5) for d in (2.0, 99.0)),
    *(("memory of sightings", f"at least {k} sensed at once, {'before' if first else 'after'} the site",
       {}, dict(sightings=(first, k))) for first in (False, True) for k in (1, 3)),
    *(("pooled detections", f"any teammate's detection within {d} m (greedy)", {}, dict(pooled_m=d))
      for d in (1.5, 3.0, 99.0)),
]


def measure(world: dict, options: dict, seeds) -> dict:
    from maac_sb3.common.evaluation import run_episodes
    from maac_sb3.common.vec_env import ForagingVecEnv
    from mpe_foraging.lookup import config_for

    config = config_for(ENV_ID, **WORLD, **world)
    venv = ForagingVecEnv(len(seeds), config=config)
    options = dict(options)
    horizon = options.pop("omniscient", None)
    if horizon:
        model = Omniscient(venv, lookahead=True, steer=lookahead_moves if horizon == 1 else
                           partial(rollout_moves, horizon=horizon))
    else:
        model = Variant(config, venv=venv, **options)
    res = run_episodes(model, seeds, env=venv, config=config)
    return {"collected": res.collected_at[:, -1], "agent_collisions": res.agent_collisions}


def run(episodes: int = 30) -> str:
    from maac_sb3.common.machine import machine_line
    from maac_sb3.common.seeds import validation_seeds

    seeds = validation_seeds(episodes)
    cells = [(group, label, measure(world, options, seeds)) for group, label, world, options in VARIANTS]
    base = float(np.mean(cells[0][2]["collected"]))
    C.write_csv(C.RESULTS / "forager_variants.csv", [
        {"group": g, "variant": label, "collected": float(np.mean(v["collected"])),
         "paired_change": float(np.mean(v["collected"] - cells[0][2]["collected"])),
         "agent_collisions": float(np.mean(v["agent_collisions"]))} for g, label, v in cells])
    lines = [f"`python benchmarks/paper/forager_variants.py --episodes {episodes}` on {machine_line()}.", "",
             f"{episodes} validation worlds of {ENV_ID} (seeds {seeds[0]}..{seeds[-1]}; the test worlds choose "
             f"nothing), 1000-step episodes. Collected by step {C.MAX_STEPS} (mean ± 95 % CI over worlds), the paired "
             "change against the baseline on the same worlds (mean ± 95 % CI), agent collisions per episode.", "",
             "| change | variant | collected | paired change | agent collisions |", "|---|---|---:|---:|---:|"]
    for group, label, v in cells:
        diff = v["collected"] - cells[0][2]["collected"]
        change = "–" if group == "baseline" else C.pm(diff)
        lines.append(f"| {group} | {label} | {C.pm(v['collected'])} | {change} | "
                     f"{np.mean(v['agent_collisions']):.1f} |")
    own = [c for c in cells[1:] if "omniscient" not in c[1] and c[0] != "pooled detections"]  # observation only
    best = max(own, key=lambda c: np.mean(c[2]["collected"]))
    lines += ["", f"Baseline {base:.1f}; the best variant a robot could run from its observation: {best[1]} "
              f"({np.mean(best[2]['collected']):.1f})."]
    return C.write_md(C.RESULTS / "forager_variants.md", "Variants of the plan-following forager (validation "
                      "worlds)", lines)


if __name__ == "__main__":
    C.cli(run, __doc__)
