"""numba kernels of the batched world: one step of B worlds, and the observation alone (after a reset).

Everything is float32. The loops run over worlds (prange over chunks of worlds in the parallel build, plain
range in the serial build: the same Python source compiled twice). The rules are those documented in
core.py; tests/mpe_foraging/reference.py re-implements them in plain numpy and pins these kernels.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

# indices into the float32 parameter vector built by core.kernel_params()
P_DT, P_DAMP, P_INV_MASS, P_ACCEL, P_VMAX, P_CF, P_MARGIN = 0, 1, 2, 3, 4, 5, 6
P_R_AGENT, P_R_BLOCK, P_WALL, P_DEPOSIT, P_PICKUP, P_SENSE = 7, 8, 9, 10, 11, 12
P_R_COLL, P_R_DIS, P_R_HOLD, P_R_DEP, P_HOLD_MODE, P_SHARE = 13, 14, 15, 16, 17, 18
P_MAX_STEPS, P_INTERVAL = 19, 20
N_PARAMS = 21

SENTINEL = np.float32(1.0e4)  # ground position of a resource that is carried or collected
_FAR = np.float32(1.0e7)  # squared distances beyond this mean "no resource on the ground"
_Z = np.float32(0.0)
_ONE = np.float32(1.0)
_HALF = np.float32(0.5)
_TINY = np.float32(1e-12)
_SKIN = np.float32(1e-5)  # contacts end this far outside the block surface, clear of rounding
_CUTOFF = np.float32(20.0)  # softplus tail beyond 20 margins is < 2e-9 of the force scale: skipped
CHUNK = 16  # worlds per parallel task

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
def _move_past_blocks(x0, y0, dx, dy, vx, vy, blocks, reach):
    """Move (x0, y0) by (dx, dy) without entering any disc of radius ``reach`` round a block centre: stop at
    the first contact and slide the rest of the way along the tangent there (at most 3 contacts per step,
    then stop). The path is never longer than the requested move; the inward velocity is removed."""
    for it in range(3):
        t_hit = _ONE
        hit = -1
        for b in range(blocks.shape[0]):
            fx = x0 - blocks[b, 0]
            fy = y0 - blocks[b, 1]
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
        hx = x0 + t_hit * dx - blocks[hit, 0]
        hy = y0 + t_hit * dy - blocks[hit, 1]
        hn = np.sqrt(hx * hx + hy * hy)
        if hn > _TINY:
            nx = hx / hn
            ny = hy / hn
        else:
            nx = _ONE
            ny = _Z
        x0 = blocks[hit, 0] + nx * (reach + _SKIN)
        y0 = blocks[hit, 1] + ny * (reach + _SKIN)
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


@njit(inline="always", fastmath=True)
def _observe_world(p, n_obs_res, n_obs_blk, pos, vel, held, res, blocks, obs, dmin, tk_d, tk_i, sensed):
    """Write obs (N, D) of one world; dmin[i] = squared distance of agent i to its nearest ground resource."""
    N = pos.shape[0]
    M = res.shape[0]
    K = blocks.shape[0]
    s2 = p[P_SENSE] * p[P_SENSE]
    share = p[P_SHARE] > _HALF
    if share:
        for m in range(M):
            hit = False
            for i in range(N):
                dx = res[m, 0] - pos[i, 0]
                dy = res[m, 1] - pos[i, 1]
                if dx * dx + dy * dy < s2:
                    hit = True
            sensed[m] = hit
    o_agents = 5
    o_res = o_agents + 3 * (N - 1)
    o_blk = o_res + 3 * n_obs_res
    for i in range(N):
        px = pos[i, 0]
        py = pos[i, 1]
        row = obs[i]
        for c in range(obs.shape[1]):
            row[c] = _Z
        row[0] = px
        row[1] = py
        row[2] = vel[i, 0]
        row[3] = vel[i, 1]
        row[4] = _ONE if held[i] >= 0 else _Z
        # other agents, nearest first, ties by index (rank sort)
        for j in range(N):
            if j == i:
                continue
            djx = pos[j, 0] - px
            djy = pos[j, 1] - py
            dj = djx * djx + djy * djy
            rank = 0
            for k in range(N):
                if k == i or k == j:
                    continue
                dkx = pos[k, 0] - px
                dky = pos[k, 1] - py
                dk = dkx * dkx + dky * dky
                if dk < dj or (dk == dj and k < j):
                    rank += 1
            base = o_agents + 3 * rank
            row[base] = djx
            row[base + 1] = djy
            row[base + 2] = _ONE if held[j] >= 0 else _Z
        # resources: nearest on the ground (for the reward) and the nearest sensed ones (bounded insertion)
        best = _FAR * np.float32(10.0)
        count = 0
        for m in range(M):
            dx = res[m, 0] - px
            dy = res[m, 1] - py
            d2 = dx * dx + dy * dy
            best = min(best, d2)
            visible = sensed[m] if share else d2 < s2
            if visible:
                if count < n_obs_res:
                    q = count
                    count += 1
                elif d2 < tk_d[n_obs_res - 1]:
                    q = n_obs_res - 1
                else:
                    continue
                while q > 0 and tk_d[q - 1] > d2:
                    tk_d[q] = tk_d[q - 1]
                    tk_i[q] = tk_i[q - 1]
                    q -= 1
                tk_d[q] = d2
                tk_i[q] = m
        dmin[i] = best
        for q in range(count):
            m = tk_i[q]
            base = o_res + 3 * q
            row[base] = res[m, 0] - px
            row[base + 1] = res[m, 1] - py
            row[base + 2] = _ONE
        # blocks whose edge is within sensing, nearest centre first
        count = 0
        reach = p[P_SENSE] + p[P_R_BLOCK]
        reach2 = reach * reach
        for b in range(K):
            dx = blocks[b, 0] - px
            dy = blocks[b, 1] - py
            d2 = dx * dx + dy * dy
            if d2 <= reach2 and n_obs_blk > 0:
                if count < n_obs_blk:
                    q = count
                    count += 1
                elif d2 < tk_d[n_obs_blk - 1]:
                    q = n_obs_blk - 1
                else:
                    continue
                while q > 0 and tk_d[q - 1] > d2:
                    tk_d[q] = tk_d[q - 1]
                    tk_i[q] = tk_i[q - 1]
                    q -= 1
                tk_d[q] = d2
                tk_i[q] = b
        for q in range(count):
            b = tk_i[q]
            base = o_blk + 3 * q
            row[base] = blocks[b, 0] - px
            row[base + 1] = blocks[b, 1] - py
            row[base + 2] = _ONE


def _observe_batch(p, n_obs_res, n_obs_blk, pos, vel, held, res, blocks, obs, dmin):
    B = pos.shape[0]
    n_chunks = (B + CHUNK - 1) // CHUNK
    for c in prange(n_chunks):
        tk_d = np.empty(max(n_obs_res, n_obs_blk, 1), np.float32)
        tk_i = np.empty(max(n_obs_res, n_obs_blk, 1), np.int64)
        sensed = np.zeros(res.shape[1], np.bool_)
        for w in range(c * CHUNK, min(B, (c + 1) * CHUNK)):
            _observe_world(p, n_obs_res, n_obs_blk, pos[w], vel[w], held[w], res[w], blocks[w], obs[w],
                           dmin[w], tk_d, tk_i, sensed)


def _step_batch(p, n_obs_res, n_obs_blk, use_velocity, act_d, act_v,
                pos, vel, held, res, res_status, blocks, contact_aa, contact_ab, counters, collected_at,
                obs, rewards, done_flags, step_events):
    """One step of every world, in place.

    counters (B, 5) int32: step, collected, pickups, agent_collisions, block_collisions.
    done_flags (B, 2) bool: terminated, truncated. step_events (B, 2) int32: pick-ups, deposits this step.
    """
    B = pos.shape[0]
    N = pos.shape[1]
    M = res.shape[1]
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
    max_steps = int(p[P_MAX_STEPS])
    interval = int(p[P_INTERVAL])
    n_ckpt = collected_at.shape[1]
    hold_count = p[P_HOLD_MODE] > _HALF
    n_chunks = (B + CHUNK - 1) // CHUNK
    for c in prange(n_chunks):
        force = np.empty((N, 2), np.float32)
        old = np.empty((N, 2), np.float32)
        held0 = np.empty(N, np.int64)
        overl = np.empty(N, np.float32)
        dmin = np.empty(N, np.float32)
        tk_d = np.empty(max(n_obs_res, n_obs_blk, 1), np.float32)
        tk_i = np.empty(max(n_obs_res, n_obs_blk, 1), np.int64)
        sensed = np.zeros(M, np.bool_)
        for w in range(c * CHUNK, min(B, (c + 1) * CHUNK)):
            P = pos[w]
            V = vel[w]
            H = held[w]
            R = res[w]
            BL = blocks[w]
            # ---- forces: action + soft contacts on the pre-move positions (MPE) ----
            for i in range(N):
                old[i, 0] = P[i, 0]
                old[i, 1] = P[i, 1]
                held0[i] = H[i]
                if use_velocity:
                    # desired velocity (m/step -> m/s), norm capped; the body's acceleration cap still holds
                    vx = act_v[w, i, 0] / dt
                    vy = act_v[w, i, 1] / dt
                    sp = np.sqrt(vx * vx + vy * vy)
                    if sp > vmax:
                        vx = vx * (vmax / sp)
                        vy = vy * (vmax / sp)
                    ax = (vx - keep * V[i, 0]) / dt
                    ay = (vy - keep * V[i, 1]) / dt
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
                        dx = P[i, 0] - P[j, 0]
                        dy = P[i, 1] - P[j, 1]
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
                        dx = P[i, 0] - BL[b, 0]
                        dy = P[i, 1] - BL[b, 1]
                        dist = np.sqrt(dx * dx + dy * dy)
                        gap = dist - dmin_ab
                        if gap < _CUTOFF * margin:
                            f = cf * _softplus_k(-gap, margin) / max(dist, _TINY)
                            force[i, 0] += f * dx
                            force[i, 1] += f * dy
            # ---- integrate: damping, speed cap, walls ----
            for i in range(N):
                vx = keep * V[i, 0] + force[i, 0] * inv_m * dt
                vy = keep * V[i, 1] + force[i, 1] * inv_m * dt
                sp = np.sqrt(vx * vx + vy * vy)
                if sp > vmax:
                    vx = vx * (vmax / sp)
                    vy = vy * (vmax / sp)
                x = P[i, 0] + vx * dt
                y = P[i, 1] + vy * dt
                # blocks are solid: move until the first block is hit, then slide along its tangent
                if K > 0:
                    x, y, vx, vy = _move_past_blocks(P[i, 0], P[i, 1], x - P[i, 0], y - P[i, 1], vx, vy, BL,
                                                     dmin_ab)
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
                P[i, 0] = x
                P[i, 1] = y
                V[i, 0] = vx
                V[i, 1] = vy
            # ---- deposit, then pick-up; both decided on the holding state at the start of the step ----
            n_dep = 0
            n_pick = 0
            for i in range(N):
                if held0[i] >= 0 and P[i, 0] * P[i, 0] + P[i, 1] * P[i, 1] < dep2:
                    res_status[w, held0[i]] = 2
                    H[i] = -1
                    n_dep += 1
            for i in range(N):
                if held0[i] >= 0:
                    continue
                ox = old[i, 0]
                oy = old[i, 1]
                sx = P[i, 0] - ox
                sy = P[i, 1] - oy
                L2 = sx * sx + sy * sy
                inv_L2 = _ONE / L2 if L2 > _TINY else _Z
                for m in range(M):
                    qx = R[m, 0] - ox
                    qy = R[m, 1] - oy
                    t = (qx * sx + qy * sy) * inv_L2
                    t = min(max(t, _Z), _ONE)
                    ex = qx - t * sx
                    ey = qy - t * sy
                    if ex * ex + ey * ey < pick2:
                        H[i] = m
                        res_status[w, m] = 1
                        R[m, 0] = SENTINEL
                        R[m, 1] = SENTINEL
                        n_pick += 1
                        break
            # ---- contacts on the new positions: overlap counts and collision events ----
            n_aa = 0
            n_ab = 0
            for i in range(N):
                overl[i] = _Z
            two_ra2 = (dmin_aa + margin) * (dmin_aa + margin)
            for i in range(N):
                for j in range(i + 1, N):
                    dx = P[i, 0] - P[j, 0]
                    dy = P[i, 1] - P[j, 1]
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
                    dx = P[i, 0] - BL[b, 0]
                    dy = P[i, 1] - BL[b, 1]
                    touching = dx * dx + dy * dy < rab2
                    if touching:
                        overl[i] += _ONE
                        if not contact_ab[w, i, b]:
                            n_ab += 1
                    contact_ab[w, i, b] = touching
            # ---- observation on the new state; reward (eq. 5 and 6) ----
            _observe_world(p, n_obs_res, n_obs_blk, P, V, H, R, BL, obs[w], dmin, tk_d, tk_i, sensed)
            n_holding = 0
            for i in range(N):
                if H[i] >= 0:
                    n_holding += 1
            hold_term = np.float32(n_holding) if hold_count else np.float32(n_pick)
            shared = p[P_R_HOLD] * hold_term + p[P_R_DEP] * np.float32(n_dep)
            for i in range(N):
                if H[i] >= 0:
                    dist = np.sqrt(P[i, 0] * P[i, 0] + P[i, 1] * P[i, 1])
                elif dmin[i] < _FAR:
                    dist = np.sqrt(dmin[i])
                else:
                    dist = _Z
                rewards[w, i] = p[P_R_COLL] * overl[i] + p[P_R_DIS] * dist + shared
            # ---- counters, checkpoints, episode end ----
            step = counters[w, 0] + 1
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
            terminated = counters[w, 1] >= M
            if terminated:
                for k in range(step // interval, n_ckpt):
                    collected_at[w, k] = counters[w, 1]
            done_flags[w, 0] = terminated
            done_flags[w, 1] = (step >= max_steps) and not terminated


_OPTS = dict(fastmath=True, cache=True, nogil=True)
observe_parallel = njit(parallel=True, **_OPTS)(_observe_batch)
observe_serial = njit(**_OPTS)(_observe_batch)
step_parallel = njit(parallel=True, **_OPTS)(_step_batch)
step_serial = njit(**_OPTS)(_step_batch)
