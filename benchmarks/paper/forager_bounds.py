"""How much a forager that searches can collect at all with our robots: an omniscient one beside the best script.

    python benchmarks/paper/forager_bounds.py [--episodes 20]

Issue 16 asks a learned forager for 170 by step 1000 on semi-clustered, 80 % of the physical ceiling that the
evaluator reports (maac_sb3/common/ceiling.py: straight-line round trips at full speed from the nest, nearest
resources first, no acceleration, no teammates in the way). That ceiling is not what MAAC's robots can reach: they
move by five discrete accelerations with MPE's damping and speed cap, bump into each other and must find what they
collect. This measures two controllers with exactly the robots' actions, speed and physics on the test worlds:

* **omniscient**: reads the world's state (never a policy's observation): every empty robot heads for the nearest
  resource on the ground that no lower-numbered teammate has claimed this step, every holding robot for the nest.
  It never searches: what it collects bounds what a forager with these robots and its steering gets from knowing
  everything;
* **reactive + plan**: the reactive forager (maac_sb3.scripted.Reactive) with the world option ``search_plan``,
  which senses as the robots do and follows its plan's waypoint when it senses nothing; the forager the MAAC
  rows of docs/results.md §6 are cloned from;
* **reactive + plan + site return**: the same in a world with ``site_memory`` and ``site_forget_m`` (0.3 or 0.5 m,
  chosen on 30 validation worlds of semi-clustered, seeds 20000 onwards, by the lookahead forager): a robot that
  neither holds nor senses goes back to its last pick-up site if it sensed at least 3 others there, until the
  world forgets the site found empty;
* **reactive + chosen plan + site return**: the same with the plan's track spacing, hit radius and orientation
  (world options ``search_plan_gap_m``, ``search_plan_hit_m`` and ``search_plan_rotate``: each robot's spiral
  turned by a quarter turn more than the last robot's, so that they set out north, east, south and west) chosen
  for this forager on 100 validation worlds; the defaults were chosen for the axis-rule forager without site
  return (benchmarks/paper/search_plan_diagnostic.py).

The first two each with two steerings, the site-returning ones with lookahead only: the axis rule (each move along
the axis of the larger offset to the goal) and one step of lookahead (maac_sb3.scripted.reactive.lookahead_moves:
the move whose next position, from the robot's velocity under the world's damping and speed cap, lies nearest the
goal's zone); the reactive forager with lookahead is ``maac_sb3.scripted.Lookahead``.

Only ``site_forget_m`` and the chosen plan are chosen, on the validation worlds; the controllers are fixed, and the
test worlds choose nothing. Writes benchmarks/results/paper/forager_bounds.{md,csv}.
"""

from __future__ import annotations

import numpy as np

from benchmarks.paper import common as C
from maac_sb3.scripted.reactive import HOME, RESOURCE, Lookahead, Reactive, axis_moves, lookahead_moves

CONTROLLERS = ("omniscient, axis rule", "omniscient, lookahead", "reactive + plan, axis rule",
               "reactive + plan, lookahead", "reactive + plan + site return, lookahead",
               "reactive + chosen plan + site return, lookahead")
FORGET_M = (0.3, 0.5)  # site_forget_m settings the site-returning forager is tried with on the validation worlds
SELECT_WORLDS = 30  # validation worlds for that choice (the differences are a few resources: 10 worlds are too few)
PLAN_GAPS_M = (0.3, 0.4, 0.5, 0.6, 0.75, 1.0, 1.25, 1.5, 1.75, 2.0, 2.5)  # search_plan_gap_m settings for the plan
PLAN_HIT_SHARES = (0.5, 0.8, 0.9, 0.95)  # search_plan_hit_m as a share of the gap
PLAN_ROTATE = (False, True)  # search_plan_rotate settings tried for the chosen plan
PLAN_WORLDS = 100  # validation worlds for the plan's choice (near its top, cells differ by a resource or less)


class Omniscient:
    """Greedy nearest-resource steering from the world's state (a diagnostic, not a policy: it reads ``venv``'s
    state, which no observation carries); ``lookahead`` steers as :class:`Lookahead` does, towards the nest after a
    resource and towards the nearest resource on the ground after the nest; ``steer`` replaces that steering (a
    function with ``lookahead_moves``' arguments)."""

    def __init__(self, venv, lookahead: bool, steer=lookahead_moves):
        self.venv, self.lookahead, self.steer = venv, lookahead, steer

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        st = self.venv.world.state
        B, N = st.held.shape
        home = -st.pos.astype(np.float64)
        goal, after = home.copy(), home.copy()  # holding (or nothing left): home
        kind = np.where(st.held >= 0, HOME, RESOURCE)
        for b in range(B):
            ground = np.flatnonzero(st.res_status[b] == 0)
            free = np.ones(ground.size, bool)
            for i in range(N):
                offset = st.res_pos[b][ground] - st.pos[b, i]
                if st.held[b, i] >= 0:
                    if ground.size:
                        after[b, i] = offset[np.argmin(np.hypot(offset[:, 0], offset[:, 1]))]
                    continue
                if not free.any():
                    kind[b, i] = HOME
                    continue
                dist = np.where(free, np.hypot(offset[:, 0], offset[:, 1]), np.inf)
                k = int(np.argmin(dist))
                free[k] = False
                goal[b, i] = offset[k]
        if self.lookahead:
            vel = st.vel.astype(np.float64)
            return self.steer(self.venv.config, goal, kind, after, vel), state
        return axis_moves(goal), state


def plan_label(plan) -> str:
    """``gap 0.4 m, hit 0.38 m[, turned]`` for a plan (gap, hit, rotate)."""
    return f"gap {plan[0]} m, hit {plan[1]} m" + (", turned" if plan[2] else "")


def measure(controller: str, env_id: str, seeds, forget_m: float = 0.0, plan=None) -> dict:
    from maac_sb3.common.evaluation import run_episodes
    from maac_sb3.common.vec_env import ForagingVecEnv
    from mpe_foraging.lookup import config_for

    site = dict(site_memory=True, site_forget_m=forget_m) if "site return" in controller else {}
    if "chosen plan" in controller:
        site.update(search_plan_gap_m=plan[0], search_plan_hit_m=plan[1], search_plan_rotate=plan[2])
    config = config_for(env_id, max_steps=C.MAX_STEPS, search_plan=True, **site)
    venv = ForagingVecEnv(len(seeds), config=config)
    lookahead = controller.endswith("lookahead")
    if controller.startswith("omniscient"):
        model = Omniscient(venv, lookahead)
    else:
        model = (Lookahead if lookahead else Reactive)(config=config)
    res = run_episodes(model, seeds, env=venv, config=config)
    return {"collected": res.collected_at[:, -1], "ceiling": res.ceiling_at[:, -1],
            "agent_collisions": res.agent_collisions}


def run(episodes: int = C.EPISODES) -> str:
    from maac_sb3.common.machine import machine_line

    from maac_sb3.common.seeds import validation_seeds

    val = validation_seeds(SELECT_WORLDS)
    semi = C.LAYOUT_IDS["semi-clustered"]
    choice = {f: float(np.mean(measure(CONTROLLERS[-2], semi, val, f)["collected"])) for f in FORGET_M}
    no_return = float(np.mean(measure("reactive + plan, lookahead", semi, val)["collected"]))
    forget_m = max(choice, key=choice.get)
    plan_val = validation_seeds(PLAN_WORLDS)
    plans = {(g, round(g * s, 3), r): float(np.mean(measure(CONTROLLERS[-1], semi, plan_val, forget_m,
                                                              (g, round(g * s, 3), r))["collected"]))
             for r in PLAN_ROTATE for g in PLAN_GAPS_M for s in PLAN_HIT_SHARES}
    plan = max(plans, key=plans.get)
    seeds = C.SEED + np.arange(episodes)
    cells = {(c, layout): measure(c, env_id, seeds, forget_m, plan) for c in CONTROLLERS
             for layout, env_id in C.LAYOUT_IDS.items()}
    C.write_csv(C.RESULTS / "forager_bounds.csv", [
        {"controller": c, "layout": layout, "collected": float(np.mean(v["collected"])),
         "ceiling": float(np.mean(v["ceiling"])), "agent_collisions": float(np.mean(v["agent_collisions"]))}
        for (c, layout), v in cells.items()])
    lines = [f"`python benchmarks/paper/forager_bounds.py --episodes {episodes}` on {machine_line()}.", "",
             f"Choosing `site_forget_m` on {SELECT_WORLDS} validation worlds ({semi}, seeds {val[0]}..{val[-1]}), "
             "the lookahead forager with the plan and site return: "
             + ", ".join(f"{f} m {v:.1f}" for f, v in choice.items())
             + f" (without site return {no_return:.1f}); chosen: {forget_m} m.", "",
             f"Choosing the plan for that forager on {PLAN_WORLDS} validation worlds ({semi}, seeds {plan_val[0]}.."
             f"{plan_val[-1]}): collected by step {C.MAX_STEPS}, mean over the worlds, for each track spacing "
             "(`search_plan_gap_m`), hit radius (`search_plan_hit_m`, as a share of the spacing) and orientation "
             f"(`search_plan_rotate`: turned or not); chosen: {plan_label(plan)} (the world's defaults, 0.5 m, "
             "0.25 m and not turned, were chosen for the axis-rule "
             "forager without site return).", "",
             "| gap \\ hit | " + " | ".join(f"{s:g} x gap" for s in PLAN_HIT_SHARES) + " |",
             "|---|" + "---:|" * len(PLAN_HIT_SHARES),
             *(f"| {g} m{', turned' if r else ''} | "
               + " | ".join(f"{plans[g, round(g * s, 3), r]:.1f}" for s in PLAN_HIT_SHARES) + " |"
               for r in PLAN_ROTATE for g in PLAN_GAPS_M), "",
             f"{C.seeds_line(episodes)} Collected by step {C.MAX_STEPS} (mean ± 95 % CI), its share of each episode's "
             "physical ceiling, and agent collisions per episode; every controller with MAAC's discrete actions, "
             "speed and physics.", "",
             "| controller | " + " | ".join(C.LAYOUT_IDS) + " |", "|---|" + "---:|" * len(C.LAYOUT_IDS)]
    for c in CONTROLLERS:
        row = []
        for layout in C.LAYOUT_IDS:
            v = cells[c, layout]
            share = 100 * np.mean(v["collected"] / np.maximum(v["ceiling"], 1))
            row.append(f"{C.pm(v['collected'])} ({share:.0f} %; {np.mean(v['agent_collisions']):.0f})")
        label = c.replace("chosen plan", f"plan ({plan_label(plan)})")
        lines.append(f"| {label} | " + " | ".join(row) + " |")
    ceiling = " | ".join(f"{np.mean(cells[CONTROLLERS[0], layout]['ceiling']):.1f}" for layout in C.LAYOUT_IDS)

    def mean(c, layout):
        return np.mean(cells[c, layout]["collected"])

    def share(steer, layout):
        return 100 * mean(f"reactive + plan, {steer}", layout) / mean(f"omniscient, {steer}", layout)

    shares = {steer: ", ".join(f"{layout} {share(steer, layout):.0f} %" for layout in C.LAYOUT_IDS)
              for steer in ("axis rule", "lookahead")}
    lines += [f"| physical ceiling | {ceiling} |", "",
              "The script's share of the omniscient controller's collection, with the same steering, is what its "
              f"search costs: with the axis rule {shares['axis rule']}; with lookahead {shares['lookahead']}."]
    return C.write_md(C.RESULTS / "forager_bounds.md", "What a forager with our robots collects when it knows "
                      "everything", lines)


if __name__ == "__main__":
    C.cli(run, __doc__)
