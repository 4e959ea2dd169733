"""Why MAAC's argmax collects far less than its sampled policy: robots that trap themselves.

    python benchmarks/paper/maac_traps.py [--episodes 20]

A MAAC actor has no memory: its action is a function of what it observes now. Acting by argmax, a robot that
stands still and chooses "no-op" sees the same observation next step and chooses it again, for as long as nothing
else moves near it; a short back-and-forth can close on itself the same way. Sampling its policy breaks such loops.
This measures how much of a 1000-step test episode the robots spend that way, for the 256-resource maac_semi and for
each training-world grid row's best-on-validation snapshot (seed 0, benchmarks/paper/models/grid/), by argmax
and by sampling, beside CPFA and DDSA, on ForagingSemiClustered-v0's test worlds (seeds 1000..1019):

* `trapped`: of the 50-step windows (one starting every 10 steps) of every robot, the share in which the robot
  stays within 0.3 m of its mean position over the window;
* `at rest`: robot-steps moving less than 5 mm; `no-op at rest`: of those, the share whose action was no-op;
* `longest rest`: the longest run of consecutive resting steps of any robot, in steps;
* `free & sensing`: robot-steps with nothing held and at least one resource in sensing range.

A reactive reference controller runs beside them (maac_sb3/scripted/reactive.py), with MAAC's discrete actions and
speed: a robot holding a resource heads home, one that senses a resource heads for the nearest, each along the axis
of the larger offset; one that does neither takes a uniformly random move each step. It is deterministic wherever
a MAAC robot traps itself, and never does.

The evaluator reads the world's state (the controllers never do). Writes benchmarks/results/paper/maac_traps.{md,csv}.
"""

from __future__ import annotations

import numpy as np

from benchmarks.paper import ablations as A
from benchmarks.paper import common as C
from maac_sb3.scripted.reactive import Reactive

ENV_ID = "ForagingSemiClustered-v0"
WINDOW, EVERY, RADIUS_M, REST_M = 50, 10, 0.3, 0.005


def measure(model, episodes: int, deterministic: bool, **world) -> dict:
    """The trap metrics of one controller on ``episodes`` test worlds (module docstring)."""
    from maac_sb3.common.evaluation import seed_worlds
    from maac_sb3.common.vec_env import ForagingVecEnv
    from mpe_foraging import ObservationLayout

    import torch as th

    th.manual_seed(0)  # the sampled rows draw their actions from torch's generator: the same draws every run
    env = ForagingVecEnv(episodes, ENV_ID, **{**world, "max_steps": C.MAX_STEPS})
    layout = ObservationLayout.from_config(env.config)
    seed_worlds(env, C.SEED + np.arange(episodes))
    obs = env.reset()
    path = [env.world.state.pos.copy()]
    rest = noop = free_sensing = 0
    discrete = env.config.action_mode == "discrete"  # action 0 is no-op
    streak = np.zeros(env.world.state.held.shape)
    longest, state, start = 0, None, np.ones(episodes, bool)
    for _ in range(C.MAX_STEPS):
        free_sensing += ((layout.sensed_resources(obs)[..., 0, 2] > 0) & (env.world.state.held < 0)).sum()
        actions, state = model.predict(obs, state=state, episode_start=start, deterministic=deterministic)
        obs, _, start, infos = env.step(actions)
        pos = env.world.state.pos.copy()
        still = np.linalg.norm(pos - path[-1], axis=-1) < REST_M
        path.append(pos)
        rest += still.sum()
        if discrete:
            noop += (still & (np.asarray(actions) == 0)).sum()
        streak = np.where(still, streak + 1, 0)
        longest = max(longest, int(streak.max()))
    path = np.array(path[:-1])  # the last step reset the worlds
    windows = [path[t:t + WINDOW] for t in range(0, len(path) - WINDOW + 1, EVERY)]
    trapped = np.mean([np.linalg.norm(w - w.mean(0), axis=-1).max(0) < RADIUS_M for w in windows])
    steps = C.MAX_STEPS * path.shape[1] * path.shape[2]
    return {"collected": float(np.mean([i["collected"] for i in infos])), "trapped_pct": 100 * float(trapped),
            "at_rest_pct": 100 * rest / steps, "noop_at_rest_pct": 100 * noop / max(rest, 1) if discrete else None,
            "longest_rest": longest, "free_sensing_pct": 100 * free_sensing / steps}


def grid_models() -> list[tuple[str, object, dict]]:
    """(label, policy, test world) of each seed-0 grid row's best-on-validation snapshot that is committed."""
    from maac_sb3.maac.snapshot import load_policy_snapshot

    out = []
    for name, mark in A.best_marks().items():
        if A.seed_group(name) != name:
            continue
        path = A.snapshots_dir() / f"{name}_{mark}.pt"
        if path.exists():
            snap = load_policy_snapshot(str(path))
            out.append((f"{name} ({mark // 1000}k)", snap, snap.meta.get("test_world", {})))
    return out


def run(episodes: int = C.EPISODES) -> str:
    from maac_sb3.harness.runs import load_for_predict

    n256 = C.N256 / "maac_semi.zip"  # the 256-resource paper run that §7 of docs/results.md measures
    maac = [("maac_semi (3.5M)", load_for_predict("maac", str(n256)), {})] if n256.exists() else []
    rows = []
    for label, model, world in maac + grid_models():
        for mode, deterministic in (("argmax", True), ("sampled", False)):
            rows.append({"controller": f"{label} {mode}", **measure(model, episodes, deterministic, **world)})
    rows.append({"controller": "reactive reference", **measure(Reactive(), episodes, True)})
    for label, name in (("CPFA", "cpfa_semi"), ("DDSA", "ddsa")):
        if C.available(name):
            rows.append({"controller": label, **measure(load_for_predict(C.RUNS[name].algo, str(C.model_path(name))),
                                                        episodes, True, action_mode="velocity")})
    C.write_csv(C.RESULTS / "maac_traps.csv", rows)
    last = C.SEED + episodes - 1
    lines = [f"{episodes} seeded {C.MAX_STEPS}-step episodes per row (world seeds {C.SEED}..{last}, the same for every "
             "controller); every column is a mean over the episodes and their robots.", "",
             "| controller | collected by 1000 | trapped | at rest | no-op at rest | longest rest (steps) | "
             "free & sensing |", "|---|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        noop = "–" if r["noop_at_rest_pct"] is None else f"{r['noop_at_rest_pct']:.0f} %"
        lines.append(f"| {r['controller']} | {r['collected']:.1f} | {r['trapped_pct']:.0f} % | "
                     f"{r['at_rest_pct']:.0f} % | {noop} | {r['longest_rest']} | {r['free_sensing_pct']:.0f} % |")
    lines += ["", "`trapped`: of every robot's 50-step windows (one every 10 steps), the share spent within 0.3 m of "
              "the window's mean position; `at rest`: robot-steps moving < 5 mm, and of those the share acting "
              "no-op; `free & sensing`: robot-steps with nothing held and a resource in range. Grid rows: each seed-0 "
              "row's best-on-validation snapshot (benchmarks/paper/models/grid/), in its test world."]
    return C.write_md(C.RESULTS / "maac_traps.md", "MAAC's argmax traps itself", lines)


if __name__ == "__main__":
    C.cli(run, __doc__)
