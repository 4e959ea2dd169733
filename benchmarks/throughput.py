"""Throughput of the foraging world beside PettingZoo's MPE (mpe2) and VMAS, measured in the same run.

    python benchmarks/throughput.py [--quick] [--repeats 5] [--seconds 0.4]

Rows: our batched core (``mpe_foraging.ForagingWorld``: physics, swept pick-up, deposit, observation with the
7 nearest sensed resources, eq. 5/6 rewards and the metrics, all included; random discrete actions from a
pre-drawn pool) at B = 1, 64, 1024, 4096 on 1 and 2 numba threads; the SB3 VecEnv on top of it (adds the
per-env info dicts SB3 needs); the single gymnasium env from ``gym.make`` (B = 1, wrappers included); and the
peers on the much lighter ``simple_spread`` with 6 agents: mpe2 (one env at a time, so its rate does not grow
with B) and VMAS on the CPU (torch threads = numba threads). Each cell is the median of ``--repeats`` timed
runs of about ``--seconds`` each, after a warm-up. Writes benchmarks/results/throughput.{csv,md}.
The peers are optional: ``pip install "maac-sb3[bench]"``; a missing one is reported, not fatal.
"""

from __future__ import annotations

import argparse
import csv
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from maac_sb3.common.machine import machine_line

RESULTS = Path(__file__).resolve().parent / "results"
BATCHES = (1, 64, 1024, 4096)


def timed(step, batch: int, repeats: int, seconds: float) -> float:
    """Median env-steps/s of ``step()`` (one call advances ``batch`` worlds)."""
    for _ in range(3):
        step()
    t0, n = time.perf_counter(), 0
    while time.perf_counter() - t0 < 0.2:  # calibrate the call count of one repeat
        step()
        n += 1
    per_call = (time.perf_counter() - t0) / n
    calls = max(1, int(seconds / per_call))
    rates = []
    for _ in range(repeats):
        t = time.perf_counter()
        for _ in range(calls):
            step()
        rates.append(calls * batch / (time.perf_counter() - t))
    return statistics.median(rates)


def bench_core(batch, threads, args):
    import numba

    from mpe_foraging import ForagingWorld, make_config

    numba.set_num_threads(threads)
    world = ForagingWorld(make_config(layout="semi_clustered"), batch)
    rng = np.random.default_rng(0)
    world.reset(rng.integers(0, 2**62, batch))
    pool = [rng.integers(0, 5, (batch, 6)) for _ in range(32)]
    k = [0]

    def step():
        k[0] += 1
        world.step(pool[k[0] & 31])

    for _ in range(200):  # leave the start ring: agents spread, pick up and deliver
        step()
    return timed(step, batch, args.repeats, args.seconds)


def bench_vecenv(batch, threads, args):
    import numba

    from maac_sb3.common import ForagingVecEnv

    numba.set_num_threads(threads)
    env = ForagingVecEnv(batch, "ForagingSemiClustered-v0", seed=0)
    env.reset()
    rng = np.random.default_rng(0)
    pool = [rng.integers(0, 5, (batch, 6)) for _ in range(32)]
    k = [0]

    def step():
        k[0] += 1
        env.step(pool[k[0] & 31])

    return timed(step, batch, args.repeats, args.seconds)


def bench_gym(args):
    import gymnasium as gym

    env = gym.make("mpe_foraging:ForagingSemiClustered-v0")
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    pool = [rng.integers(0, 5, 6) for _ in range(32)]
    k = [0]

    def step():
        k[0] += 1
        _, _, term, trunc, _ = env.step(pool[k[0] & 31])
        if term or trunc:
            env.reset()

    return timed(step, 1, args.repeats, args.seconds)


def mpe2_spread():
    """mpe2's simple_spread module, whichever version the installed mpe2 has (1.1 ships v3, 1.2 v4)."""
    import importlib

    import mpe2

    for name in ("simple_spread_v4", "simple_spread_v3"):
        try:
            return importlib.import_module(f"mpe2.{name}")
        except ImportError:
            continue
    raise ImportError(f"mpe2 {mpe2.__version__} has no simple_spread", name="mpe2")


def bench_mpe2(batch, args):
    spread = mpe2_spread()
    envs = [spread.parallel_env(N=6, max_cycles=25, continuous_actions=False) for _ in range(batch)]
    for i, e in enumerate(envs):
        e.reset(seed=i)
    rng = np.random.default_rng(0)

    def step():
        for e in envs:
            if not e.agents:
                e.reset()
            e.step({a: int(rng.integers(0, 5)) for a in e.agents})

    return timed(step, batch, args.repeats, args.seconds)


def bench_vmas(batch, threads, args):
    import torch
    import vmas

    torch.set_num_threads(threads)
    env = vmas.make_env("simple_spread", num_envs=batch, device="cpu", continuous_actions=False, n_agents=6,
                        seed=0, max_steps=None)
    env.reset()
    pool = [[torch.randint(0, 9, (batch,)) for _ in range(6)] for _ in range(8)]
    k = [0]

    def step():
        k[0] += 1
        env.step(pool[k[0] & 7])

    return timed(step, batch, args.repeats, args.seconds)


def versions() -> str:
    out = []
    for name in ("numpy", "numba", "gymnasium", "stable_baselines3", "mpe2", "vmas", "torch"):
        try:
            mod = __import__(name)
            out.append(f"{name} {mod.__version__}")
        except Exception:  # noqa: BLE001 - optional peers
            out.append(f"{name} missing")
    return ", ".join(out)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--seconds", type=float, default=0.4)
    parser.add_argument("--quick", action="store_true", help="B = 1 and 1024 only, 3 repeats")
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args()
    batches = (1, 1024) if args.quick else BATCHES
    if args.quick:
        args.repeats = min(args.repeats, 3)
    rows = []

    def record(name, scenario, threads, batch, fn):
        try:
            rate = fn()
            note = ""
        except ImportError as exc:
            rate, note = float("nan"), f"not installed ({exc.name})"
        rows.append(dict(implementation=name, scenario=scenario, threads=threads, batch=batch,
                         env_steps_per_s=rate, agent_steps_per_s=rate * 6, note=note,
                         loadavg_1min=os.getloadavg()[0]))
        print(f"{name:28s} {scenario:22s} threads={threads} B={batch:5d}  {rate:14,.0f} env-steps/s {note}",
              flush=True)

    for threads in (1, 2):
        for b in batches:
            record("mpe_foraging core", "foraging semi-clustered", threads, b, lambda: bench_core(b, threads, args))
    for b in (64, 1024):
        record("ForagingVecEnv (SB3)", "foraging semi-clustered", 2, b, lambda: bench_vecenv(b, 2, args))
    record("gym.make single env", "foraging semi-clustered", 1, 1, lambda: bench_gym(args))
    try:
        spread = mpe2_spread().__name__.rsplit(".", 1)[-1]
    except ImportError:
        spread = "simple_spread"
    for b in (1, 64):
        record("mpe2 parallel_env", f"{spread} N=6", 1, b, lambda: bench_mpe2(b, args))
    for threads in (1, 2):
        for b in batches:
            record("VMAS (CPU)", "simple_spread 6 agents", threads, b, lambda: bench_vmas(b, threads, args))

    args.out.mkdir(parents=True, exist_ok=True)
    with open(args.out / "throughput.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)

    def find(name, threads, b):
        for r in rows:
            if r["implementation"] == name and r["threads"] == threads and r["batch"] == b:
                return r["env_steps_per_s"]
        return float("nan")

    cmd = "python benchmarks/throughput.py" + (" --quick" if args.quick else "")
    lines = [
        "# Throughput: env-steps/s (agent-steps/s = 6 x)",
        "",
        f"Written by `{cmd}` on {time.strftime('%Y-%m-%d')}: {machine_line()}; {versions()}.",
        f"Median of {args.repeats} runs of ~{args.seconds} s each; 1-minute load average during the run "
        f"{min(r['loadavg_1min'] for r in rows):.2f}-{max(r['loadavg_1min'] for r in rows):.2f} "
        "(it includes this benchmark's own threads). The machine is shared: compare rows of one run, as ratios.",
        "",
        "| implementation | scenario | threads | " + " | ".join(f"B = {b}" for b in batches) + " |",
        "|---|---|---:|" + "---:|" * len(batches),
    ]
    seen = []
    for r in rows:
        key = (r["implementation"], r["scenario"], r["threads"])
        if key in seen:
            continue
        seen.append(key)
        cells = []
        for b in batches:
            v = find(r["implementation"], r["threads"], b)
            cells.append("–" if np.isnan(v) else f"{v:,.0f}")
        lines.append(f"| {key[0]} | {key[1]} | {key[2]} | " + " | ".join(cells) + " |")
    best = max(find("mpe_foraging core", t, 1024) for t in (1, 2))
    vmas_best = max(find("VMAS (CPU)", t, b) for t in (1, 2) for b in batches)
    scaling = find("mpe_foraging core", 2, 1024) / find("mpe_foraging core", 1, 1024)
    lines += [
        "",
        f"* Batched core at B = 1024: **{best:,.0f}** env-steps/s (targets: 700,000 with everything included, goal "
        "1M).",
        f"* Two threads against one at B = 1024: **{scaling:.2f}x**"
        " (target: 1.6x). From 32 worlds the core runs its parallel build (chunks of 16 worlds on numba's threads); "
        "'1 thread' is that build on one thread.",
        f"* Single gymnasium env: **{find('gym.make single env', 1, 1):,.0f}** steps/s (target: 5,000).",
        f"* Best VMAS cell (lighter simple_spread): {vmas_best:,.0f}; ratio core(B=1024) / best VMAS = "
        f"{best / vmas_best:.1f}x." if vmas_best == vmas_best else "* VMAS not installed.",
        "* mpe2 steps one env at a time, so its rate is per env whatever B is.",
    ]
    (args.out / "throughput.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    sys.exit(main())
