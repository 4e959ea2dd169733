"""Training speed of a real MAAC run: transitions/s, where the time goes, and the paper-scale wall time.

    python benchmarks/train_speed.py [--transitions 24000] [--rates 200 100] [--bf16] [--mkl] [--name train_speed]

For each update rate (4 rounds per ``steps_per_update`` transitions: 200 is the paper code's, 100 the MAAC
reference's) and precision, ``MAAC.learn`` trains on ``ForagingVecEnv(12, 'ForagingSemiClustered-v0',
max_steps=100)`` with the paper's hyperparameters: first 1,200 transitions (past ``learning_starts``, so
the updates run), then ``--transitions`` timed. The time is split into the rollouts (``collect_rollouts``:
the policies' forward pass for 12 worlds, the world's step, the buffer's add, the callbacks) and the update
rounds (``train``), measured around each call. It prints transitions/s, ms per vector step of the rollouts and
per update round, and the projected wall time of the paper-scale run (35,000 episodes x 100 steps = 3.5M
transitions) beside the reference implementation's projection for its update rounds alone (190 ms a round on
2 cores: 7.4 h at 4 rounds per 100 transitions, half that per 200). The float32 rows run their matmuls on oneDNN
where MAAC does so by default (``onednn_float32``: a non-Intel CPU with AVX-512); ``--mkl`` adds float32 rows on
torch's own choice (MKL) beside them. Also the replay buffer's memory per
million transitions, and the load average before and after (time it on a quiet machine). Writes
benchmarks/results/<name>.{md,csv} (``--name``, default train_speed: another name keeps another machine's run).
"""

from __future__ import annotations

import argparse
import csv
import time
from pathlib import Path

import torch as th

from maac_sb3.common.machine import command_line, cpu_name, load_average

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results"
PAPER_TRANSITIONS = 3_500_000
REFERENCE_ROUND_S = 0.190  # the unmodified reference AttentionSAC, 2 cores (docs/reference.md §1.7)


def buffer_gib_per_million(model) -> float:
    buf = model.replay_buffer
    arrays = [v for v in vars(buf).values() if hasattr(v, "nbytes") and getattr(v, "ndim", 0) >= 2]
    return sum(a.nbytes for a in arrays) / (buf.buffer_size * buf.n_envs) * 1e6 / 2**30


def precision(bf16: bool, onednn: bool) -> str:
    """The row's label: bf16, or float32 and the library its matmuls ran on where MAAC chooses one."""
    from maac_sb3.common.perf import float32_matmul_library

    library = float32_matmul_library(onednn)
    return "bf16" if bf16 else f"float32, {library}" if library else "float32"


def measure(steps_per_update: int, transitions: int, bf16: bool = False, onednn: bool = True) -> dict:
    from maac_sb3 import MAAC
    from maac_sb3.common import ForagingVecEnv

    env = ForagingVecEnv(12, "ForagingSemiClustered-v0", seed=0, max_steps=100)
    model = MAAC("MlpPolicy", env, steps_per_update=steps_per_update, seed=0, bf16=bf16, onednn_float32=onednn)
    clock = {"rollouts": 0.0, "train": 0.0, "rollout_calls": 0}
    collect, train = model.collect_rollouts, model.train

    def timed_collect(*args, **kwargs):
        t = time.perf_counter()
        try:
            return collect(*args, **kwargs)
        finally:
            clock["rollouts"] += time.perf_counter() - t
            clock["rollout_calls"] += 1

    def timed_train(*args, **kwargs):
        t = time.perf_counter()
        try:
            return train(*args, **kwargs)
        finally:
            clock["train"] += time.perf_counter() - t

    model.collect_rollouts, model.train = timed_collect, timed_train
    model.learn(1200)  # past learning_starts (1024): the update rounds run from here on
    for key in clock:
        clock[key] = 0
    t0, n0, u0 = time.perf_counter(), model.num_timesteps, model._n_updates
    model.learn(transitions, reset_num_timesteps=False)
    seconds = time.perf_counter() - t0
    done, rounds = model.num_timesteps - n0, model._n_updates - u0
    rate = done / seconds
    return {"steps_per_update": steps_per_update, "precision": precision(bf16, onednn),
            "transitions": done, "seconds": round(seconds, 1), "transitions_per_s": round(rate, 1),
            "rounds": rounds, "ms_per_round": round(clock["train"] / max(rounds, 1) * 1e3, 1),
            "ms_per_vector_step": round(clock["rollouts"] / max(clock["rollout_calls"], 1) * 1e3, 2),
            "update_share": round(clock["train"] / seconds, 3),
            "paper_hours": round(PAPER_TRANSITIONS / rate / 3600, 2),
            "reference_update_hours": round(PAPER_TRANSITIONS * 4 / steps_per_update * REFERENCE_ROUND_S / 3600, 1),
            "buffer_gib_per_million": round(buffer_gib_per_million(model), 2)}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--transitions", type=int, default=24_000)
    p.add_argument("--rates", type=int, nargs="+", default=[200, 100], help="steps_per_update values")
    p.add_argument("--bf16", action="store_true", help="also under bf16 autocast")
    p.add_argument("--mkl", action="store_true", help="also float32 on MKL (MAAC(onednn_float32=False)) where the "
                   "default runs float32 matmuls on oneDNN")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--name", default="train_speed", help="results file stem under benchmarks/results/")
    args = p.parse_args()
    th.set_num_threads(args.threads)
    load_before = load_average()
    rows = []
    from maac_sb3.common.perf import onednn_float32_available

    for rate in args.rates:
        cases = [(False, True)] + [(False, False)] * (args.mkl and onednn_float32_available())
        cases += [(True, True)] * args.bf16
        for bf16, onednn in cases:
            row = measure(rate, args.transitions, bf16, onednn)
            rows.append(row)
            print(f"4 rounds per {rate} transitions, {row['precision']}: {row['transitions_per_s']:.0f} transitions/s "
                  f"({row['ms_per_round']} ms a round, {row['ms_per_vector_step']} ms a vector step of the rollouts, "
                  f"updates {100 * row['update_share']:.0f} % of the time) -> paper-scale run {row['paper_hours']} h "
                  f"(the reference's update rounds alone: {row['reference_update_hours']} h)", flush=True)
    load_after = load_average()
    RESULTS.mkdir(parents=True, exist_ok=True)
    with open(RESULTS / f"{args.name}.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    command = command_line("benchmarks/train_speed.py")
    lines = ["# MAAC training speed", "",
             f"`{command}` on {cpu_name()}, {args.threads} torch threads, torch {th.__version__}; load "
             f"average (1, 5, 15 min) {load_before} before, "
             f"{load_after} after (the benchmark itself adds about 2).", "",
             f"`MAAC.learn` on `ForagingVecEnv(12, 'ForagingSemiClustered-v0', max_steps=100)`, the paper's "
             f"hyperparameters, {args.transitions:,} transitions timed after the first 1,200. The rollouts are "
             "`collect_rollouts` (the policies for 12 worlds, the world's step, the buffer's add, the callbacks); "
             "the updates are `train`. The paper-scale run is 3.5M transitions; the reference implementation's "
             "projection counts its update rounds alone (190 ms a round on 2 cores).", "",
             "| update rate | precision | transitions/s | ms a round | ms a vector step (rollouts) | updates' share "
             "| paper-scale run | reference, updates alone | replay buffer, GiB per 1M transitions |",
             "|---|---|---:|---:|---:|---:|---:|---:|---:|"]
    lines += [f"| 4 per {r['steps_per_update']} | {r['precision']} | {r['transitions_per_s']:.0f} | "
              f"{r['ms_per_round']} | {r['ms_per_vector_step']} | {100 * r['update_share']:.0f} % | "
              f"{r['paper_hours']} h | "
              f"{r['reference_update_hours']} h | {r['buffer_gib_per_million']} |" for r in rows]
    (RESULTS / f"{args.name}.md").write_text("\n".join(lines) + "\n")
    print(f"\nwrote {RESULTS / f'{args.name}.csv'} and {RESULTS / f'{args.name}.md'}")


if __name__ == "__main__":
    main()
