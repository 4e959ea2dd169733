"""The world's two kernel builds, this checkout against another revision: numba's first compile and the speed.

    python benchmarks/world_builds.py [--against REV] [--pairs 2]

The step of B worlds has a serial build (used below 32 worlds: the 12 worlds of a training, a single gym env) and
a parallel one (a prange over chunks of 16 worlds). Each pair of alternating fresh processes, before and after:

* **first compile**: a fresh interpreter with an empty numba cache (as on a clean clone, CI's case) resets and
  steps a serial world, then a parallel one; the seconds of each first call (the reset includes the layouts' and
  the observation kernels' compile);
* **speed**: a second interpreter on the now-warm cache, env-steps/s of the serial build at B = 12 and 64 on one
  thread, and of the parallel build at B = 1024 on one and two numba threads (the default semi-clustered world,
  random actions after 200 steps; median of 5 runs of ~0.4 s).

Writes benchmarks/results/world_builds.md. Time it on a quiet machine (pause a training run first).
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
from pathlib import Path

from benchmarks.checkouts import ROOT, run_in, worktree
from maac_sb3.common.machine import code_version, load_average, machine_line

RESULTS = ROOT / "benchmarks" / "results"
BEFORE = "d0491dc"  # the last commit with the whole step body inside each build's prange loop

# self-contained, so that it runs on the code of any revision with ForagingWorld(config, B, parallel=...)
COMPILE = r"""
import time
import numpy as np
from mpe_foraging import ForagingWorld, make_config
cfg = make_config(layout="semi_clustered")
out = []
for parallel in (False, True):
    world = ForagingWorld(cfg, 64, parallel=parallel)
    t = time.perf_counter()
    world.reset(np.arange(64))
    out.append(time.perf_counter() - t)
    t = time.perf_counter()
    world.step(np.zeros((64, cfg.n_agents), np.int64))
    out.append(time.perf_counter() - t)
print("RESULT", *(f"{x:.2f}" for x in out))
"""

SPEED = r"""
import statistics, time, warnings
warnings.simplefilter("ignore")
import numba
import numpy as np
from mpe_foraging import ForagingWorld, make_config
cfg = make_config(layout="semi_clustered")
out = []
for threads, batch, parallel in ((1, 12, False), (1, 64, False), (1, 1024, True), (2, 1024, True)):
    numba.set_num_threads(threads)
    world = ForagingWorld(cfg, batch, parallel=parallel)
    rng = np.random.default_rng(0)
    world.reset(rng.integers(0, 2**62, batch))
    pool = [rng.integers(0, 5, (batch, cfg.n_agents)) for _ in range(32)]
    for k in range(200):
        world.step(pool[k & 31])
    rates = []
    for _ in range(5):
        n, t = 0, time.perf_counter()
        while time.perf_counter() - t < 0.4:
            world.step(pool[n & 31])
            n += 1
        rates.append(n * batch / (time.perf_counter() - t))
    out.append(statistics.median(rates))
print("RESULT", *(f"{x:.0f}" for x in out))
"""

COMPILE_COLS = ("serial reset", "serial step", "parallel reset", "parallel step")
SPEED_COLS = ("serial B=12, 1 thread", "serial B=64, 1 thread", "parallel B=1024, 1 thread",
              "parallel B=1024, 2 threads")


def measure(root: Path) -> tuple[list[float], list[float]]:
    """First-compile seconds and env-steps/s of checkout ``root``, in two fresh interpreters sharing a new cache."""
    with tempfile.TemporaryDirectory() as cache:
        env = {"NUMBA_CACHE_DIR": cache}
        result = lambda out: [float(x) for x in next(li for li in out.splitlines()  # noqa: E731
                                                     if li.startswith("RESULT")).split()[1:]]
        return result(run_in(root, COMPILE, env=env)), result(run_in(root, SPEED, env=env))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--against", default=BEFORE, help=f"git revision to compare with (default {BEFORE})")
    p.add_argument("--pairs", type=int, default=2, help="alternating before-and-after pairs of processes")
    args = p.parse_args()
    load = load_average()
    rev = code_version()["commit"][:7]  # this checkout's HEAD, as every run's manifest records it
    rows: dict[str, list[tuple[list[float], list[float]]]] = {"before": [], "after": []}
    with worktree(args.against) as old:
        for _ in range(args.pairs):
            rows["before"].append(measure(old))
            rows["after"].append(measure(ROOT))
    lines = ["# The world's kernel builds: first compile and speed, before and after", "",
             f"`python benchmarks/world_builds.py --against {args.against}` at {rev} on {machine_line()}; load "
             f"average before the run {load}, after it {load_average()} (it includes this benchmark's own "
             f"processes). Alternating fresh processes, {args.pairs} pairs.", "",
             "First compile, seconds (empty numba cache, as on a clean clone):", "",
             "| run | code at | " + " | ".join(COMPILE_COLS) + " | total |", "|---|---|" + "---:|" * 5]
    for k in range(args.pairs):
        for label, code in (("before", args.against), ("after", rev)):
            c = rows[label][k][0]
            lines.append(f"| {label} {k + 1} | {code} | " + " | ".join(f"{x:.1f}" for x in c) + f" | {sum(c):.1f} |")
    lines += ["", "Env-steps/s on the warm cache (median of 5 runs of ~0.4 s):", "",
              "| run | code at | " + " | ".join(SPEED_COLS) + " |", "|---|---|" + "---:|" * 4]
    for k in range(args.pairs):
        for label, code in (("before", args.against), ("after", rev)):
            lines.append(f"| {label} {k + 1} | {code} | " + " | ".join(f"{x:,.0f}" for x in rows[label][k][1]) + " |")
    mean = {label: ([statistics.mean(sum(r[0]) for r in rows[label])] +
                    [statistics.mean(r[1][j] for r in rows[label]) for j in range(len(SPEED_COLS))])
            for label in rows}
    change = [100 * (a / b - 1) for a, b in zip(mean["after"][1:], mean["before"][1:])]
    lines += ["", f"Mean first compile: {mean['before'][0]:.0f} s before, {mean['after'][0]:.0f} s after. "
              "Speed, after against before: " + ", ".join(f"{name} {c:+.0f} %" for name, c in zip(SPEED_COLS, change))
              + "."]
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "world_builds.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
