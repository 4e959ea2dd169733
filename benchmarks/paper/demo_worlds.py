"""Where MAAC's demonstrations should run, and from which forager: cloned actors, before any update.

    python benchmarks/paper/demo_worlds.py [--episodes 10]

MAAC's option ``demonstrator="reactive"`` (docs/maac.md) stores the reactive forager's transitions
(maac_sb3/scripted/reactive.py: home when holding, else the nearest sensed resource, else its search plan's
waypoint) and clones the actors from them. This asks in which world the demonstrations should run, on the
preset's networks (seed 0, 200k demonstration transitions, 10 cloning passes, 12 envs, the training seeds), in
the world of the grid row n48_plan (48 resources, 100-step episodes, the search plan):

* ``training world``: the demonstrations in that world itself;
* ``256 resources, 1000 steps``: the same robots in the test world's resource count and episode length
  (``demo_env_kwargs``; still on training seeds);
* the same from the lookahead forager (``demonstrator="lookahead"``: the reactive forager's goals, each move the
  one whose next position, from the robot's velocity, lies nearest its goal's zone).

Each cloned model acts by argmax and by sampling on the validation worlds (semi-clustered, 256 resources,
1000-step episodes, seeds 20000..20009; nothing here touches the test worlds), beside the reactive forager itself.
Writes benchmarks/results/paper/demo_worlds.{md,csv}.
"""

from __future__ import annotations

import numpy as np

from benchmarks.paper import common as C
from maac_sb3.common.seeds import VALIDATION_EPISODES, validation_seeds

ENV_ID = "ForagingSemiClustered-v0"
TRAINING_WORLD = dict(n_resources=48, max_steps=100, search_plan=True)  # the grid row n48_plan's
TEST_SIZED = dict(n_resources=256, max_steps=1000)
DEMOS = {"reactive forager, training world": ("reactive", None),  # label: (demonstrator, demo_env_kwargs)
         "reactive forager, 256 resources, 1000 steps": ("reactive", TEST_SIZED),
         "lookahead forager, 256 resources, 1000 steps": ("lookahead", TEST_SIZED)}
DEMO_TRANSITIONS, DEMO_EPOCHS, N_ENVS, SEED = 200_000, 10, 12, 0


def cloned(demonstrator: str, demo_env_kwargs: dict | None):
    """A preset-sized MAAC whose actors are cloned from ``demonstrator``'s demonstrations (no MAAC update)."""
    from maac_sb3 import MAAC
    from maac_sb3.common.vec_env import ForagingVecEnv

    env = ForagingVecEnv(N_ENVS, ENV_ID, seed=SEED, **TRAINING_WORLD)
    model = MAAC("MlpPolicy", env, seed=SEED, demonstrator=demonstrator, demo_transitions=DEMO_TRANSITIONS,
                 demo_epochs=DEMO_EPOCHS, demo_env_kwargs=demo_env_kwargs, buffer_size=DEMO_TRANSITIONS + 1000,
                 optimize_memory_usage=True)
    model.demonstrate()
    return model


def run(episodes: int = VALIDATION_EPISODES) -> str:
    from maac_sb3.common.evaluation import run_episodes
    from maac_sb3.scripted import Lookahead, Reactive
    from mpe_foraging.lookup import config_for

    seeds = validation_seeds(episodes)
    world = config_for(ENV_ID, max_steps=C.MAX_STEPS, search_plan=True)
    itself = {name: run_episodes(cls(config=world), seeds, config=world).collected
              for name, cls in (("reactive", Reactive), ("lookahead", Lookahead))}
    rows, csv_rows = [], [{"demonstrations": f"(the {name} forager itself)", "accuracy": "", "mode": "",
                           "collected": float(np.mean(c))} for name, c in itself.items()]
    for label, (demonstrator, kwargs) in DEMOS.items():
        model = cloned(demonstrator, kwargs)
        cells = {}
        for mode, deterministic in (("argmax", True), ("sampled", False)):
            cells[mode] = run_episodes(model, seeds, config=world, deterministic=deterministic).collected
            csv_rows.append({"demonstrations": label, "accuracy": model.demo_accuracy, "mode": mode,
                             "collected": float(np.mean(cells[mode]))})
        rows.append((label, model.demo_accuracy, cells))
    C.write_csv(C.RESULTS / "demo_worlds.csv", csv_rows)
    from maac_sb3.common.machine import machine_line

    lines = [f"`python benchmarks/paper/demo_worlds.py --episodes {episodes}` on {machine_line()}.", "",
             f"Actors cloned from {DEMO_TRANSITIONS:,} transitions of a scripted forager ({DEMO_EPOCHS} passes, "
             f"seed {SEED}, {N_ENVS} envs), no MAAC update, in the training world of n48_plan (48 resources, "
             f"100-step episodes, the search plan). Collected by step {C.MAX_STEPS} on the validation worlds "
             f"({ENV_ID}, 256 resources, seeds {seeds[0]}..{seeds[-1]}), mean ± 95 % CI over the episodes.", "",
             "| demonstrations in | cloning accuracy | argmax | sampled |", "|---|---:|---:|---:|"]
    for label, acc, cells in rows:
        lines.append(f"| {label} | {100 * acc:.1f} % | {C.pm(cells['argmax'])} | {C.pm(cells['sampled'])} |")
    lines += ["", f"The foragers themselves: reactive {C.pm(itself['reactive'])}, lookahead "
              f"{C.pm(itself['lookahead'])}. The cloning accuracy is the share of the last pass's actions the actors "
              "predicted by argmax."]
    return C.write_md(C.RESULTS / "demo_worlds.md", "Where MAAC's demonstrations run", lines)


if __name__ == "__main__":
    import argparse

    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--episodes", type=int, default=VALIDATION_EPISODES, help="validation worlds (default 10)")
    print(run(p.parse_args().episodes))
