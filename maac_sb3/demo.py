"""The main job until MAAC lands: roll the world out with uniform-random actions, print the foraging metrics
and write a picture of the final frame.

    python -m maac_sb3.demo [--env ForagingSemiClustered-v0] [--episodes 3] [--seed 0] [--out frame.png]
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym

import mpe_foraging
from mpe_foraging.rendering import write_png


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(prog="python -m maac_sb3.demo", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="ForagingSemiClustered-v0", choices=list(mpe_foraging.ENV_IDS))
    parser.add_argument("--episodes", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="frame.png", help="PNG of the last episode's final frame")
    args = parser.parse_args(argv)
    env = gym.make(args.env, render_mode="rgb_array")
    cfg = env.unwrapped.config
    print(f"{args.env}: {cfg.n_agents} agents, {cfg.n_resources} resources ({cfg.layout}), "
          f"{cfg.n_blocks} blocks, {cfg.max_steps} steps, uniform-random actions")
    header = ["episode", "collected"] + [f"@{k}" for k in range(cfg.metrics_interval, cfg.max_steps + 1,
                                                             cfg.metrics_interval)]
    header += ["pickups", "agent_coll", "block_coll", "return", "steps/s"]
    print(" ".join(f"{h:>9s}" for h in header))
    env.action_space.seed(args.seed)
    for ep in range(args.episodes):
        env.reset(seed=args.seed + ep)
        ret, t0, done, n = 0.0, time.perf_counter(), False, 0
        while not done:
            _, r, term, trunc, info = env.step(env.action_space.sample())
            ret += r
            n += 1
            done = term or trunc
        rate = n / (time.perf_counter() - t0)
        row = [ep, info["collected"]] + [info["collected_at"].get(k, -1) for k in range(
            cfg.metrics_interval, cfg.max_steps + 1, cfg.metrics_interval)]
        row += [info["pickups"], info["agent_collisions"], info["block_collisions"]]
        print(" ".join(f"{v:>9d}" for v in row) + f" {ret:>9.1f} {rate:>9,.0f}")
    write_png(args.out, env.render())
    held = int((env.unwrapped.world.state.held[0] >= 0).sum())
    print(f"wrote {args.out} (final frame; {held} agents holding, shown in blue)")
    env.close()


if __name__ == "__main__":
    main()
