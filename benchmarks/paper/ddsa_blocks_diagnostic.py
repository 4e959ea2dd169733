"""Why DDSA collects so little in the blocks world: how many of its robots are pressed against a block.

    python benchmarks/paper/ddsa_blocks_diagnostic.py

Runs DDSA on ForagingRandomBlocks-v0 (world seeds 1000..1009) and counts, every 200 steps, the robots whose
centre is within 2 cm of a block's surface, and those of them moving less than 2 cm a step. The evaluator
reads the world's state here (the controller never does). Writes benchmarks/results/paper/ddsa_blocks.md.
"""

from __future__ import annotations

import numpy as np

from benchmarks.paper import common as C
from maac_sb3.common import ForagingVecEnv
from maac_sb3.common.evaluation import seed_worlds
from maac_sb3.scripted import DDSA


def main() -> None:
    n = 10
    env = ForagingVecEnv(n, C.BLOCKS_ID, action_mode="velocity")
    seed_worlds(env, C.SEED + np.arange(n))
    obs = env.reset()
    model, state, start = DDSA(env), None, np.ones(n, bool)
    cfg = env.config
    lines = ["DDSA on ForagingRandomBlocks-v0, world seeds 1000..1009 (10 episodes).", "",
             "| step | robots touching a block | touching and moving < 2 cm/step | collected so far |",
             "|---:|---:|---:|---:|"]
    for t in range(1, cfg.max_steps):
        actions, state = model.predict(obs, state, start)
        obs, _, dones, infos = env.step(actions)
        start = dones
        if t % 200 == 0 or t == cfg.max_steps - 1:
            s = env.world.state
            dist = np.linalg.norm(s.pos[:, :, None, :] - s.blocks[:, None, :, :], axis=-1).min(-1)
            touching = dist < cfg.block_radius_m + cfg.agent_radius_m + 0.02
            still = np.linalg.norm(s.vel, axis=-1) * cfg.dt_s < 0.02
            collected = np.mean([i["collected"] for i in infos])
            lines.append(f"| {t} | {100 * touching.mean():.0f} % | {100 * (touching & still).mean():.0f} % | "
                         f"{collected:.1f} |")
    text = C.write_md(C.RESULTS / "ddsa_blocks.md", "DDSA in the blocks world", lines)
    print(text)


if __name__ == "__main__":
    main()
