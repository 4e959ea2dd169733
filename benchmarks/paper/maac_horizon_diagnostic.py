"""Where MAAC's 1000-step test episodes go wrong: what its robots sense and do, 100 steps at a time, beside DDSA.

    python benchmarks/paper/maac_horizon_diagnostic.py                      # the committed maac_semi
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
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import common as C  # noqa: E402

from maac_sb3.common import ForagingVecEnv  # noqa: E402
from maac_sb3.common.evaluation import seed_worlds  # noqa: E402
from maac_sb3.scripted import DDSA  # noqa: E402
from maac_sb3.evaluate import parse_env_kwargs  # noqa: E402
from maac_sb3.zoo import load_for_predict  # noqa: E402
from mpe_foraging import ObservationLayout  # noqa: E402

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
    sums = {k: 0.0 for k in ("sensing", "dist", "still", "holding")}
    rows, before = [], 0.0
    for t in range(1, cfg.max_steps + 1):
        sensed = layout.sensed_resources(obs)[..., 0, 2] > 0  # the nearest slot is present: senses >= 1
        actions, state = model.predict(obs, state=state, episode_start=start, deterministic=deterministic)
        obs, _, dones, infos = env.step(actions)
        start = dones
        s = env.world.state
        sums["sensing"] += sensed.mean()
        sums["dist"] += np.linalg.norm(s.pos, axis=-1).mean()
        sums["still"] += (np.linalg.norm(s.vel, axis=-1) * cfg.dt_s < 0.02).mean()
        sums["holding"] += (s.held >= 0).mean()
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
                         "ground_dist_m": left})
            before = collected
            sums = {k: 0.0 for k in sums}
    return rows


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--model", default=str(C.model_path("maac_semi")), help="a MAAC model .zip")
    p.add_argument("--label", default="maac_semi")
    p.add_argument("--out", default="maac_horizon")
    p.add_argument("--episodes", type=int, default=C.EPISODES)
    p.add_argument("--env-kwargs", nargs="*", metavar="KEY:VALUE", default=[],
                   help="what the model's world observes differently, e.g. share_detections:True")
    args = p.parse_args()
    world = parse_env_kwargs(args.env_kwargs)
    if not Path(args.model).exists():
        raise SystemExit(f"maac_horizon_diagnostic.py: error: --model {args.model} does not exist")
    maac = load_for_predict("maac", args.model)
    runs = {f"{args.label} argmax": trace(maac, "discrete", args.episodes, True, **world),
            f"{args.label} sampled": trace(maac, "discrete", args.episodes, False, **world),
            "DDSA": trace(DDSA(ForagingVecEnv(1, ENV_ID, action_mode="velocity")), "velocity", args.episodes,
                          True)}
    last = C.SEED + args.episodes - 1
    lines = [f"{args.episodes} seeded 1000-step episodes of {ENV_ID} (world seeds {C.SEED}..{last}); "
             f"every column is a mean over the {WINDOW}-step window, the worlds and their robots. "
             "`sensing`: robot-steps with at least one resource in sensing range; `still`: moving < 2 cm in "
             "the step; `holding`: carrying a resource; `ground`: mean distance from the nest of the resources "
             "still on the ground at the window's end.", ""]
    csv_rows = []
    for name, rows in runs.items():
        lines += [f"**{name}**", "", "| steps | collected in window | collected so far | sensing | distance from nest "
                  "| still | holding | ground |", "|---:|---:|---:|---:|---:|---:|---:|---:|"]
        for r in rows:
            lines.append(f"| {r['step'] - WINDOW + 1}-{r['step']} | {r['collected_in_window']:.1f} | "
                         f"{r['collected']:.1f} | {r['sensing_pct']:.0f} % | {r['dist_from_nest_m']:.2f} m | "
                         f"{r['still_pct']:.0f} % | {r['holding_pct']:.0f} % | {r['ground_dist_m']:.2f} m |")
            csv_rows.append({"controller": name, **r})
        lines.append("")
    C.write_csv(C.RESULTS / f"{args.out}.csv", csv_rows)
    print(C.write_md(C.RESULTS / f"{args.out}.md", "MAAC over a 1000-step episode, beside DDSA", lines))


if __name__ == "__main__":
    main()
