"""Where the time of one step goes (serial kernel, 1 thread, B = 1024, default semi-clustered world after 200
random steps): each stage of the kernel timed on its own, in microseconds per env-step.

    python benchmarks/profile_step.py        -> prints a table, writes benchmarks/results/profile_step.md
"""

from __future__ import annotations

import statistics
import time
from pathlib import Path

import numba
import numpy as np
from numba import njit

from mpe_foraging import ForagingWorld, make_config
from mpe_foraging import _kernels as K

RESULTS = Path(__file__).resolve().parent / "results"


@njit(fastmath=True)
def _stages(p, pos, vel, held, res, blocks, site, visited, reports, plan, obs, stage):
    """stage 0: distances; 1: + candidate compaction; 2: + observation writing."""
    N = pos.shape[1]
    M = res.shape[2]
    d2 = np.empty((N, M), np.float32)
    best = np.empty(N, np.float32)
    cand = np.empty((N, M), np.int32)
    ncand = np.zeros(N, np.int64)
    dsh = np.empty(M, np.float32)
    tk_d = np.empty(8, np.float32)
    tk_i = np.empty(8, np.int64)
    dag = np.empty((N, N), np.float32)
    s2 = p[K.P_SENSE] * p[K.P_SENSE]
    total = 0.0
    for w in range(pos.shape[0]):
        K._distances(pos, res, w, d2, best)
        if stage >= 1:
            K._candidates(d2, s2, False, cand, ncand, dsh)
        if stage >= 2:
            K._observe_world(p, 7, 3, w, pos, vel, held, res, blocks, site, visited, reports, plan, 0, obs, tk_d,
                             tk_i, d2, cand, ncand, dsh, dag)
        total += best[0] + ncand[0]
    return total


def per_env_us(fn, B, repeats=7):
    fn()
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        for _ in range(20):
            fn()
        times.append((time.perf_counter() - t) / 20 / B * 1e6)
    return statistics.median(times)


def main() -> None:
    numba.set_num_threads(1)
    B = 1024
    world = ForagingWorld(make_config(), B, parallel=False)
    rng = np.random.default_rng(0)
    world.reset(rng.integers(0, 2**62, B))
    pool = [rng.integers(0, 5, (B, 6)) for _ in range(32)]
    for k in range(200):
        world.step(pool[k % 32])
    s = world.state
    args = (world.params, s.pos, s.vel, s.held, s.res_xy, s.blocks, s.site, s.visited, s.reports, s.plan, world.obs)
    t_dist = per_env_us(lambda: _stages(*args, 0), B)
    t_cand = per_env_us(lambda: _stages(*args, 1), B)
    t_obs = per_env_us(lambda: _stages(*args, 2), B)
    k = [0]

    def step():
        k[0] += 1
        world.step(pool[k[0] & 31])

    t_step = per_env_us(step, B)
    n_cand = float(np.mean([(np.hypot(*(s.res_pos[b][:, None, :] - s.pos[b][None]).transpose(2, 0, 1)) < 0.85).sum(0)
                            for b in range(64)]))
    rows = [
        ("distances agent-resource (6 x 256, vectorised)", t_dist),
        ("candidate compaction (tiles of 32 skipped when out of range)", t_cand - t_dist),
        ("observation: agents rank sort, top-7 insertion, blocks, writes", t_obs - t_cand),
        ("physics, contacts, pick-up, deposit, reward, counters, Python call", t_step - t_obs),
        ("whole step", t_step),
    ]
    lines = ["# Where one step's time goes (µs per env-step)", "",
             "Written by `python benchmarks/profile_step.py`: serial kernel, 1 thread, B = 1024, default "
             "semi-clustered world after 200 random steps; median of 7. "
             f"Resources within sensing per agent: {n_cand:.1f} on average.", "",
             "| part | µs / env-step | share |", "|---|---:|---:|"]
    for name, t in rows:
        lines.append(f"| {name} | {t:.2f} | {100 * t / t_step:.0f} % |")
    lines += ["", f"Whole step: {1e6 / t_step:,.0f} env-steps/s on one thread."]
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "profile_step.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
