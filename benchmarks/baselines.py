"""Sanity and speed of the scripted baselines: resources collected at 100..1000 steps on the three layouts
for DDSA, CPFA with the published parameter sets, and uniform-random velocities, as mean +- 95 % CI over
seeded episodes; then the controllers' throughput on the batched VecEnv and the projected wall time of a
full default GA run (50 individuals x 20 generations x 8 episodes x 1000 steps).

    python benchmarks/baselines.py            # 20 episodes per cell
    python benchmarks/baselines.py --quick    # 10 episodes per cell, shorter timing runs
    python benchmarks/baselines.py --full-ga  # also run the whole default GA (minutes) instead of projecting

Writes benchmarks/results/baselines.csv and benchmarks/results/baselines.md.
"""

from __future__ import annotations

import argparse
import csv
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from maac_sb3.common.evaluation import mean_ci
from maac_sb3.common.machine import machine_line
from maac_sb3.scripted import CPFA, DDSA, run_episodes
from mpe_foraging import config_for

LAYOUTS = {"random": "ForagingRandom-v0", "semi_clustered": "ForagingSemiClustered-v0",
           "clustered": "ForagingClustered-v0"}
RESULTS = Path(__file__).resolve().parent / "results"


class RandomVelocities:
    """Uniform-random velocity commands in the action box, seeded: the floor every controller must beat."""

    def __init__(self, config, seed: int = 0):
        self.config, self.rng, self.v = config, np.random.default_rng(seed), config.max_speed_per_step_m

    def predict(self, obs, state=None, episode_start=None, deterministic=False):
        return self.rng.uniform(-self.v, self.v, obs.shape[:-1] + (2,)).astype(np.float32), state


def controllers(config):
    yield "DDSA (argos edges)", DDSA(config, edge_mode="argos")
    yield "DDSA (clean edges)", DDSA(config, edge_mode="clean")
    yield "CPFA fh16", CPFA(config, params="fh16", seed=0)
    yield "CPFA iAnt set for this layout", CPFA(config, params="layout", seed=0)
    yield "random velocities", RandomVelocities(config, seed=0)


def sanity(n_episodes: int):
    rows = []
    for layout, env_id in LAYOUTS.items():
        config = config_for(env_id, action_mode="velocity")
        seeds = np.arange(n_episodes) + 10_000  # the same layouts for every controller
        for name, model in controllers(config):
            res = run_episodes(model, seeds)
            for c, step in enumerate(res.checkpoints):
                m, h = mean_ci(res.collected_at[:, c].astype(float))
                rows.append(dict(layout=layout, controller=name, step=int(step), mean=m, ci95=h, n=n_episodes))
            print(f"{layout:15s} {name:30s} {rows[-1]['mean']:6.1f} +- {rows[-1]['ci95']:4.1f}", flush=True)
    return rows


def throughput(n_worlds: int, steps: int):
    """Env-steps/s and agent-steps/s of each controller stepping ``n_worlds`` worlds (one GA batch)."""
    config = config_for("ForagingSemiClustered-v0", action_mode="velocity", max_steps=steps)
    out = {}
    for name, model in [("DDSA", DDSA(config)), ("CPFA", CPFA(config, seed=0)),
                        ("random velocities (env alone, nearly)", RandomVelocities(config))]:
        run_episodes(model, np.arange(4))  # warm up (numba caches, allocations)
        t = time.perf_counter()
        run_episodes(model, np.arange(n_worlds))
        dt = time.perf_counter() - t
        out[name] = n_worlds * steps / dt
    return out, config.n_agents


def ga_projection(quick: bool, full: bool, n_episodes: int):
    """Time real GA generations (the optuna loop, batched evaluation, storage) and project 20 x 50 x 8.

    ``full`` runs the whole default GA instead and evaluates its best parameters on the sanity seeds.
    """
    pop, k, gens = 50, 8, 20
    steps = 250 if quick else 1000
    measured = gens if full else (1 if quick else 2)
    config = config_for("ForagingSemiClustered-v0", action_mode="velocity", max_steps=steps)
    with tempfile.TemporaryDirectory() as tmp:
        model = CPFA(config, population_size=pop, n_eval_episodes=k, storage=os.path.join(tmp, "ga.log"),
                     seed=0)
        t = time.perf_counter()
        model.learn(pop * measured * k * steps)
        dt = time.perf_counter() - t
        best = float(model.study.best_value)
    tuned = None
    if full:
        res = run_episodes(model, np.arange(n_episodes) + 10_000)
        tuned = dict(params=model.params.as_dict(), collected=mean_ci(res.collected.astype(float)))
    per_generation = dt / measured * (1000 / steps)
    return dict(measured_generations=measured, steps=steps, seconds=dt, per_generation_1000=per_generation,
                projected_full=per_generation * gens, best=best, tuned=tuned)


def machine_and_libraries() -> str:
    """The shared machine line (maac_sb3.common.machine) plus what the scripted controllers run on."""
    import numba

    return f"{machine_line()}, no GPU; numpy {np.__version__}, numba {numba.__version__}"


def write(rows, speed, n_agents, ga, args, elapsed):
    RESULTS.mkdir(exist_ok=True)
    with open(RESULTS / "baselines.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    cmd = "python benchmarks/baselines.py" + (" --quick" if args.quick else "") + (" --full-ga" if args.full_ga else "")
    lines = [
        "# Scripted baselines: sanity and speed", "",
        f"Written by `{cmd}` on {time.strftime('%Y-%m-%d')}: {machine_and_libraries()}; NUMBA_NUM_THREADS="
        f"{os.environ.get('NUMBA_NUM_THREADS', 'default')}; {elapsed:.0f} s in all. The machine is shared, "
        "so timings are indicative.", "",
        f"## Resources collected (mean +- 95 % CI over {rows[0]['n']} seeded episodes, the same layouts for "
        "every controller; 6 agents, 256 resources, velocity actions at 0.17 m/step)", "",
    ]
    names = list(dict.fromkeys(r["controller"] for r in rows))
    steps = sorted({r["step"] for r in rows})
    lines += ["| controller | " + " | ".join(f"{lay} @1000" for lay in LAYOUTS) + " |",
              "|---|" + "---:|" * len(LAYOUTS)]
    cell = {(r["layout"], r["controller"], r["step"]): r for r in rows}
    for name in names:
        vals = [cell[(lay, name, 1000)] for lay in LAYOUTS]
        lines.append(f"| {name} | " + " | ".join(f"{v['mean']:.1f} +- {v['ci95']:.1f}" for v in vals) + " |")
    for lay in LAYOUTS:
        lines += ["", f"### {lay}: collected at every 100 steps (mean)", "",
                  "| controller | " + " | ".join(str(s) for s in steps) + " |", "|---|" + "---:|" * len(steps)]
        for name in names:
            lines.append(f"| {name} | " + " | ".join(f"{cell[(lay, name, s)]['mean']:.1f}" for s in steps) + " |")
    lines += ["", f"## Throughput on one batched ForagingVecEnv of {args.worlds} worlds (one GA batch: 50 x 8)", "",
              "| controller | env-steps/s | agent-steps/s |", "|---|---:|---:|"]
    for name, v in speed.items():
        lines.append(f"| {name} | {v:,.0f} | {v * n_agents:,.0f} |")
    lines += ["", "## Projected wall time of the full default GA (50 individuals x 20 generations x 8 episodes "
              "x 1000 steps)", "",
              f"Measured: {ga['measured_generations']} real generation(s) of `CPFA.learn` (journal-file storage, "
              f"50 trials x 8 episodes of {ga['steps']} steps each): {ga['seconds']:.1f} s, i.e. "
              f"{ga['per_generation_1000']:.1f} s per 1000-step generation.", "",
              f"**Projected full GA: {ga['projected_full']:.0f} s ({ga['projected_full'] / 60:.1f} min)**; target "
              "<= 15 min on 2 cores.", ""]
    if ga["tuned"] is not None:
        t = ga["tuned"]
        lines += [f"The full GA ran for real here (semi-clustered): best trial fitness {ga['best']:.1f}; its "
                  f"parameters collect {t['collected'][0]:.1f} +- {t['collected'][1]:.1f} on the semi-clustered "
                  "sanity seeds above. "
                  "Best parameters: " + ", ".join(f"{k} = {v:.4g}" for k, v in t["params"].items()) + ".", ""]
    (RESULTS / "baselines.md").write_text("\n".join(lines))
    print("\n".join(lines))


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--quick", action="store_true", help="10 episodes per cell and shorter timing runs")
    p.add_argument("--episodes", type=int, default=None, help="episodes per cell (default 20; --quick 10)")
    p.add_argument("--full-ga", action="store_true", help="run the whole default GA instead of projecting it")
    p.add_argument("--worlds", type=int, default=400, help="worlds in the throughput run (default 400)")
    args = p.parse_args(argv)
    n = args.episodes or (10 if args.quick else 20)
    if n < 10:
        sys.exit("--episodes must be >= 10")
    t0 = time.perf_counter()
    rows = sanity(n)
    speed, n_agents = throughput(args.worlds, 200 if args.quick else 500)
    ga = ga_projection(args.quick, args.full_ga, n)
    write(rows, speed, n_agents, ga, args, time.perf_counter() - t0)


if __name__ == "__main__":
    main()
