"""What a search plan is worth to a forager that senses: the world option ``search_plan`` tried by a script.

    python benchmarks/paper/search_plan_diagnostic.py [--episodes 20]

DDSA's robots find only what they drive over (0.1 m of reach), so its spirals are 0.18 m apart. A robot that
senses resources 0.85 m away, as every robot in our world does, can sweep a far coarser spiral. The world option
``search_plan`` (docs/environment.md, Observation) gives each robot the offset to its next waypoint on DDSA's
interleaved spirals at a coarser spacing; this asks whether following it pays before a policy is trained with it.
The controller is the reactive reference of maac_traps.py (MAAC's discrete actions and speed: home when holding,
else the nearest sensed resource), which, when it neither holds nor senses anything, takes a random move without
the plan and heads for its waypoint with it.

1. The plan's spacing and hit radius are chosen on the validation worlds (seeds 20000..20009, semi-clustered):
   the grid below, each cell the mean over the validation episodes.
2. The chosen setting, and the reactive controller without a plan, on the test worlds of every layout (seeds
   1000..1019), beside the committed CPFA and DDSA; nothing is chosen on them.

Writes benchmarks/results/paper/search_plan_diagnostic.{md,csv}.
"""

from __future__ import annotations

import numpy as np

from benchmarks.paper import common as C
from maac_sb3.scripted.reactive import Reactive
from maac_sb3.common.seeds import VALIDATION_EPISODES, validation_seeds

GAPS_M = (0.5, 0.75, 1.0, 1.25, 1.5)
HITS_M = (0.1, 0.25, 0.5)
SELECT_ENV = C.LAYOUT_IDS["semi-clustered"]
LAYOUTS = {**C.LAYOUT_IDS, "blocks": C.BLOCKS_ID}


def measure(env_id: str, seeds, plan: tuple[float, float] | None) -> dict:
    """The reactive controller on 1000-step episodes of ``env_id`` (with the plan (gap, hit) when given)."""
    from maac_sb3.common.evaluation import run_episodes
    from mpe_foraging.lookup import config_for

    world = {"search_plan": True, "search_plan_gap_m": plan[0], "search_plan_hit_m": plan[1]} if plan else {}
    config = config_for(env_id, max_steps=C.MAX_STEPS, **world)
    res = run_episodes(Reactive(config=config), seeds, config=config)
    return {"collected": res.collected, "agent_collisions": res.agent_collisions}


def baseline(name: str, env_id: str) -> dict | None:
    if not C.available(name):
        return None
    res = C.evaluate(name, env_id)
    return {"collected": res.collected, "agent_collisions": res.agent_collisions}


def run(episodes: int = C.EPISODES) -> str:
    val = validation_seeds(VALIDATION_EPISODES)
    grid = {(g, h): float(np.mean(measure(SELECT_ENV, val, (g, h))["collected"])) for g in GAPS_M for h in HITS_M
            if h < g}  # a hit radius as wide as the gap would pass the next waypoint at once (not allowed)
    best = max(grid, key=grid.get)
    no_plan_val = float(np.mean(measure(SELECT_ENV, val, None)["collected"]))
    test = C.SEED + np.arange(episodes)
    rows, csv_rows = [], [{"stage": "validation", "controller": f"reactive + plan (gap {g}, hit {h})",
                           "layout": "semi-clustered", "collected": v} for (g, h), v in grid.items()]
    controllers = [(f"reactive + plan (gap {best[0]} m, hit {best[1]} m)", lambda e: measure(e, test, best)),
                   ("reactive, random search (no plan)", lambda e: measure(e, test, None)),
                   ("DDSA", lambda e: baseline("ddsa", e)),
                   ("CPFA (GA-tuned on semi-clustered)", lambda e: baseline("cpfa_semi", e))]
    for label, fn in controllers:
        cells = {layout: fn(env_id) for layout, env_id in LAYOUTS.items()}
        if any(c is None for c in cells.values()):
            continue
        rows.append((label, cells))
        for layout, c in cells.items():
            csv_rows.append({"stage": "test", "controller": label, "layout": layout,
                             "collected": float(np.mean(c["collected"])),
                             "agent_collisions": float(np.mean(c["agent_collisions"]))})
    C.write_csv(C.RESULTS / "search_plan_diagnostic.csv", csv_rows)
    from maac_sb3.common.machine import machine_line

    lines = [f"`python benchmarks/paper/search_plan_diagnostic.py --episodes {episodes}` on {machine_line()}.", "",
             f"1. Choosing the plan on the validation worlds ({SELECT_ENV}, seeds {val[0]}..{val[-1]}, "
             f"{C.MAX_STEPS}-step episodes): collected by the reactive controller with the plan, mean over the "
             f"episodes (without a plan: {no_plan_val:.1f}).", "",
             "| gap \\ hit | " + " | ".join(f"{h} m" for h in HITS_M) + " |",
             "|---|" + "---:|" * len(HITS_M)]
    for g in GAPS_M:
        lines.append(f"| {g} m | " + " | ".join(
            "–" if (g, h) not in grid else f"**{grid[g, h]:.1f}**" if (g, h) == best else f"{grid[g, h]:.1f}"
            for h in HITS_M) + " |")
    lines += ["", f"2. On the test worlds: {C.seeds_line(episodes)} Collected by step {C.MAX_STEPS} (agent "
              "collisions per episode).", "",
              "| controller | " + " | ".join(LAYOUTS) + " |", "|---|" + "---:|" * len(LAYOUTS)]
    for label, cells in rows:
        lines.append(f"| {label} | " + " | ".join(
            f"{C.pm(c['collected'])} ({np.mean(c['agent_collisions']):.0f})" for c in cells.values()) + " |")
    lines += ["", "The reactive controllers act on the observation alone (MAAC's discrete actions and speed); "
              "CPFA and DDSA are the committed models, with their velocity actions. The plan is the world option "
              "`search_plan` (docs/environment.md): each robot observes the offset to its next waypoint."]
    return C.write_md(C.RESULTS / "search_plan_diagnostic.md", "A search plan for a sensing forager", lines)


if __name__ == "__main__":
    C.cli(run, __doc__)
