"""numba kernels of the batched world: one step of B worlds, and the observation alone (after a reset).

Everything is float32. The work on one chunk of CHUNK worlds is one compiled function (``_step_chunk``,
``_observe_chunk``); the batch loops over chunks, with prange in the parallel build and plain range in the serial
build: the same short Python source compiled twice, under two names so that numba caches each build apart. Both
builds run the same chunk code, so they agree bit for bit, and the large body compiles once, not twice (the
parallel build of the whole body took numba about a minute on its own). The rules are those documented in
core.py; tests/mpe_foraging/reference.py re-implements them in plain numpy and pins these kernels.
"""

from __future__ import annotations

import warnings
from types import FunctionType

import numpy as np
from llvmlite import ir
from numba import njit, prange, types
from numba.core.errors import NumbaPerformanceWarning
from numba.extending import intrinsic

from .config import SITE_RICHNESS_CAP

# indices into the float32 parameter vector built by core.kernel_params()
P_DT, P_DAMP, P_INV_MASS, P_ACCEL, P_VMAX, P_CF, P_MARGIN = 0, 1, 2, 3, 4, 5, 6
P_R_AGENT, P_R_BLOCK, P_WALL, P_DEPOSIT, P_PICKUP, P_SENSE = 7, 8, 9, 10, 11, 12
P_R_COLL, P_R_DIS, P_R_HOLD, P_R_DEP, P_HOLD_MODE, P_SHARE = 13, 14, 15, 16, 17, 18
P_MAX_STEPS, P_INTERVAL, P_SITE = 19, 20, 21
P_TEAM, P_TEAM_CELL, P_HALF_SIZE = 22, 23, 24
P_RECRUIT, P_RECRUIT_MIN, P_RECRUIT_DECAY, P_RECRUIT_AGE = 25, 26, 27, 28
P_PLAN, P_PLAN_GAP, P_PLAN_HIT, P_R_PLAN = 29, 30, 31, 32
P_SITE_FORGET, P_SITE_MIN, P_PLAN_ROT = 33, 34, 35
N_PARAMS = 36
TEAM_ENTRIES = 8  # the visited fraction of each of the 8 blocks of 3 x 3 map cells around an agent's own

SENTINEL = np.float32(1.0e4)  # ground position of a resource that is carried or collected
_HALF_SENTINEL = np.float32(0.5e4)
_FAR = np.float32(1.0e7)
_BIG = np.float32(1.0e8)  # squared distances beyond this mean "no resource on the ground"
_Z = np.float32(0.0)
_ONE = np.float32(1.0)
_HALF = np.float32(0.5)
_TINY = np.float32(1e-12)
_SKIN = np.float32(1e-5)  # contacts end this far outside the block surface, clear of rounding
_CUTOFF = np.float32(20.0)  # softplus tail beyond 20 margins is < 2e-9 of the force scale: skipped
CHUNK = 16  # worlds per parallel task
RECRUIT_FLOOR = 0.05  # a report of a rich site is gone once its strength exp(-decay x age) is below this
TILE = 32  # resources per tile of the candidate compaction
PLAN_MOVES_PER_STEP = 100_000  # a guard: no step consumes more search-plan moves than this (none comes close)

_OPTS = dict(fastmath=True, cache=True, nogil=True)  # the compiled kernels' numba options
# The chunk functions hold no prange, so they never start threads, but numba's parallel pipeline compiles them to
# faster code than the plain one: neither build lost speed against the whole body compiled into each build
# (benchmarks/world_builds.py, results/world_builds.md). numba warns that such a function has nothing to
# parallelise; that one warning, for this file only, is expected (pytest, which resets warning filters per test,
# takes it from tests/conftest.py).
_CHUNK_OPTS = dict(_OPTS, parallel=True)
NOTHING_TO_PARALLELISE = (r"(?s)\s*The keyword argument 'parallel=True' was specified but no transformation"
                          r".*mpe_foraging.?_kernels\.py")
warnings.filterwarnings("ignore", message=NOTHING_TO_PARALLELISE, category=NumbaPerformanceWarning)

# discrete actions: no-op, +x, -x, +y, -y (MPE)
_DIRS = np.array([[0, 0], [1, 0], [-1, 0], [0, 1], [0, -1]], dtype=np.float32)


@njit(inline="always", fastmath=True)
def _softplus_k(x, k):
    """k * log(1 + exp(x / k)), MPE's contact penetration, computed without overflow."""
    z = x / k
    if z > _CUTOFF:
        return x
    return k * np.float32(np.log1p(np.exp(z)))


@njit(inline="always", fastmath=True)
def _move_past_blocks(x0, y0, dx, dy, vx, vy, blocks, w, reach):
    """Move (x0, y0) by (dx, dy) without entering any disc of radius ``reach`` round a block centre: stop at
    the first contact and slide the rest of the way along the tangent there (at most 3 contacts per step,
    then stop). The path is never longer than the requested move; the inward velocity is removed."""
    for it in range(3):
        t_hit = _ONE
        hit = -1
        for b in range(blocks.shape[1]):
            fx = x0 - blocks[w, b, 0]
            fy = y0 - blocks[w, b, 1]
            c = fx * fx + fy * fy - reach * reach
            bb = fx * dx + fy * dy
            if c < _Z:
                t_hit = _Z
                hit = b
                break
            if bb < _Z:
                a = dx * dx + dy * dy
                disc = bb * bb - a * c
                if disc >= _Z and a > _TINY:
                    t = (-bb - np.sqrt(disc)) / a
                    if t < t_hit:
                        t_hit = max(t, _Z)
                        hit = b
        if hit < 0:
            return x0 + dx, y0 + dy, vx, vy
        hx = x0 + t_hit * dx - blocks[w, hit, 0]
        hy = y0 + t_hit * dy - blocks[w, hit, 1]
        hn = np.sqrt(hx * hx + hy * hy)
        if hn > _TINY:
            nx = hx / hn
            ny = hy / hn
        else:
            nx = _ONE
            ny = _Z
        x0 = blocks[w, hit, 0] + nx * (reach + _SKIN)
        y0 = blocks[w, hit, 1] + ny * (reach + _SKIN)
        rx = (_ONE - t_hit) * dx
        ry = (_ONE - t_hit) * dy
        rn = rx * nx + ry * ny
        if rn < _Z:
            rx -= rn * nx
            ry -= rn * ny
        vn = vx * nx + vy * ny
        if vn < _Z:
            vx -= vn * nx
            vy -= vn * ny
        dx = rx if it < 2 else _Z
        dy = ry if it < 2 else _Z
    return x0, y0, vx, vy


@intrinsic
def _fmin(typingctx, a, b):
    """min of two float32 as llvm.minnum with fast-math flags: unlike min() or a compare-select, LLVM
    vectorises a reduction written with it (docs/reference.md §5: 15x on the distance pass)."""
    sig = types.float32(types.float32, types.float32)

    def codegen(context, builder, signature, args):
        f32 = ir.FloatType()
        fn = builder.module.declare_intrinsic("llvm.minnum", [f32], ir.FunctionType(f32, [f32, f32]))
        return builder.call(fn, args, fastmath=("fast",))

    return sig, codegen


@njit(inline="always", fastmath=True)
def _distances(pos, res, w, d2, best):
    """d2[i, m] = squared distance agent i - resource m; best[i] = its minimum (sentinels are far away).
    The inner loop is a vectorisable fmin reduction over the x and y rows of res (2, M)."""
    for i in range(pos.shape[1]):
        px = pos[w, i, 0]
        py = pos[w, i, 1]
        row = d2[i]
        b = _BIG
        for m in range(res.shape[2]):
            dx = res[w, 0, m] - px
            dy = res[w, 1, m] - py
            v = dx * dx + dy * dy
            row[m] = v
            b = _fmin(b, v)
        best[i] = b


@njit(inline="always", fastmath=True)
def _compact_row(row, thr2, out):
    """Indices m (ascending) with row[m] < thr2 into out; returns their number. Tiles of TILE whose
    (vectorised) minimum is out of range are skipped, so the cost follows the nearby resources, not M."""
    M = row.shape[0]
    n = 0
    full = M // TILE
    for k in range(full):
        lo = k * TILE
        t = _BIG
        for q in range(TILE):
            t = _fmin(t, row[lo + q])
        if t < thr2:
            for m in range(lo, lo + TILE):
                if row[m] < thr2:
                    out[n] = m
                    n += 1
    for m in range(full * TILE, M):
        if row[m] < thr2:
            out[n] = m
            n += 1
    return n


@njit(inline="always", fastmath=True)
def _candidates(d2, thr2, share, cand, ncand, dsh):
    """Compaction, in index order, of the resources within sqrt(thr2) of each agent (or, when detections are
    shared, of any agent: then dsh[m] is the distance to the nearest agent)."""
    N = d2.shape[0]
    M = d2.shape[1]
    if share:
        for m in range(M):
            v = d2[0, m]
            for i in range(1, N):
                v = _fmin(v, d2[i, m])
            dsh[m] = v
        n = _compact_row(dsh, thr2, cand[0])
        for i in range(N):
            ncand[i] = n
            if i > 0:
                for q in range(n):
                    cand[i, q] = cand[0, q]
    else:
        for i in range(N):
            ncand[i] = _compact_row(d2[i], thr2, cand[i])


@njit(inline="always", fastmath=True)
def _insert_nearest(tk_d, tk_i, count, cap, d, idx):
    """Bounded insertion of (d, idx) into the ascending list tk_d[:count] of at most ``cap`` entries; ties keep
    the earlier (lower-index) entry first. Returns the new count."""
    if count < cap:
        slot = count
        count += 1
    elif d < tk_d[cap - 1]:
        slot = cap - 1
    else:
        return count
    while slot > 0 and tk_d[slot - 1] > d:
        tk_d[slot] = tk_d[slot - 1]
        tk_i[slot] = tk_i[slot - 1]
        slot -= 1
    tk_d[slot] = d
    tk_i[slot] = idx
    return count


@njit(inline="always")
def _map_cell(x, half, cell, G):
    """The team map's cell index of coordinate ``x`` (cells of ``cell`` m from -half, clamped to the map)."""
    k = int(np.floor((x + half) / cell))
    return min(max(k, 0), G - 1)


@njit(inline="always")
def _observe_team(p, visited, w, i, px, py, obs, o_team):
    """The visited fraction of the 8 blocks of 3 x 3 cells around agent i's own cell (south-west to north-east,
    row by row); a block wholly outside the map counts as visited (nothing to search there)."""
    G = visited.shape[1]
    half = p[P_HALF_SIZE]
    cell = p[P_TEAM_CELL]
    cx = _map_cell(px, half, cell, G)
    cy = _map_cell(py, half, cell, G)
    k = 0
    for by in range(-1, 2):
        for bx in range(-1, 2):
            if bx == 0 and by == 0:
                continue
            n_in = 0
            n_vis = 0
            for v in range(-1, 2):
                gy = cy + 3 * by + v
                if gy < 0 or gy >= G:
                    continue
                for u in range(-1, 2):
                    gx = cx + 3 * bx + u
                    if gx < 0 or gx >= G:
                        continue
                    n_in += 1
                    n_vis += visited[w, gx, gy]
            obs[w, i, o_team + k] = _ONE if n_in == 0 else np.float32(n_vis) / np.float32(n_in)
            k += 1


@njit(inline="always", fastmath=True)
def _observe_recruit(p, reports, w, now, px, py, row, o_rec):
    """(dx, dy, 1, strength) of the nearest live report into row[o_rec:o_rec + 4]; left zero when none is."""
    best = -1
    best_d = _BIG
    best_age = 0
    for j in range(reports.shape[1]):
        if reports[w, j, 2] > _HALF:
            age = now - int(reports[w, j, 3])
            if age <= int(p[P_RECRUIT_AGE]):
                dx = reports[w, j, 0] - px
                dy = reports[w, j, 1] - py
                d = dx * dx + dy * dy
                if d < best_d:
                    best = j
                    best_d = d
                    best_age = age
    if best >= 0:
        row[o_rec] = reports[w, best, 0] - px
        row[o_rec + 1] = reports[w, best, 1] - py
        row[o_rec + 2] = _ONE
        row[o_rec + 3] = np.float32(np.exp(-p[P_RECRUIT_DECAY] * np.float32(best_age)))


@njit(cache=True)
def mark_visited(p, pos, visited, idx):
    """Mark the team map cells the agents of worlds ``idx`` stand in (a reset marks the start ring)."""
    G = visited.shape[1]
    for w in idx:
        for i in range(pos.shape[1]):
            visited[w, _map_cell(pos[w, i, 0], p[P_HALF_SIZE], p[P_TEAM_CELL], G),
                    _map_cell(pos[w, i, 1], p[P_HALF_SIZE], p[P_TEAM_CELL], G)] = 1


@njit(inline="always")
def _plan_move(plan, w, i, n_agents, gap, rotate):
    """Consume agent i's next search-plan move: its waypoint moves ``gap`` along the current leg (N, E, S, W =
    +y, +x, -y, -x; with ``rotate`` 1, turned clockwise by i quarter turns); a finished leg turns to the next, a
    finished circuit starts the next. Robot r = i + 1 of n drives legs of r, r, 2r, 2r moves in circuit 0 and
    2r + (2j - 1) n, 2r + (2j - 1) n, 2r + 2jn, 2r + 2jn in circuit j >= 1 (DDSA's interleaved square spirals).
    plan[w, i] = x, y, circuit, leg, moves done in the leg."""
    leg = int(plan[w, i, 3])
    heading = (leg + rotate * i) % 4
    if heading == 0:
        plan[w, i, 1] += gap
    elif heading == 1:
        plan[w, i, 0] += gap
    elif heading == 2:
        plan[w, i, 1] -= gap
    else:
        plan[w, i, 0] -= gap
    circuit = int(plan[w, i, 2])
    r = i + 1
    if circuit == 0:
        length = r if leg < 2 else 2 * r
    else:
        length = 2 * r + (2 * circuit - 1) * n_agents if leg < 2 else 2 * r + 2 * circuit * n_agents
    done = int(plan[w, i, 4]) + 1
    if done >= length:
        done = 0
        leg += 1
        if leg == 4:
            leg = 0
            circuit += 1
    plan[w, i, 2] = np.float32(circuit)
    plan[w, i, 3] = np.float32(leg)
    plan[w, i, 4] = np.float32(done)


@njit(inline="always")
def _follow_plan(p, plan, w, i, n_agents, px, py):
    """While agent i (at px, py) is within the hit radius of its waypoint, consume the next move; a waypoint
    outside the agents' reach becomes the agent's own position, and that move is used up (DDSA's reference edge
    rule, so a spiral that leaves the arena runs along its walls). Returns the waypoints reached: the moves that
    gave a new waypoint within reach (those used up at a wall do not count)."""
    gap = p[P_PLAN_GAP]
    rotate = 1 if p[P_PLAN_ROT] > _HALF else 0
    hit2 = p[P_PLAN_HIT] * p[P_PLAN_HIT]
    wall = p[P_WALL]
    reached = 0
    for _ in range(PLAN_MOVES_PER_STEP):
        dx = plan[w, i, 0] - px
        dy = plan[w, i, 1] - py
        if dx * dx + dy * dy >= hit2:
            break
        _plan_move(plan, w, i, n_agents, gap, rotate)
        if abs(plan[w, i, 0]) > wall or abs(plan[w, i, 1]) > wall:
            plan[w, i, 0] = px
            plan[w, i, 1] = py
        else:
            reached += 1
    return reached


@njit(cache=True)
def start_plans(p, plan, idx):
    """Every agent of worlds ``idx`` at the start of its spiral: the first move out of the nest consumed."""
    N = plan.shape[1]
    rotate = 1 if p[P_PLAN_ROT] > _HALF else 0
    for w in idx:
        for i in range(N):
            for c in range(5):
                plan[w, i, c] = _Z
            _plan_move(plan, w, i, N, p[P_PLAN_GAP], rotate)


@njit(inline="always", fastmath=True)
def _observe_world(p, n_obs_res, n_obs_blk, w, pos, vel, held, res, blocks, site, visited, reports, plan, now, obs,
                   tk_d, tk_i, d2, cand, ncand, dsh, dag):
    """Write obs (N, D) of one world at step ``now`` from the candidate lists (resources carried since d2 was
    computed carry the sentinel and are skipped)."""
    N = pos.shape[1]
    K = blocks.shape[1]
    s2 = p[P_SENSE] * p[P_SENSE]
    share = p[P_SHARE] > _HALF
    o_agents = 5
    o_res = o_agents + 3 * (N - 1)
    o_blk = o_res + 3 * n_obs_res
    o_site = o_blk + 3 * n_obs_blk
    use_site = p[P_SITE] > _HALF
    o_team = o_site + (4 if use_site else 0)
    use_team = p[P_TEAM] > _HALF
    o_rec = o_team + (TEAM_ENTRIES if use_team else 0)
    use_recruit = p[P_RECRUIT] > _HALF
    o_plan = o_rec + (4 if use_recruit else 0)
    use_plan = p[P_PLAN] > _HALF
    for i in range(N):
        for j in range(i, N):
            dx = pos[w, j, 0] - pos[w, i, 0]
            dy = pos[w, j, 1] - pos[w, i, 1]
            dag[i, j] = dx * dx + dy * dy
            dag[j, i] = dag[i, j]
    for i in range(N):
        px = pos[w, i, 0]
        py = pos[w, i, 1]
        for c in range(obs.shape[2]):
            obs[w, i, c] = _Z
        obs[w, i, 0] = px
        obs[w, i, 1] = py
        obs[w, i, 2] = vel[w, i, 0]
        obs[w, i, 3] = vel[w, i, 1]
        obs[w, i, 4] = _ONE if held[w, i] >= 0 else _Z
        # other agents, nearest first, ties by index (rank sort on the precomputed distance matrix)
        for j in range(N):
            if j == i:
                continue
            dj = dag[i, j]
            rank = 0
            for k in range(N):
                if k == i or k == j:
                    continue
                dk = dag[i, k]
                if dk < dj or (dk == dj and k < j):
                    rank += 1
            base = o_agents + 3 * rank
            obs[w, i, base] = pos[w, j, 0] - px
            obs[w, i, base + 1] = pos[w, j, 1] - py
            obs[w, i, base + 2] = _ONE if held[w, j] >= 0 else _Z
        # the nearest sensed resources: bounded insertion over the (index-ordered) candidates
        count = 0
        for q in range(ncand[i]):
            m = cand[i, q]
            if res[w, 0, m] >= _HALF_SENTINEL:
                continue
            d = d2[i, m]
            if (dsh[m] if share else d) < s2:
                count = _insert_nearest(tk_d, tk_i, count, n_obs_res, d, m)
        for q in range(count):
            m = tk_i[q]
            base = o_res + 3 * q
            obs[w, i, base] = res[w, 0, m] - px
            obs[w, i, base + 1] = res[w, 1, m] - py
            obs[w, i, base + 2] = _ONE
        # blocks whose edge is within sensing, nearest centre first
        count = 0
        reach = p[P_SENSE] + p[P_R_BLOCK]
        reach2 = reach * reach
        for b in range(K):
            dx = blocks[w, b, 0] - px
            dy = blocks[w, b, 1] - py
            d = dx * dx + dy * dy
            if d <= reach2 and n_obs_blk > 0:
                count = _insert_nearest(tk_d, tk_i, count, n_obs_blk, d, b)
        for q in range(count):
            b = tk_i[q]
            base = o_blk + 3 * q
            obs[w, i, base] = blocks[w, b, 0] - px
            obs[w, i, base + 1] = blocks[w, b, 1] - py
            obs[w, i, base + 2] = _ONE
        # the last pick-up site (zeros before the first)
        if use_site and site[w, i, 2] > _HALF:
            obs[w, i, o_site] = site[w, i, 0] - px
            obs[w, i, o_site + 1] = site[w, i, 1] - py
            obs[w, i, o_site + 2] = _ONE
            obs[w, i, o_site + 3] = site[w, i, 3]
        # where the team has been: the visited fraction of the ground around it
        if use_team:
            _observe_team(p, visited, w, i, px, py, obs, o_team)
        # the nearest report of a rich site that is still alive (ties by the reporting agent's index)
        if use_recruit:
            _observe_recruit(p, reports, w, now, px, py, obs[w, i], o_rec)
        # the search plan: the offset to its next waypoint
        if use_plan:
            obs[w, i, o_plan] = plan[w, i, 0] - px
            obs[w, i, o_plan + 1] = plan[w, i, 1] - py


@njit(inline="always")
def _scratch(N, M, n_obs_res, n_obs_blk):
    """A chunk's scratch arrays for the distances, candidates and observation of one world at a time: top-k
    distances and indices, agent-resource squared distances, candidate lists and counts, shared distances, and
    agent-agent squared distances."""
    k = max(n_obs_res, n_obs_blk, 1)
    return (np.empty(k, np.float32), np.empty(k, np.int64), np.empty((N, M), np.float32),
            np.empty((N, M), np.int32), np.empty(N, np.int64), np.empty(M, np.float32), np.empty((N, N), np.float32))


@njit(**_CHUNK_OPTS)
def _observe_chunk(c, p, n_obs_res, n_obs_blk, pos, vel, held, res, blocks, site, visited, reports, plan, counters,
                   obs, dmin):
    """The observation of chunk ``c`` of CHUNK worlds (both builds of the batch call this one compiled function)."""
    B = pos.shape[0]
    N = pos.shape[1]
    M = res.shape[2]
    s2 = p[P_SENSE] * p[P_SENSE]
    share = p[P_SHARE] > _HALF
    tk_d, tk_i, d2, cand, ncand, dsh, dag = _scratch(N, M, n_obs_res, n_obs_blk)
    best = np.empty(N, np.float32)
    for w in range(c * CHUNK, min(B, (c + 1) * CHUNK)):
        _distances(pos, res, w, d2, best)
        for i in range(N):
            dmin[w, i] = best[i]
        _candidates(d2, s2, share, cand, ncand, dsh)
        _observe_world(p, n_obs_res, n_obs_blk, w, pos, vel, held, res, blocks, site, visited, reports, plan,
                       counters[w, 0], obs, tk_d, tk_i, d2, cand, ncand, dsh, dag)


def _observe_batch(p, n_obs_res, n_obs_blk, pos, vel, held, res, blocks, site, visited, reports, plan, counters, obs,
                   dmin):
    """The observation of every world from its state, into obs (B, N, D) and dmin (B, N)."""
    n_chunks = (pos.shape[0] + CHUNK - 1) // CHUNK
    for c in prange(n_chunks):
        _observe_chunk(np.int64(c), p, n_obs_res, n_obs_blk, pos, vel, held, res, blocks, site, visited, reports,
                       plan, counters, obs, dmin)


@njit(**_CHUNK_OPTS)
def _step_chunk(c, p, n_obs_res, n_obs_blk, use_velocity, act_d, act_v, pos, vel, held, res, res_status, blocks, site,
                visited, reports, plan, contact_aa, contact_ab, counters, collected_at, obs, rewards, done_flags,
                step_events):
    """One step of chunk ``c`` of CHUNK worlds, in place (both builds of the batch call this one compiled function)."""
    B = pos.shape[0]
    N = pos.shape[1]
    M = res.shape[2]
    K = blocks.shape[1]
    dt = p[P_DT]
    keep = _ONE - p[P_DAMP]
    inv_m = p[P_INV_MASS]
    accel = p[P_ACCEL]
    vmax = p[P_VMAX]
    cf = p[P_CF]
    margin = p[P_MARGIN]
    ra = p[P_R_AGENT]
    rb = p[P_R_BLOCK]
    wall = p[P_WALL]
    dep2 = p[P_DEPOSIT] * p[P_DEPOSIT]
    pick2 = p[P_PICKUP] * p[P_PICKUP]
    forget2 = p[P_SITE_FORGET] * p[P_SITE_FORGET]
    site_min = int(p[P_SITE_MIN])
    max_steps = int(p[P_MAX_STEPS])
    interval = int(p[P_INTERVAL])
    n_ckpt = collected_at.shape[1]
    hold_count = p[P_HOLD_MODE] > _HALF
    share = p[P_SHARE] > _HALF
    cand_r = max(p[P_SENSE], p[P_PICKUP] + vmax * dt + np.float32(1e-4))
    cand_r2 = cand_r * cand_r
    sense2 = p[P_SENSE] * p[P_SENSE]
    use_team = p[P_TEAM] > _HALF
    use_recruit = p[P_RECRUIT] > _HALF
    use_plan = p[P_PLAN] > _HALF
    rich_min = p[P_RECRUIT_MIN]
    G = visited.shape[1]
    force = np.empty((N, 2), np.float32)
    old = np.empty((N, 2), np.float32)
    held0 = np.empty(N, np.int64)
    overl = np.empty(N, np.float32)
    plan_gain = np.empty(N, np.float32)
    dmin = np.empty(N, np.float32)
    tk_d, tk_i, d2, cand, ncand, dsh, dag = _scratch(N, M, n_obs_res, n_obs_blk)
    for w in range(c * CHUNK, min(B, (c + 1) * CHUNK)):
        # ---- forces: action + soft contacts on the pre-move positions (MPE) ----
        for i in range(N):
            old[i, 0] = pos[w, i, 0]
            old[i, 1] = pos[w, i, 1]
            held0[i] = held[w, i]
            if use_velocity:
                # desired velocity (m/step -> m/s), norm capped; the body's acceleration cap still holds
                vx = act_v[w, i, 0] / dt
                vy = act_v[w, i, 1] / dt
                sp = np.sqrt(vx * vx + vy * vy)
                if sp > vmax:
                    vx = vx * (vmax / sp)
                    vy = vy * (vmax / sp)
                ax = (vx - keep * vel[w, i, 0]) / dt
                ay = (vy - keep * vel[w, i, 1]) / dt
                an = np.sqrt(ax * ax + ay * ay)
                if an > accel:
                    ax = ax * (accel / an)
                    ay = ay * (accel / an)
                force[i, 0] = ax / inv_m
                force[i, 1] = ay / inv_m
            else:
                a = act_d[w, i]
                force[i, 0] = _DIRS[a, 0] * accel / inv_m
                force[i, 1] = _DIRS[a, 1] * accel / inv_m
        dmin_aa = ra + ra
        dmin_ab = ra + rb
        if cf > _Z:
            for i in range(N):
                for j in range(i + 1, N):
                    dx = pos[w, i, 0] - pos[w, j, 0]
                    dy = pos[w, i, 1] - pos[w, j, 1]
                    dist = np.sqrt(dx * dx + dy * dy)
                    gap = dist - dmin_aa
                    if gap < _CUTOFF * margin:
                        f = cf * _softplus_k(-gap, margin) / max(dist, _TINY)
                        force[i, 0] += f * dx
                        force[i, 1] += f * dy
                        force[j, 0] -= f * dx
                        force[j, 1] -= f * dy
            for i in range(N):
                for b in range(K):
                    dx = pos[w, i, 0] - blocks[w, b, 0]
                    dy = pos[w, i, 1] - blocks[w, b, 1]
                    dist = np.sqrt(dx * dx + dy * dy)
                    gap = dist - dmin_ab
                    if gap < _CUTOFF * margin:
                        f = cf * _softplus_k(-gap, margin) / max(dist, _TINY)
                        force[i, 0] += f * dx
                        force[i, 1] += f * dy
        # ---- integrate: damping, speed cap, walls ----
        for i in range(N):
            plan_gain[i] = _Z
        for i in range(N):
            vx = keep * vel[w, i, 0] + force[i, 0] * inv_m * dt
            vy = keep * vel[w, i, 1] + force[i, 1] * inv_m * dt
            sp = np.sqrt(vx * vx + vy * vy)
            if sp > vmax:
                vx = vx * (vmax / sp)
                vy = vy * (vmax / sp)
            x = pos[w, i, 0] + vx * dt
            y = pos[w, i, 1] + vy * dt
            # blocks are solid: move until the first block is hit, then slide along its tangent
            if K > 0:
                x, y, vx, vy = _move_past_blocks(pos[w, i, 0], pos[w, i, 1], x - pos[w, i, 0], y - pos[w, i, 1],
                                                 vx, vy, blocks, w, dmin_ab)
            if x > wall:
                x = wall
                vx = min(vx, _Z)
            elif x < -wall:
                x = -wall
                vx = max(vx, _Z)
            if y > wall:
                y = wall
                vy = min(vy, _Z)
            elif y < -wall:
                y = -wall
                vy = max(vy, _Z)
            pos[w, i, 0] = x
            pos[w, i, 1] = y
            vel[w, i, 0] = vx
            vel[w, i, 1] = vy
            if use_team:  # the team map: this agent has been here
                visited[w, _map_cell(x, p[P_HALF_SIZE], p[P_TEAM_CELL], G),
                        _map_cell(y, p[P_HALF_SIZE], p[P_TEAM_CELL], G)] = 1
            if use_plan:  # the search plan: a waypoint reached is passed, and rewarded to an empty agent
                reached = _follow_plan(p, plan, w, i, N, x, y)
                if held0[i] < 0:
                    plan_gain[i] = np.float32(reached)
        # ---- deposit, then pick-up; both decided on the holding state at the start of the step ----
        n_dep = 0
        n_pick = 0
        now = counters[w, 0] + 1
        for i in range(N):
            if held0[i] >= 0 and pos[w, i, 0] * pos[w, i, 0] + pos[w, i, 1] * pos[w, i, 1] < dep2:
                res_status[w, held0[i]] = 2
                held[w, i] = -1
                n_dep += 1
                if use_recruit and site[w, i, 3] >= rich_min:  # it reports the rich site it came from
                    reports[w, i, 0] = site[w, i, 0]
                    reports[w, i, 1] = site[w, i, 1]
                    reports[w, i, 2] = _ONE
                    reports[w, i, 3] = np.float32(now)
        # distances on the new positions serve the pick-up prefilter, the observation and the reward:
        # a resource within reach of this step's segment is within reach + step length of its end
        _distances(pos, res, w, d2, dmin)
        _candidates(d2, cand_r2, share, cand, ncand, dsh)
        for i in range(N):
            if held0[i] >= 0:
                continue
            ox = old[i, 0]
            oy = old[i, 1]
            sx = pos[w, i, 0] - ox
            sy = pos[w, i, 1] - oy
            L2 = sx * sx + sy * sy
            inv_L2 = _ONE / L2 if L2 > _TINY else _Z
            for q in range(ncand[i]):
                m = cand[i, q]
                qx = res[w, 0, m] - ox
                qy = res[w, 1, m] - oy
                t = (qx * sx + qy * sy) * inv_L2
                t = min(max(t, _Z), _ONE)
                ex = qx - t * sx
                ey = qy - t * sy
                if ex * ex + ey * ey < pick2:
                    # the site: where the resource lay, and how many others this agent senses on the ground
                    rich = 0
                    for q2 in range(ncand[i]):
                        m2 = cand[i, q2]
                        if m2 != m and res[w, 0, m2] < _HALF_SENTINEL and d2[i, m2] < sense2:
                            rich += 1
                    if rich >= site_min:
                        site[w, i, 0] = res[w, 0, m]
                        site[w, i, 1] = res[w, 1, m]
                        site[w, i, 2] = _ONE
                        site[w, i, 3] = np.float32(min(rich, SITE_RICHNESS_CAP))
                    else:  # site_min_richness: a poorer site is not kept, and the last one is dropped
                        for e in range(4):
                            site[w, i, e] = _Z
                    held[w, i] = m
                    res_status[w, m] = 1
                    res[w, 0, m] = SENTINEL
                    res[w, 1, m] = SENTINEL
                    n_pick += 1
                    break
        if n_pick > 0:  # the nearest ground resource may just have been picked up
            _distances(pos, res, w, d2, dmin)
        if forget2 > _Z:  # site memory: an empty agent at its site that senses nothing there forgets it
            for i in range(N):
                if held[w, i] < 0 and site[w, i, 2] > _HALF and dmin[i] >= sense2:
                    fx = pos[w, i, 0] - site[w, i, 0]
                    fy = pos[w, i, 1] - site[w, i, 1]
                    if fx * fx + fy * fy < forget2:
                        for e in range(4):
                            site[w, i, e] = _Z
        # ---- contacts on the new positions: overlap counts and collision events ----
        n_aa = 0
        n_ab = 0
        for i in range(N):
            overl[i] = _Z
        two_ra2 = (dmin_aa + margin) * (dmin_aa + margin)
        for i in range(N):
            for j in range(i + 1, N):
                dx = pos[w, i, 0] - pos[w, j, 0]
                dy = pos[w, i, 1] - pos[w, j, 1]
                touching = dx * dx + dy * dy < two_ra2
                if touching:
                    overl[i] += _ONE
                    overl[j] += _ONE
                    if not contact_aa[w, i, j]:
                        n_aa += 1
                contact_aa[w, i, j] = touching
        rab2 = (dmin_ab + margin) * (dmin_ab + margin)
        for i in range(N):
            for b in range(K):
                dx = pos[w, i, 0] - blocks[w, b, 0]
                dy = pos[w, i, 1] - blocks[w, b, 1]
                touching = dx * dx + dy * dy < rab2
                if touching:
                    overl[i] += _ONE
                    if not contact_ab[w, i, b]:
                        n_ab += 1
                contact_ab[w, i, b] = touching
        # ---- observation on the new state; reward (eq. 5 and 6) ----
        _observe_world(p, n_obs_res, n_obs_blk, w, pos, vel, held, res, blocks, site, visited, reports, plan, now,
                       obs, tk_d, tk_i, d2, cand, ncand, dsh, dag)
        n_holding = 0
        for i in range(N):
            if held[w, i] >= 0:
                n_holding += 1
        hold_term = np.float32(n_holding) if hold_count else np.float32(n_pick)
        shared = p[P_R_HOLD] * hold_term + p[P_R_DEP] * np.float32(n_dep)
        for i in range(N):
            if held[w, i] >= 0:
                dist = np.sqrt(pos[w, i, 0] * pos[w, i, 0] + pos[w, i, 1] * pos[w, i, 1])
            elif dmin[i] < _FAR:
                dist = np.sqrt(dmin[i])
            else:
                dist = _Z
            rewards[w, i] = p[P_R_COLL] * overl[i] + p[P_R_DIS] * dist + shared + p[P_R_PLAN] * plan_gain[i]
        # ---- counters, checkpoints, episode end ----
        step = now
        counters[w, 0] = step
        counters[w, 1] += n_dep
        counters[w, 2] += n_pick
        counters[w, 3] += n_aa
        counters[w, 4] += n_ab
        step_events[w, 0] = n_pick
        step_events[w, 1] = n_dep
        if step % interval == 0:
            k = step // interval - 1
            if k < n_ckpt:
                collected_at[w, k] = counters[w, 1]
        terminated = counters[w, 1] + counters[w, 5] >= M
        if terminated:
            for k in range(step // interval, n_ckpt):
                collected_at[w, k] = counters[w, 1]
        done_flags[w, 0] = terminated
        done_flags[w, 1] = (step >= max_steps) and not terminated



def _step_batch(p, n_obs_res, n_obs_blk, use_velocity, act_d, act_v,
                pos, vel, held, res, res_status, blocks, site, visited, reports, plan, contact_aa, contact_ab,
                counters, collected_at, obs, rewards, done_flags, step_events):
    """One step of every world, in place.

    site (B, N, 4) float32: each agent's last pick-up site x, y, known (0/1) and the other ground resources
    it sensed there. visited (B, G, G) uint8: the team map, 1 where an agent's centre has been this episode.
    reports (B, N, 4) float32: each agent's last report of a rich site: x, y, made (0/1), the step it was made.
    plan (B, N, 5) float32: each agent's search plan: waypoint x, y, circuit, leg, moves done in the leg.
    counters (B, 6) int32: step, collected, pickups, agent_collisions, block_collisions, taken_at_start.
    done_flags (B, 2) bool: terminated, truncated. step_events (B, 2) int32: pick-ups, deposits this step.
    """
    n_chunks = (pos.shape[0] + CHUNK - 1) // CHUNK
    for c in prange(n_chunks):  # prange's index is unsigned: as int64 both builds call one compiled chunk function
        _step_chunk(np.int64(c), p, n_obs_res, n_obs_blk, use_velocity, act_d, act_v, pos, vel, held, res, res_status,
                    blocks, site, visited, reports, plan, contact_aa, contact_ab, counters, collected_at, obs, rewards,
                    done_flags, step_events)


def _build(fn, name: str, parallel: bool):
    """One numba build of ``fn`` under its own name. numba's on-disk cache keys a function by its qualified name
    and first line, not by the ``parallel`` flag: two builds of one function shared one cache entry, and whichever
    compiled first was loaded for both (the parallel step ran the serial code, on one core). A copy of the function
    under another name gets a cache entry of its own."""
    twin = FunctionType(fn.__code__, fn.__globals__, name, fn.__defaults__, fn.__closure__)
    twin.__qualname__, twin.__doc__ = name, fn.__doc__
    return njit(parallel=parallel, **_OPTS)(twin)


observe_parallel = _build(_observe_batch, "_observe_batch_parallel", True)
observe_serial = _build(_observe_batch, "_observe_batch_serial", False)
step_parallel = _build(_step_batch, "_step_batch_parallel", True)
step_serial = _build(_step_batch, "_step_batch_serial", False)
