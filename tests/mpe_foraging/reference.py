"""A plain-numpy re-implementation of one step of the world, written from core.py's documented rules and
independent of the numba kernels. Slow (a Python loop over worlds); used to pin the kernels in lockstep."""

from __future__ import annotations

import numpy as np

from maac_sb3.scripted.ddsa import LEG_DIRECTIONS, leg_length
from mpe_foraging.config import SITE_RICHNESS_CAP
from mpe_foraging.config import ForagingConfig
from mpe_foraging.core import WorldState

DIRS = np.array([[0, 0], [1, 0], [-1, 0], [0, 1], [0, -1]], dtype=np.float64)
SENTINEL = 1.0e4


def softplus_k(x, k):
    return k * np.logaddexp(0.0, x / k)


def move_past_blocks(x, d, v, blocks, reach, skin=1e-5):
    """Straight move until the first block contact, then slide along the tangent (up to 3 contacts)."""
    x, d, v = x.copy(), d.copy(), v.copy()
    for it in range(3):
        best_t, best_b = 1.0, -1
        for b, c in enumerate(blocks):
            f = x - c
            cc = f @ f - reach ** 2
            if cc < 0:
                best_t, best_b = 0.0, b
                break
            bb = f @ d
            a = d @ d
            if bb < 0 and a > 1e-12 and bb * bb - a * cc >= 0:
                t = (-bb - np.sqrt(bb * bb - a * cc)) / a
                if t < best_t:
                    best_t, best_b = max(t, 0.0), b
        if best_b < 0:
            return x + d, v
        h = x + best_t * d - blocks[best_b]
        n = h / np.linalg.norm(h) if np.linalg.norm(h) > 1e-12 else np.array([1.0, 0.0])
        x = blocks[best_b] + n * (reach + skin)
        rest = (1 - best_t) * d
        rest = rest - min(rest @ n, 0.0) * n
        v = v - min(v @ n, 0.0) * n
        d = rest if it < 2 else np.zeros(2)
    return x, v


def map_cell(cfg: ForagingConfig, xy) -> np.ndarray:
    """The team map cell (column, row) of positions ``xy`` (..., 2): cells of team_map_cell_m from -half."""
    G = int(np.ceil(2 * cfg.arena_half_size_m / cfg.team_map_cell_m - 1e-9))
    return np.clip(np.floor((np.asarray(xy) + cfg.arena_half_size_m) / cfg.team_map_cell_m).astype(int), 0, G - 1)


def team_fractions(cfg: ForagingConfig, visited, xy) -> list[float]:
    """The visited fraction of the 8 blocks of 3 x 3 cells around the cell of ``xy``, south-west to north-east."""
    G = visited.shape[0]
    cx, cy = map_cell(cfg, xy)
    out = []
    for by in (-1, 0, 1):
        for bx in (-1, 0, 1):
            if bx == by == 0:
                continue
            cells = [(cx + 3 * bx + u, cy + 3 * by + v) for u in (-1, 0, 1) for v in (-1, 0, 1)]
            inside = [(gx, gy) for gx, gy in cells if 0 <= gx < G and 0 <= gy < G]
            out.append(np.mean([visited[gx, gy] for gx, gy in inside]) if inside else 1.0)
    return out


def recruit_entries(cfg: ForagingConfig, reports, now, xy) -> list[float]:
    """(dx, dy, 1, strength) of the nearest report of a rich site whose strength exp(-decay x age) is >= 0.05
    (ties: the lower reporting agent), or zeros."""
    alive = [j for j in range(len(reports)) if reports[j, 2] > 0.5
             and np.exp(-cfg.recruit_decay_per_step * (now - reports[j, 3])) >= 0.05 - 1e-12]
    if not alive:
        return [0.0] * 4
    j = min(alive, key=lambda j: (np.sum((reports[j, :2] - xy) ** 2), j))
    strength = np.exp(-cfg.recruit_decay_per_step * (now - reports[j, 3]))
    return [reports[j, 0] - xy[0], reports[j, 1] - xy[1], 1.0, strength]


def plan_move(cfg: ForagingConfig, plan, i) -> None:
    """Consume agent i's next search-plan move in place (plan[i] = x, y, circuit, leg, moves done): DDSA's spiral
    for robot i + 1 of n_agents, at track spacing search_plan_gap_m; with search_plan_rotate its legs turned
    clockwise by i quarter turns (N, E, S, W: one step on in that order per turn)."""
    circuit, leg, done = (int(v) for v in plan[i, 2:])
    plan[i, :2] += cfg.search_plan_gap_m * LEG_DIRECTIONS[(leg + i * cfg.search_plan_rotate) % 4]
    done += 1
    if done >= int(leg_length(i + 1, cfg.n_agents, circuit, leg)):
        done, leg = 0, leg + 1
        if leg == 4:
            leg, circuit = 0, circuit + 1
    plan[i, 2:] = circuit, leg, done


def follow_plan(cfg: ForagingConfig, plan, i, xy) -> int:
    """Pass every waypoint of agent i within the hit radius of ``xy``; one out of reach becomes ``xy``. Returns
    how many new waypoints within reach it gave (the waypoints reached, rewarded with r_plan)."""
    reached = 0
    while np.linalg.norm(plan[i, :2] - xy) < cfg.search_plan_hit_m:
        plan_move(cfg, plan, i)
        if np.any(np.abs(plan[i, :2]) > cfg.wall_limit_m):
            plan[i, :2] = xy
        else:
            reached += 1
    return reached


def observe(cfg: ForagingConfig, pos, vel, held, res_pos, blocks, site=None, visited=None, reports=None, now=0,
            plan=None):
    """(N, D) observation and (N,) distance to the nearest ground resource (nan when none) of one world;
    ``site`` (N, 4): the agents' last pick-up sites (x, y, known, richness), observed with site_memory;
    ``visited`` (G, G): the team map, observed with team_map; ``reports`` (N, 4): the agents' reports of rich
    sites (x, y, made, step), observed with recruitment at step ``now``; ``plan`` (N, 5): the agents' search plans
    (waypoint x, y, circuit, leg, moves), observed with search_plan."""
    N = cfg.n_agents
    rows = []
    ground = res_pos[:, 0] < SENTINEL / 2
    if cfg.share_detections:
        d_all = np.linalg.norm(res_pos[None, :, :] - pos[:, None, :], axis=-1)
        sensed_by_any = (d_all < cfg.sensing_radius_m).any(axis=0) & ground
    nearest = np.full(N, np.nan)
    for i in range(N):
        own = [pos[i, 0], pos[i, 1], vel[i, 0], vel[i, 1], float(held[i] >= 0)]
        others = [j for j in range(N) if j != i]
        d_o = [np.sum((pos[j] - pos[i]) ** 2) for j in others]
        order = sorted(range(len(others)), key=lambda k: (d_o[k], others[k]))
        agents = []
        for k in order:
            j = others[k]
            agents += [pos[j, 0] - pos[i, 0], pos[j, 1] - pos[i, 1], float(held[j] >= 0)]
        rel = res_pos - pos[i]
        d2 = np.sum(rel ** 2, axis=1)
        if ground.any():
            nearest[i] = np.sqrt(d2[ground].min())
        visible = sensed_by_any if cfg.share_detections else (d2 < cfg.sensing_radius_m ** 2) & ground
        idx = np.flatnonzero(visible)
        idx = idx[np.lexsort((idx, d2[idx]))][: cfg.n_observed_resources]
        resources = np.zeros((cfg.n_observed_resources, 3))
        resources[: idx.size, :2] = rel[idx]
        resources[: idx.size, 2] = 1.0
        blk = np.zeros((cfg.n_observed_blocks, 3))
        if blocks.shape[0] and cfg.n_observed_blocks:
            relb = blocks - pos[i]
            db = np.sum(relb ** 2, axis=1)
            bidx = np.flatnonzero(db <= (cfg.sensing_radius_m + cfg.block_radius_m) ** 2)
            bidx = bidx[np.lexsort((bidx, db[bidx]))][: cfg.n_observed_blocks]
            blk[: bidx.size, :2] = relb[bidx]
            blk[: bidx.size, 2] = 1.0
        mem = []
        if cfg.site_memory:
            known = site is not None and site[i, 2] > 0.5
            mem = [site[i, 0] - pos[i, 0], site[i, 1] - pos[i, 1], 1.0, site[i, 3]] if known else [0.0] * 4
        team = team_fractions(cfg, visited, pos[i]) if cfg.team_map else []
        recruit = recruit_entries(cfg, reports, now, pos[i]) if cfg.recruitment else []
        waypoint = list(plan[i, :2] - pos[i]) if cfg.search_plan else []
        rows.append(np.concatenate([own, agents, resources.ravel(), blk.ravel(), mem, team, recruit, waypoint]))
    return np.array(rows), nearest


def reference_step(cfg: ForagingConfig, state: WorldState, actions):
    """Step a copy of ``state``; returns (new_state, obs, rewards, terminated, truncated, pickups, deposits)."""
    s = state.copy()
    B, N = s.pos.shape[:2]
    M, Kb = cfg.n_resources, cfg.n_blocks
    dt, keep, vmax = cfg.dt_s, 1.0 - cfg.damping, cfg.max_speed_m_s
    obs_all, rew_all = [], []
    term_all, trunc_all, picks_all, deps_all = [], [], [], []
    for b in range(B):
        pos = s.pos[b].astype(np.float64)
        vel = s.vel[b].astype(np.float64)
        blocks = s.blocks[b].astype(np.float64)
        # forces
        if cfg.action_mode == "velocity":
            v_des = np.asarray(actions[b], dtype=np.float64) / dt
            sp = np.linalg.norm(v_des, axis=1, keepdims=True)
            v_des = np.where(sp > vmax, v_des * vmax / np.maximum(sp, 1e-12), v_des)
            acc = (v_des - keep * vel) / dt
            an = np.linalg.norm(acc, axis=1, keepdims=True)
            acc = np.where(an > cfg.accel_m_s2, acc * cfg.accel_m_s2 / np.maximum(an, 1e-12), acc)
            force = acc * cfg.agent_mass_kg
        else:
            force = DIRS[np.asarray(actions[b])] * cfg.accel_m_s2 * cfg.agent_mass_kg
        k = cfg.contact_margin_m
        for i in range(N):
            for j in range(i + 1, N):
                d = pos[i] - pos[j]
                dist = np.linalg.norm(d)
                f = cfg.contact_force * softplus_k(-(dist - 2 * cfg.agent_radius_m), k) * d / max(dist, 1e-12)
                force[i] += f
                force[j] -= f
            for q in range(Kb):
                d = pos[i] - blocks[q]
                dist = np.linalg.norm(d)
                force[i] += cfg.contact_force * softplus_k(-(dist - cfg.agent_radius_m - cfg.block_radius_m), k) \
                    * d / max(dist, 1e-12)
        # integrate
        vel = keep * vel + force / cfg.agent_mass_kg * dt
        sp = np.linalg.norm(vel, axis=1, keepdims=True)
        vel = np.where(sp > vmax, vel * vmax / np.maximum(sp, 1e-12), vel)
        old = pos.copy()
        pos = pos + vel * dt
        r_ab = cfg.agent_radius_m + cfg.block_radius_m
        for i in range(N):
            pos[i], vel[i] = move_past_blocks(old[i], pos[i] - old[i], vel[i], blocks, r_ab)
        lim = cfg.wall_limit_m
        for ax in range(2):
            hi, lo = pos[:, ax] > lim, pos[:, ax] < -lim
            pos[hi, ax], pos[lo, ax] = lim, -lim
            vel[hi, ax] = np.minimum(vel[hi, ax], 0)
            vel[lo, ax] = np.maximum(vel[lo, ax], 0)
        if cfg.team_map:  # every agent marks the cell it has moved to
            cells = map_cell(cfg, pos)
            s.visited[b, cells[:, 0], cells[:, 1]] = 1
        plan = s.plan[b].astype(np.float64)
        held0 = s.held[b].copy()
        plan_gain = np.zeros(N)
        if cfg.search_plan:  # every agent passes the waypoints it has reached; an empty one is rewarded for them
            for i in range(N):
                plan_gain[i] = follow_plan(cfg, plan, i, pos[i]) * (held0[i] < 0)
        s.plan[b] = plan
        # deposit then pick-up, on the holding state at the start of the step
        res = s.res_pos[b].astype(np.float64)
        n_dep = n_pick = 0
        for i in range(N):
            if held0[i] >= 0 and np.linalg.norm(pos[i]) < cfg.deposit_radius_m:
                s.res_status[b, held0[i]] = 2
                s.held[b, i] = -1
                n_dep += 1
                if cfg.recruitment and s.site[b, i, 3] >= cfg.recruit_min_richness:  # it reports where it came from
                    s.reports[b, i] = [s.site[b, i, 0], s.site[b, i, 1], 1.0, s.counters[b, 0] + 1]
        for i in range(N):
            if held0[i] >= 0:
                continue
            seg = pos[i] - old[i]
            L2 = seg @ seg
            q = res - old[i]
            t = np.clip((q @ seg) / L2, 0, 1) if L2 > 1e-12 else np.zeros(M)
            close = np.sum((q - t[:, None] * seg) ** 2, axis=1) < cfg.pickup_radius_m ** 2
            close &= s.res_status[b] == 0
            hits = np.flatnonzero(close)
            if hits.size:
                m = hits[0]
                # the site: where it lay, and the other ground resources this agent senses from its new position
                d_other = np.linalg.norm(res - pos[i], axis=1)
                on_ground = (res[:, 0] < SENTINEL / 2) & (np.arange(M) != m)
                rich = min(int(np.sum(on_ground & (d_other < cfg.sensing_radius_m))), SITE_RICHNESS_CAP)
                # site_min_richness: a poorer site is not kept, and the last one is dropped
                s.site[b, i] = [res[m, 0], res[m, 1], 1.0, rich] if rich >= cfg.site_min_richness else 0.0
                s.held[b, i] = m
                s.res_status[b, m] = 1
                res[m] = SENTINEL
                n_pick += 1
        if cfg.site_forget_m > 0:  # an empty agent at its site that senses no ground resource forgets the site
            on_ground = res[:, 0] < SENTINEL / 2
            for i in range(N):
                senses = np.any(on_ground & (np.linalg.norm(res - pos[i], axis=1) < cfg.sensing_radius_m))
                near = np.linalg.norm(pos[i] - s.site[b, i, :2]) < cfg.site_forget_m
                if s.held[b, i] < 0 and s.site[b, i, 2] > 0.5 and near and not senses:
                    s.site[b, i] = 0.0
        # contacts and collision events
        overl = np.zeros(N)
        n_aa = n_ab = 0
        for i in range(N):
            for j in range(i + 1, N):
                touching = np.sum((pos[i] - pos[j]) ** 2) < (2 * cfg.agent_radius_m + cfg.contact_margin_m) ** 2
                overl[i] += touching
                overl[j] += touching
                n_aa += touching and not s.contact_aa[b, i, j]
                s.contact_aa[b, i, j] = touching
            for q in range(Kb):
                touching = np.sum((pos[i] - blocks[q]) ** 2) < (r_ab + cfg.contact_margin_m) ** 2
                overl[i] += touching
                n_ab += touching and not s.contact_ab[b, i, q]
                s.contact_ab[b, i, q] = touching
        obs, nearest = observe(cfg, pos, vel, s.held[b], res, blocks, s.site[b].astype(np.float64), s.visited[b],
                               s.reports[b].astype(np.float64), s.counters[b, 0] + 1, plan)
        holding = s.held[b] >= 0
        H = holding.sum() if cfg.hold_reward == "holding" else n_pick
        dist = np.where(holding, np.linalg.norm(pos, axis=1), np.nan_to_num(nearest, nan=0.0))
        rew = cfg.r_coll * overl + cfg.r_dis * dist + cfg.r_hold * H + cfg.r_dep * n_dep + cfg.r_plan * plan_gain
        s.pos[b], s.vel[b], s.res_pos[b] = pos, vel, res
        c = s.counters[b]
        c[0] += 1
        c[1] += n_dep
        c[2] += n_pick
        c[3] += n_aa
        c[4] += n_ab
        iv = cfg.metrics_interval
        if c[0] % iv == 0 and c[0] // iv - 1 < cfg.n_checkpoints:
            s.collected_at[b, c[0] // iv - 1] = c[1]
        term = c[1] + c[5] >= M
        if term:
            s.collected_at[b, c[0] // iv:] = c[1]
        obs_all.append(obs)
        rew_all.append(rew)
        term_all.append(term)
        trunc_all.append(c[0] >= cfg.max_steps and not term)
        picks_all.append(n_pick)
        deps_all.append(n_dep)
    return (s, np.array(obs_all), np.array(rew_all), np.array(term_all), np.array(trunc_all),
            np.array(picks_all), np.array(deps_all))


def reference_observe(cfg: ForagingConfig, state: WorldState) -> np.ndarray:
    return np.array([observe(cfg, state.pos[b].astype(np.float64), state.vel[b].astype(np.float64), state.held[b],
                             state.res_pos[b].astype(np.float64), state.blocks[b].astype(np.float64),
                             state.site[b].astype(np.float64), state.visited[b],
                             state.reports[b].astype(np.float64), state.counters[b, 0],
                             state.plan[b].astype(np.float64))[0]
                     for b in range(state.n_worlds)])
