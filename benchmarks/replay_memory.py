"""The replay buffer's memory per million transitions, stored plainly and with each observation once.

    python benchmarks/replay_memory.py

Builds MAAC's replay buffer at the paper's capacity (1,000,000 transitions, 12 envs, the default world's
observation: 6 agents x 50 entries) both ways and counts the bytes of its arrays (numpy allocates them lazily,
so this takes no memory). With ``optimize_memory_usage`` the buffer keeps one observation per transition plus
the final observation of each finished episode, counted here at the paper's 100-step training episodes (the
most that stay in a full buffer). Writes benchmarks/results/replay_memory.md.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"
CAPACITY, N_ENVS, EPISODE_STEPS = 1_000_000, 12, 100


def gib_per_million(optimize: bool) -> tuple[float, float]:
    """(arrays, episode ends) in GiB per million transitions."""
    from maac_sb3.common import ForagingVecEnv
    from maac_sb3.maac.buffers import MAACReplayBuffer

    env = ForagingVecEnv(1, "ForagingSemiClustered-v0")
    buf = MAACReplayBuffer(CAPACITY, env.observation_space, env.action_space, "cpu", n_envs=N_ENVS,
                           optimize_memory_usage=optimize)
    arrays = sum(v.nbytes for v in vars(buf).values() if isinstance(v, np.ndarray) and v.ndim >= 2)
    transitions = buf.buffer_size * buf.n_envs
    ends = buf.observations[0, 0].nbytes * transitions / EPISODE_STEPS if optimize else 0
    scale = 1e6 / transitions / 2**30
    return arrays * scale, ends * scale


def main() -> None:
    rows = [("observations and next observations (SB3's default)", *gib_per_million(False)),
            ("each observation once (`optimize_memory_usage=True`, the paper preset's)", *gib_per_million(True))]
    lines = ["# Replay buffer memory", "", "`python benchmarks/replay_memory.py`: MAAC's replay buffer at the paper's "
             f"capacity ({CAPACITY:,} transitions, {N_ENVS} envs, 6 agents x 50 observation entries); episode ends "
             f"at {EPISODE_STEPS}-step episodes.", "",
             "| storage | arrays, GiB per 1M transitions | episode ends, GiB per 1M | total |", "|---|---:|---:|---:|"]
    for name, arrays, ends in rows:
        lines.append(f"| {name} | {arrays:.2f} | {ends:.3f} | {arrays + ends:.2f} |")
    text = "\n".join(lines) + "\n"
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "replay_memory.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
