"""What the team map (world option ``team_map``) costs a world step: the serial kernel at B = 1024 on the default
semi-clustered world, random discrete actions, with the option off and on, timed alternately in one process (best
of 6 repetitions of 50 steps each), so a busy machine slows both alike.

    python benchmarks/team_map_cost.py      -> prints a table, writes benchmarks/results/team_map_cost.md
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from maac_sb3.common.machine import load_average, machine_line
from mpe_foraging import ForagingWorld, make_config

RESULTS = Path(__file__).resolve().parent / "results"
B, STEPS, REPEATS = 1024, 50, 6


def main() -> None:
    worlds = {on: ForagingWorld(make_config(team_map=on), B, parallel=False) for on in (False, True)}
    actions = np.random.default_rng(0).integers(0, 5, (STEPS, B, 6))
    for world in worlds.values():  # compile and warm up
        world.reset(np.arange(B))
        world.step(actions[0])
    best = {on: float("inf") for on in worlds}
    load = load_average()
    for _ in range(REPEATS):
        for on, world in worlds.items():
            t = time.perf_counter()
            for a in actions:
                world.step(a)
            best[on] = min(best[on], (time.perf_counter() - t) / STEPS)
    rows = [f"| {'on' if on else 'off'} | {best[on] * 1e3:.2f} | {B / best[on]:,.0f} |" for on in worlds]
    lines = ["# The team map's cost per world step", "",
             f"Machine: {machine_line()}; load average before the run {load[0]} / {load[1]} / {load[2]} (1 / 5 / 15 "
             "min). Serial kernel, B = 1024, default semi-clustered world, random discrete actions; best of "
             f"{REPEATS} x {STEPS} steps, the two settings alternating.", "",
             "| team_map | ms per step of 1024 worlds | env-steps/s |", "|---|---:|---:|", *rows, "",
             f"The map costs {100 * (best[True] / best[False] - 1):.0f} % of a world step.", "",
             "`python benchmarks/team_map_cost.py`"]
    text = "\n".join(lines) + "\n"
    print(text)
    (RESULTS / "team_map_cost.md").write_text(text)


if __name__ == "__main__":
    main()
