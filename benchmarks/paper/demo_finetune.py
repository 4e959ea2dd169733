"""What MAAC's update does to actors cloned from the reactive forager: a few hundred rounds, one change at a time.

    python benchmarks/paper/demo_finetune.py [--episodes 5] [--rounds 300]

The grid row n48_plan_demo (benchmarks/paper/ablations.py) started MAAC from the reactive forager that follows the
search plan (MAAC option ``demonstrator``, docs/maac.md): at 100k transitions, after 4000 critic-only rounds, its
actors collected 164.9 on the validation worlds, the forager's level; at 200k, after 4000 rounds of the full
update, 1.2, and the training episodes' team reward had fallen from about 600 to -148 within 15k transitions of
the first policy update. This reproduces the fall in minutes, offline, and asks which part of the update causes it:

1. a preset-sized MAAC (seed 0, 12 envs, n48_plan's training world) clones its actors from 100k transitions of the
   forager in 1000-step episodes on 256 resources (training seeds), then runs 1000 critic-only rounds on them;
2. from that same state, each variant runs ``--rounds`` full update rounds on the same buffer (no new transitions),
   and its actors act by argmax on the validation worlds (semi-clustered, 256 resources, 1000 steps, seeds
   20000 onwards) before and after.

Variants, each one change from ``MAAC``: the entropy term and the logit penalty off; the exact expected policy
gradient (``policy_gradient="expected"``); the actors' learning rate 1e-4 instead of 1e-3; a behaviour-cloning
term (``demo_bc_weight`` 1: the cross-entropy to the demonstrator's choices on a batch of the demonstrations, added
to each agent's policy loss; the loaded model regenerates the same demonstrations for it); and demonstrations with
30 % uniformly random actions (``demo_noise`` 0.3; its own clone and critic warm-up).
Writes benchmarks/results/paper/demo_finetune.{md,csv}.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from benchmarks.paper import common as C

ENV_ID = "ForagingSemiClustered-v0"
TRAINING_WORLD = dict(n_resources=48, max_steps=100, search_plan=True)  # n48_plan's
DEMO_WORLD = dict(n_resources=256, max_steps=1000)
DEMO_TRANSITIONS, CRITIC_ROUNDS, N_ENVS, SEED, BC_WEIGHT = 100_000, 1000, 12, 0, 1.0
VARIANTS = {  # label: (demo_noise, changes to the loaded model)
    "MAAC's update": (0.0, {}),
    "entropy term and logit penalty off": (0.0, {"reward_scale": 1e9, "policy_reg": 0.0}),
    "expected policy gradient": (0.0, {"policy_gradient": "expected"}),
    "actors' learning rate 1e-4": (0.0, {"actor_lr": 1e-4}),
    f"+ behaviour cloning term (weight {BC_WEIGHT:g})": (0.0, {"demo_bc_weight": BC_WEIGHT}),
    "demonstrations with 30 % random actions": (0.3, {}),
}


def warm_state(noise: float, folder: Path) -> None:
    """Clone (``MAAC.demonstrate``), warm the critic, save model and buffer under ``folder``."""
    from maac_sb3 import MAAC
    from maac_sb3.common.vec_env import ForagingVecEnv

    env = ForagingVecEnv(N_ENVS, ENV_ID, seed=SEED, **TRAINING_WORLD)
    model = MAAC("MlpPolicy", env, seed=SEED, buffer_size=DEMO_TRANSITIONS + 1000, optimize_memory_usage=True,
                 demonstrator="reactive", demo_transitions=DEMO_TRANSITIONS, demo_env_kwargs=DEMO_WORLD,
                 demo_noise=noise)
    model.demonstrate()
    model.policy.set_training_mode(True)
    for _ in range(CRITIC_ROUNDS):
        model.update_round(model.replay_buffer.sample(model.batch_size), policies=False)
    model.save(folder / "model.zip")
    model.save_replay_buffer(folder / "buffer.pkl")


def run(episodes: int = 5, rounds: int = 300) -> str:
    from maac_sb3 import MAAC
    from maac_sb3.common.evaluation import run_episodes
    from maac_sb3.common.seeds import validation_seeds
    from maac_sb3.common.vec_env import ForagingVecEnv
    from mpe_foraging.lookup import config_for

    seeds = validation_seeds(episodes)
    world = config_for(ENV_ID, max_steps=C.MAX_STEPS, search_plan=True)
    marks = (rounds // 2, rounds)
    rows, csv_rows, warmed = [], [], set()
    with tempfile.TemporaryDirectory() as tmp:
        for label, (noise, changes) in VARIANTS.items():
            folder = Path(tmp) / f"noise{noise}"
            if noise not in warmed:
                folder.mkdir()
                warm_state(noise, folder)
                warmed.add(noise)
            model = MAAC.load(folder / "model.zip", env=ForagingVecEnv(N_ENVS, ENV_ID, seed=SEED, **TRAINING_WORLD))
            model.load_replay_buffer(folder / "buffer.pkl")
            for key, value in changes.items():
                if key == "actor_lr":
                    for group in model.actor.optimizer.param_groups:
                        group["lr"] = value
                else:
                    setattr(model, key, value)
            scores = {0: float(np.mean(run_episodes(model, seeds, config=world).collected))}
            model.policy.set_training_mode(True)
            for k in range(1, rounds + 1):
                model.update_round(model.replay_buffer.sample(model.batch_size))
                if k in marks:
                    scores[k] = float(np.mean(run_episodes(model, seeds, config=world).collected))
                    model.policy.set_training_mode(True)
            rows.append((label, scores))
            csv_rows += [{"variant": label, "rounds": k, "collected": v} for k, v in scores.items()]
    C.write_csv(C.RESULTS / "demo_finetune.csv", csv_rows)
    from maac_sb3.common.machine import machine_line

    lines = [f"`python benchmarks/paper/demo_finetune.py --episodes {episodes} --rounds {rounds}` on "
             f"{machine_line()}.", "",
             f"Actors cloned from {DEMO_TRANSITIONS:,} transitions of the reactive forager (1000-step episodes, 256 "
             f"resources, training seeds), the critic warmed up for {CRITIC_ROUNDS} rounds on them, then full MAAC "
             f"update rounds on the same buffer. Collected by step {C.MAX_STEPS} by argmax on {episodes} validation "
             f"worlds ({ENV_ID}, seeds {seeds[0]}..{seeds[-1]}), mean over the episodes.", "",
             "| variant | cloned | " + " | ".join(f"after {k} rounds" for k in marks) + " |",
             "|---|---:|" + "---:|" * len(marks)]
    for label, scores in rows:
        lines.append(f"| {label} | {scores[0]:.1f} | " + " | ".join(f"{scores[k]:.1f}" for k in marks) + " |")
    return C.write_md(C.RESULTS / "demo_finetune.md", "MAAC's update on cloned actors", lines)


if __name__ == "__main__":
    import argparse

    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--episodes", type=int, default=5, help="validation worlds (default 5)")
    p.add_argument("--rounds", type=int, default=300, help="full update rounds after the critic's warm-up")
    args = p.parse_args()
    print(run(args.episodes, args.rounds))
