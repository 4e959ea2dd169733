"""Where MAAC's 1000-step test episodes go wrong: what its robots sense and do, 100 steps at a time, beside DDSA.

    python benchmarks/paper/maac_horizon_diagnostic.py      # the 256-resource maac_semi (reproduce.py runs this)
    python benchmarks/paper/maac_horizon_diagnostic.py --model PATH.zip --label ckpt_500k --out NAME
        [--env-kwargs share_detections:True]

MAAC trains on 100-step episodes (the paper's schedule) and is tested on 1000-step ones. This runs the model,
both as the reference evaluates it (argmax) and sampling its policy, and DDSA on ForagingSemiClustered-v0
(world seeds 1000..1019) and reports, for each 100-step window: resources collected in that window, the share of
robot-steps that sense at least one resource, the robots' mean distance from the nest, the share of robot-steps
moving less than 2 cm, the share carrying a resource, and the mean distance from the nest of the resources
still on the ground. The evaluator reads the world's state here (the controllers never do). Writes
benchmarks/results/paper/<out>.md and .csv.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from benchmarks.paper import common as C
from maac_sb3.common import ForagingVecEnv
from maac_sb3.common.evaluation import seed_worlds
from maac_sb3.scripted import DDSA
from maac_sb3.evaluate import parse_env_kwargs
from maac_sb3.harness.runs import load_for_predict
from mpe_foraging import ObservationLayout

ENV_ID = "ForagingSemiClustered-v0"
WINDOW = 100


def trace(model, action_mode: str, episodes: int, deterministic: bool, **world) -> list[dict]:
    """One row per 100-step window, averaged over ``episodes`` seeded worlds and their robots."""
    env = ForagingVecEnv(episodes, ENV_ID, action_mode=action_mode, max_steps=C.MAX_STEPS, **world)
    cfg = env.config
    layout = ObservationLayout.from_config(cfg)
    seed_worlds(env, C.SEED + np.arange(episodes))
    obs = env.reset()
    state, start = None, np.ones(episodes, bool)
    sums = {k: 0.0 for k in ("sensing", "dist", "still", "holding", "free", "free_sensing", "pickups")}
    rows, before = [], 0.0
    held = np.full((episodes, cfg.n_agents), -1)
    for t in range(1, cfg.max_steps + 1):
        sensed = layout.sensed_resources(obs)[..., 0, 2] > 0  # the nearest slot is present: senses >= 1
        free_sensing = sensed & (held < 0)  # could go and pick one up
        actions, state = model.predict(obs, state=state, episode_start=start, deterministic=deterministic)
        obs, _, dones, infos = env.step(actions)
        start = dones
        s = env.world.state
        sums["sensing"] += sensed.mean()
        sums["dist"] += np.linalg.norm(s.pos, axis=-1).mean()
        sums["still"] += (np.linalg.norm(s.vel, axis=-1) * cfg.dt_s < 0.02).mean()
        sums["holding"] += (s.held >= 0).mean()
        sums["free"] += (held < 0).sum()
        sums["free_sensing"] += free_sensing.sum()
        sums["pickups"] += ((held < 0) & (s.held >= 0)).sum()
        held = np.where(dones[:, None], -1, s.held)
        if t % WINDOW == 0:
            collected = float(np.mean([i["collected"] for i in infos]))
            if dones.all():  # the last step reset the worlds: the ground is the next episode's
                left = float("nan")
            else:
                on_ground = s.res_status == 0
                r = np.linalg.norm(s.res_pos, axis=-1)
                left = float((r * on_ground).sum() / max(on_ground.sum(), 1))
            rows.append({"step": t, "collected_in_window": collected - before, "collected": collected,
                         "sensing_pct": 100 * sums["sensing"] / WINDOW, "dist_from_nest_m": sums["dist"] / WINDOW,
                         "still_pct": 100 * sums["still"] / WINDOW, "holding_pct": 100 * sums["holding"] / WINDOW,
                         "ground_dist_m": left, "pickups": sums["pickups"] / episodes,
                         # searching: of the robot-steps with nothing held, the share with a resource in range
                         "free_sensing_pct": 100 * sums["free_sensing"] / max(sums["free"], 1),
                         # robot-steps spent free with a resource in range, per pick-up: how long a robot that
                         # could pick one up takes to do it
                         "free_sensing_steps_per_pickup": sums["free_sensing"] / max(sums["pickups"], 1)})
            before = collected
            sums = {k: 0.0 for k in sums}
    return rows


COMMITTED_OUT = "maac_horizon_semi_3_5M"  # what reproduce.py writes from the 256-resource maac_semi (models/n256)


def run(episodes: int = C.EPISODES, model: str | None = None, label: str = "maac_semi", out: str = COMMITTED_OUT,
        world: dict | None = None) -> str:
    """The diagnostic of ``model`` (default: the committed maac_semi as it trained on 256 resources, which the
    diagnostic's text in docs/results.md §4 is about) beside DDSA; writes <out>.md/.csv."""
    model = str(C.N256 / "maac_semi.zip") if model is None else model
    world = dict(world or {})
    if not Path(model).exists():
        return f"(maac_horizon_diagnostic: no model {model}; train it first)"
    maac = load_for_predict("maac", model)
    runs = {f"{label} argmax": trace(maac, "discrete", episodes, True, **world),
            f"{label} sampled": trace(maac, "discrete", episodes, False, **world),
            "DDSA": trace(DDSA(ForagingVecEnv(1, ENV_ID, action_mode="velocity")), "velocity", episodes, True)}
    last = C.SEED + episodes - 1
    lines = [f"{episodes} seeded 1000-step episodes of {ENV_ID} (world seeds {C.SEED}..{last}); "
             f"every column is a mean over the {WINDOW}-step window, the worlds and their robots. "
             "`sensing`: robot-steps with at least one resource in sensing range; `still`: moving < 2 cm in "
             "the step; `holding`: carrying a resource; `ground`: mean distance from the nest of the resources "
             "still on the ground at the window's end (– at step 1000: the worlds have reset); `pick-ups`: per "
             "world; `free robots sensing`: of the robot-steps with nothing held, the share with a resource in "
             "range (how well the search finds resources); `steps free & sensing per pick-up`: robot-steps with no "
             "resource held and at least one in range, per pick-up (how long a robot that could pick one up "
             "takes to).", ""]
    csv_rows = []
    for name, rows in runs.items():
        lines += [f"**{name}**", "", "| steps | collected in window | collected so far | sensing | distance from nest "
                  "| still | holding | ground | pick-ups | free robots sensing | steps free & sensing per pick-up |",
                  "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
        for r in rows:
            lines.append(f"| {r['step'] - WINDOW + 1}-{r['step']} | {r['collected_in_window']:.1f} | "
                         f"{r['collected']:.1f} | {r['sensing_pct']:.0f} % | {r['dist_from_nest_m']:.2f} m | "
                         f"{r['still_pct']:.0f} % | {r['holding_pct']:.0f} % | "
                         f"{'–' if np.isnan(r['ground_dist_m']) else format(r['ground_dist_m'], '.2f') + ' m'} | "
                         f"{r['pickups']:.1f} | {r['free_sensing_pct']:.0f} % | "
                         f"{r['free_sensing_steps_per_pickup']:.1f} |")
            csv_rows.append({"controller": name, **r})
        lines.append("")
    C.write_csv(C.RESULTS / f"{out}.csv", csv_rows)
    return C.write_md(C.RESULTS / f"{out}.md", "MAAC over a 1000-step episode, beside DDSA", lines)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--model", help="a MAAC model .zip (default: the committed 256-resource maac_semi)")
    p.add_argument("--label", default="maac_semi")
    p.add_argument("--out", default=COMMITTED_OUT)
    p.add_argument("--episodes", type=int, default=C.EPISODES)
    p.add_argument("--env-kwargs", nargs="*", metavar="KEY:VALUE", default=[],
                   help="what the model's world observes differently, e.g. share_detections:True")
    args = p.parse_args()
    if args.model is not None and not Path(args.model).exists():
        raise SystemExit(f"maac_horizon_diagnostic.py: error: --model {args.model} does not exist")
    print(run(args.episodes, args.model, args.label, args.out, parse_env_kwargs(args.env_kwargs)))


if __name__ == "__main__":
    main()
