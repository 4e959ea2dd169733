"""Draw one world of each layout (and the obstacles scenario) at reset, for docs/environment.md.

    python benchmarks/layout_pictures.py [--seed 0] [--out docs/img]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym

import mpe_foraging  # noqa: F401  (registers the ids)
from mpe_foraging.rendering import write_png


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--size", type=int, default=500)
    parser.add_argument("--out", type=Path, default=Path("docs/img"))
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    for env_id in mpe_foraging.ENV_IDS:
        env = gym.make(env_id, render_mode="rgb_array", render_size=args.size)
        env.reset(seed=args.seed)
        path = args.out / f"{env_id.removesuffix('-v0')}.png"
        write_png(path, env.render())
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
