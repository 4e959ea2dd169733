"""What MAAC standardises its rewards by, over a run's first 1M transitions, read from a saved replay buffer.

    python benchmarks/paper/reward_normaliser.py --run n48      # a grid run's buffer at 1M (run folder on disk)

MAAC (as the reference does) standardises every sampled per-agent reward by the mean and standard deviation of
all rewards in its replay buffer. Until the buffer is full (1M transitions) those statistics are over everything
seen so far; after, over the latest 1M. This script reads the buffer a run saved at its 1M checkpoint (its rows
in the order they were added) and gives the statistics over windows of it: what the normaliser was at each point
before the buffer filled ([0, k)), and what it moves towards once the oldest transitions are dropped (the later
windows). It answers one question of issue 15 item 4: does the normaliser jump when the buffer starts
overwriting? Writes benchmarks/results/paper/reward_normaliser_<run>.md. The buffers are git-ignored (gigabytes);
the table is the committed trace.
"""

from __future__ import annotations

import argparse
import pickle

import numpy as np

from benchmarks.paper import ablations as A
from benchmarks.paper import common as C

WINDOWS = ((0, 0.1), (0, 0.3), (0, 0.5), (0, 0.7), (0, 1.0), (0.3, 1.0), (0.5, 1.0), (0.7, 1.0), (0.9, 1.0))


def buffer_at(run: C.Run, mark: int):
    folder = C.run_dir(run)
    found = sorted(folder.glob("rl_model_replay_buffer_*_steps.pkl"))
    near = [p for p in found if abs(int(p.stem.split("_")[-2]) - mark) <= 1000]
    if not near:
        raise SystemExit(f"reward_normaliser.py: error: no replay buffer at {mark:,} transitions in "
                         f"{folder.relative_to(C.ROOT)} (found: {', '.join(p.name for p in found) or 'none'})")
    with open(near[0], "rb") as f:
        return pickle.load(f)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--run", default="n48", choices=sorted(n for n, a in A.ABLATIONS.items() if a.grid))
    p.add_argument("--mark", type=int, default=1_000_000, help="the checkpoint whose buffer to read (transitions)")
    args = p.parse_args()
    buf = buffer_at(A.ablation_run(args.run), args.mark)
    rewards = buf.agent_rewards  # (rows, n_envs, n_agents), rows in the order they were added (not yet wrapped)
    if buf.full:
        raise SystemExit("reward_normaliser.py: error: the buffer has wrapped; read one saved at or before it filled")
    rows = buf.pos
    per_row = rewards.shape[1]
    lines = [f"`python benchmarks/paper/reward_normaliser.py --run {args.run} --mark {args.mark}`: the per-agent "
             f"rewards in {args.run}'s replay buffer at {rows * per_row:,} transitions, mean and standard deviation "
             "over windows of its transitions in the order they were added (averaged over the agents; the last column "
             "is the largest difference between two agents' standard deviations). The normaliser at k transitions is "
             "the [0, k) row until the buffer is full; after, it moves towards the later windows' values.", "",
             "| window (millions of transitions) | mean | standard deviation | spread between agents |",
             "|---|---:|---:|---:|"]
    for a, b in WINDOWS:
        lo, hi = int(a * 1e6 / per_row), min(int(b * 1e6 / per_row), rows)
        x = rewards[lo:hi].reshape(-1, rewards.shape[-1]).astype(np.float64)
        sd = x.std(0)
        lines.append(f"| [{a:.1f}, {b:.1f}) | {x.mean(0).mean():+.3f} | {sd.mean():.3f} | {sd.max() - sd.min():.3f} |")
    print(C.write_md(C.RESULTS / f"reward_normaliser_{args.run}.md", f"{args.run}: the reward normaliser", lines))


if __name__ == "__main__":
    main()
