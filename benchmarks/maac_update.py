"""MAAC update-round speed, batched vs the per-agent-loop reference semantics, and training throughput.

    python benchmarks/maac_update.py [--quick] [--threads 2] [--rounds 30] [--buffer-size 1000000] [--emulated-bf16]
        [--name maac_update]

One update round = sample a batch + critic update + policy updates + target update, on the paper's sizes:
6 agents, our observation (50 numbers), 5 actions, batch 1024, hidden 128, 4 heads. Rows, measured in the same
run on the same buffer:

* ``loop (reference semantics)``: benchmarks/loop_reference.py, the reference implementation's structure
  (per-agent networks, Python loops over agents and heads, sequential per-agent policy steps), float32;
* ``batched float32``: ``maac_sb3.MAAC.update_round`` (the default; its matmuls on oneDNN where MKL is off its
  fast path, ``MAAC(onednn_float32=True)``), and beside it the same round on torch's own choice of library
  (``onednn_float32=False``: MKL), which is the default row where the two are the same;
* ``batched bf16 autocast``: the same under ``MAAC(bf16=True)`` (AMX matmuls), an option; only where the CPU has
  bf16 matrix instructions (``has_bf16_matmul``; False too where the CPU's flags cannot be read), or with
  ``--emulated-bf16``: elsewhere torch emulates bf16 products, on an AVX2-only CPU at about 1 GFLOP/s, so the row
  takes minutes and its learning check hours (the results file then gives a small emulated product's rate instead);
* the reference buffer's per-sample cost of standardising rewards over the whole filled buffer, which our
  buffer replaces with running sums (reported, not part of any round above).

Then training throughput under the paper's schedule (12 envs, 100-step episodes, 4 rounds per 100
transitions, batch 1024, on ForagingSemiClustered-v0) and the projected wall time of the paper-scale run
(35,000 episodes x 100 steps = 3.5M transitions = 140,000 rounds). FLOPs of a round are counted with
``torch.utils.flop_counter``; the fraction of peak uses a large float32 matmul measured in the same run, and the
results also give a bf16 one's rate and the round's floor at each (its FLOPs alone at that peak).
Without ``--quick``, where the bf16 row runs, it also trains the small test world with float32 and with bf16 (same
seeds) to see whether bf16 changes learning. Writes benchmarks/results/maac_update.{csv,md}.
"""

from __future__ import annotations

import argparse
import csv
import statistics
import time
from pathlib import Path

import numpy as np
import torch as th

from maac_sb3.common.machine import bf16_hardware, command_line, cpu_name, has_bf16_matmul, load_average

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results"
PAPER_TRANSITIONS = 35_000 * 100
PAPER_ROUNDS = PAPER_TRANSITIONS * 4 // 100


def fill_buffer(model, n_transitions: int, seed: int = 0) -> None:
    """Random observations, actions and rewards straight into the replay arrays (no env time)."""
    buf = model.replay_buffer
    rng = np.random.default_rng(seed)
    rows = min(buf.buffer_size, max(1, n_transitions // buf.n_envs))
    for name in ("observations", "next_observations"):
        arr = getattr(buf, name)
        for start in range(0, rows, 50_000):  # chunks keep the temporary small
            stop = min(rows, start + 50_000)
            arr[start:stop] = rng.standard_normal(arr[start:stop].shape, dtype=np.float32)
    buf.actions[:rows] = rng.integers(0, model.n_actions, buf.actions[:rows].shape)
    buf.agent_rewards[:rows] = rng.standard_normal(buf.agent_rewards[:rows].shape, dtype=np.float32)
    buf.rewards[:rows] = buf.agent_rewards[:rows].sum(-1)
    buf.dones[:rows] = 0
    r = buf.agent_rewards[:rows].astype(np.float64).reshape(-1, model.n_agents)
    buf._reward_sum, buf._reward_sq_sum = r.sum(0), np.square(r).sum(0)
    buf.pos, buf.full = rows % buf.buffer_size, rows == buf.buffer_size


def median_ms(fn, rounds: int, warmup: int = 3) -> tuple[float, float]:
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(rounds):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times) * 1e3, min(times) * 1e3


def matmul_peak_gflops(dtype: th.dtype = th.float32, size: int = 2048, rounds: int = 20) -> float:
    a, b = th.randn(size, size, dtype=dtype), th.randn(size, size, dtype=dtype)
    ms, best = median_ms(lambda: a @ b, rounds, warmup=min(3, rounds))
    return 2 * size**3 / (best * 1e-3) / 1e9


def make_model(buffer_size: int, bf16: bool = False):
    from maac_sb3 import MAAC
    from maac_sb3.common import ForagingVecEnv
    env = ForagingVecEnv(12, "ForagingSemiClustered-v0", seed=0, max_steps=100)
    model = MAAC("MlpPolicy", env, buffer_size=buffer_size, seed=0, bf16=bf16)
    model._setup_learn(1, progress_bar=False)  # logger and env reset, no training
    model.policy.set_training_mode(True)
    return model


def loop_round(loop, model):
    """The per-agent-loop round on a sample of the same buffer (per-agent tensors, one-hot actions)."""
    import torch.nn.functional as F

    def run():
        data = model.replay_buffer.sample(model.batch_size)
        rewards = model.agent_rewards(data)  # same standardisation
        n = model.n_agents
        obs = [data.observations[:, i] for i in range(n)]
        next_obs = [data.next_observations[:, i] for i in range(n)]
        acs = [F.one_hot(data.actions[:, i], model.n_actions).float() for i in range(n)]
        rews = [rewards[i].unsqueeze(1) for i in range(n)]
        dones = [data.dones for _ in range(n)]
        loop.update(obs, acs, rews, next_obs, dones)
    return run


def _baddbmm_inplace_flops(self_shape, a_shape, b_shape, *args, out_shape=None, **kwargs) -> int:
    """FLOPs of ``out.baddbmm_(a, b)``: those of ``bmm(a, b)``, as torch counts the out-of-place ``baddbmm``."""
    return 2 * a_shape[0] * a_shape[1] * a_shape[2] * b_shape[-1]


# formulas torch's flop counter lacks: without them it counts the in-place product as 0
IN_PLACE_FLOPS = {th.ops.aten.baddbmm_: _baddbmm_inplace_flops}


def count_flops(model, formulas: dict | None = None) -> float:
    """One update round's FLOPs by ``torch.utils.flop_counter``, with ``formulas`` added to its own (by default
    IN_PLACE_FLOPS: the in-place ``baddbmm_`` with which the critic's Q head accumulates its second product, counted
    as ``baddbmm`` is; the counter alone gives it 0, three products or 0.60 GFLOP of a 6.81 GFLOP round at the
    paper's sizes)."""
    from torch.utils.flop_counter import FlopCounterMode
    data = model.replay_buffer.sample(model.batch_size)
    formulas = IN_PLACE_FLOPS if formulas is None else formulas
    with FlopCounterMode(display=False, custom_mapping=formulas) as counter:
        model.update_round(data)
    return counter.get_total_flops()


def training_throughput(transitions: int, bf16: bool = False) -> dict:
    """Transitions/s of ``MAAC.learn`` under the paper schedule, after the first updates started."""
    from maac_sb3 import MAAC
    from maac_sb3.common import ForagingVecEnv
    env = ForagingVecEnv(12, "ForagingSemiClustered-v0", seed=0, max_steps=100)
    model = MAAC("MlpPolicy", env, buffer_size=1_000_000, seed=0, bf16=bf16)
    model.learn(1200)  # fills past learning_starts (1024) and runs the first updates
    t0, n0, u0 = time.perf_counter(), model.num_timesteps, model._n_updates
    model.learn(transitions, reset_num_timesteps=False)
    seconds = time.perf_counter() - t0
    rate = (model.num_timesteps - n0) / seconds
    return {"transitions_per_s": rate, "rounds": model._n_updates - u0, "seconds": seconds,
            "paper_hours": PAPER_TRANSITIONS / rate / 3600}


def learning_check(bf16: bool, seeds=(0, 1)) -> float:
    """Mean collected per 50-step episode on the small test world after 20k transitions (tests/maac)."""
    from benchmarks.small_world import SMALL_ENV_ID, SMALL_WORLD, collected
    from maac_sb3 import MAAC
    from maac_sb3.common import ForagingVecEnv
    scores = []
    for seed in seeds:
        env = ForagingVecEnv(8, SMALL_ENV_ID, seed=seed, **SMALL_WORLD)
        model = MAAC("MlpPolicy", env, buffer_size=100_000, batch_size=256, learning_starts=512,
                     steps_per_update=None, gradient_steps=1, train_freq=1, tau=0.01, seed=seed, bf16=bf16)
        model.learn(20_000)
        scores.append(collected(lambda o: model.predict(o, deterministic=True)[0], np.arange(1000, 1016)).mean())
    return float(np.mean(scores))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="fewer rounds, small buffer, no learning check")
    parser.add_argument("--emulated-bf16", action="store_true",
                        help="time the bf16 round and its learning check where the CPU emulates bf16 (hours)")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--rounds", type=int, default=30, help="timed rounds per row")
    parser.add_argument("--buffer-size", type=int, default=1_000_000)
    parser.add_argument("--train-transitions", type=int, default=20_000)
    parser.add_argument("--name", default="maac_update", help="results file stem in benchmarks/results/ (another "
                        "machine's run beside this one's, e.g. maac_update_epyc)")
    args = parser.parse_args()
    if args.quick:
        args.rounds, args.buffer_size, args.train_transitions = 10, 100_000, 4_000
    th.set_num_threads(args.threads)
    load_before = load_average()
    from benchmarks.loop_reference import LoopMAAC

    from maac_sb3.common.perf import flush_denormals, keep_freed_memory, onednn_float32_available, \
        onednn_float32_matmuls

    onednn = onednn_float32_available()  # its first-use check runs here, not inside the counted round
    with onednn_float32_matmuls():  # the peak on the library the default round's float32 products run on
        peak = matmul_peak_gflops()
    bf16_rows = has_bf16_matmul() or args.emulated_bf16
    # emulated where the CPU has no bf16 matrix instructions: a 2048² product takes seconds there, so a small one
    peak_bf16 = matmul_peak_gflops(th.bfloat16) if has_bf16_matmul() else matmul_peak_gflops(th.bfloat16, 512, 3)
    model = make_model(args.buffer_size)
    fill_buffer(model, args.buffer_size)
    keep_freed_memory()  # as MAAC.train does before its first round
    flush_denormals()
    flops = count_flops(model)
    loop = LoopMAAC(model.n_agents, model.obs_dim, model.n_actions)
    rows = []

    def row(name, median, best, note="", is_round=False):
        rows.append({"row": name, "median_ms": round(median, 1), "min_ms": round(best, 1),
                     "gflop_per_s": round(flops / (median * 1e-3) / 1e9, 1) if is_round else "",
                     "fraction_of_peak": round(flops / (median * 1e-3) / 1e9 / peak, 2) if is_round else "",
                     "note": note})
        print(f"{name:34s} {median:8.1f} ms (min {best:.1f})  {note}")

    print(f"torch {th.__version__}, {args.threads} threads, {cpu_name()}; matmul peak {peak:.0f} GFLOP/s; "
          f"round = {flops / 1e9:.2f} GFLOP")
    loop_ms = median_ms(loop_round(loop, model), args.rounds)
    row("loop (reference semantics)", *loop_ms, "float32", is_round=True)
    batched = median_ms(lambda: model.update_round(model.replay_buffer.sample(model.batch_size)), args.rounds)
    row("batched float32 (default)", *batched, "float32, matmuls on oneDNN" if onednn else "float32", is_round=True)
    mkl = None
    if onednn:
        model.onednn_float32 = False
        mkl = median_ms(lambda: model.update_round(model.replay_buffer.sample(model.batch_size)), args.rounds)
        row("batched float32, torch's matmuls", *mkl, "float32, matmuls on MKL (onednn_float32=False)",
            is_round=True)
        model.onednn_float32 = True
    bf16 = None
    if bf16_rows:
        model.bf16 = True
        bf16 = median_ms(lambda: model.update_round(model.replay_buffer.sample(model.batch_size)), args.rounds)
        row("batched bf16 autocast (option)", *bf16, "bf16 matmuls" if has_bf16_matmul() else "bf16, emulated",
            is_round=True)
        model.bf16 = False
    sample = median_ms(lambda: model.replay_buffer.sample(model.batch_size), args.rounds)
    row("  of which: sample (running sums)", *sample, "sample only, included in the rounds above")
    rew = model.replay_buffer.agent_rewards[: model.replay_buffer.size()].reshape(-1, model.n_agents)
    std = median_ms(lambda: (rew.mean(0), rew.std(0)), max(3, args.rounds // 3))
    row("  reference: whole-buffer std", *std, f"per sample at {len(rew):,} transitions, not in our rounds")

    print(f"\ntraining under the paper schedule ({args.train_transitions:,} transitions after warm-up) ...")
    train = training_throughput(args.train_transitions)
    print(f"  {train['transitions_per_s']:.0f} transitions/s, {train['rounds']} rounds in {train['seconds']:.1f} s "
          f"-> paper-scale run ({PAPER_TRANSITIONS:,} transitions, {PAPER_ROUNDS:,} rounds): "
          f"{train['paper_hours']:.2f} h")
    loop_hours = PAPER_ROUNDS * loop_ms[0] / 1e3 / 3600
    learning = {}
    if not args.quick and bf16_rows:
        for flag in (False, True):
            learning[flag] = learning_check(flag)
            print(f"  learning check bf16={flag}: collected {learning[flag]:.2f} per 50-step episode (2 seeds)")

    RESULTS.mkdir(parents=True, exist_ok=True)
    with open(RESULTS / f"{args.name}.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    command = command_line("benchmarks/maac_update.py")
    lines = [
        "# MAAC update round: batched vs per-agent loop",
        "",
        f"`{command}` on {cpu_name()}, {args.threads} torch threads, torch {th.__version__}, no GPU; "
        f"buffer of {args.buffer_size:,} transitions; batch 1024, 6 agents, obs 50, 5 actions, hidden 128, 4 heads.",
        f"One round = {flops / 1e9:.2f} GFLOP (torch.utils.flop_counter); float32 matmul peak measured in the same "
        f"run{' (on oneDNN, as the default round runs them)' if onednn else ''}: {peak:.0f} GFLOP/s; "
        + (f"bf16: {peak_bf16:.0f} GFLOP/s, at which a round's FLOPs alone take {flops / peak_bf16 / 1e6:.1f} ms "
           if has_bf16_matmul() else
           f"bf16, emulated (no bf16 matrix instructions found): a 512² product at {peak_bf16:.1f} GFLOP/s, at which a "
           f"round's FLOPs alone take {flops / peak_bf16 / 1e6:,.0f} ms ")
        + f"(float32: {flops / peak / 1e6:.1f} ms). Median of {args.rounds} rounds. "
        f"bf16 hardware: {bf16_hardware()}. Load average "
        f"before the run: {load_before}."
        + ("" if bf16_rows else " No bf16 round and no learning check: no bf16 matrix instructions found on this CPU, "
           "where torch would emulate bf16 "
           "(`--emulated-bf16` times them anyway)."),
        "",
        "| row | median ms | min ms | GFLOP/s | of peak | note |",
        "|---|---:|---:|---:|---:|---|",
        *[f"| {r['row'].strip()} | {r['median_ms']} | {r['min_ms']} | {r['gflop_per_s']} | {r['fraction_of_peak']} | "
          f"{r['note']} |" for r in rows],
        "",
        f"Speed-up of the batched float32 round over the loop: **{loop_ms[0] / batched[0]:.1f}x** "
        f"({batched[0]:.1f} ms vs {loop_ms[0]:.1f} ms)"
        + (f"; bf16 autocast: {loop_ms[0] / bf16[0]:.1f}x." if bf16 else ".")
        + (f" oneDNN's float32 matmuls against MKL's in the batched round: {mkl[0] / batched[0]:.2f}x "
           f"({batched[0]:.1f} ms vs {mkl[0]:.1f} ms; the loop runs on torch's choice, MKL, as the reference "
           "would)." if mkl else ""),
        "",
        "## Training throughput under the paper schedule",
        "",
        f"`MAAC.learn` on `ForagingVecEnv(12, 'ForagingSemiClustered-v0', max_steps=100)` with the defaults "
        f"(4 rounds per 100 transitions, batch 1024), timed over {args.train_transitions:,} transitions after "
        f"the first 1,200: **{train['transitions_per_s']:.0f} transitions/s** ({train['rounds']} rounds in "
        f"{train['seconds']:.1f} s).",
        "",
        f"Projected paper-scale run (35,000 episodes x 100 steps = {PAPER_TRANSITIONS:,} transitions, "
        f"{PAPER_ROUNDS:,} rounds): **{train['paper_hours']:.2f} h** on this machine; the loop version's rounds "
        f"alone would take {loop_hours:.2f} h.",
    ]
    if learning:
        lines += ["", "## Does bf16 change learning?", "",
                  "Small test world (benchmarks/small_world.py, the MAAC tests' world), 20,000 transitions, "
                  "deterministic evaluation on 16 "
                  "seeds, mean of training seeds 0 and 1: resources collected per 50-step episode "
                  f"float32 **{learning[False]:.2f}**, bf16 **{learning[True]:.2f}**. bf16 stays off by default."]
    (RESULTS / f"{args.name}.md").write_text("\n".join(lines) + "\n")
    print(f"\nwrote {RESULTS / (args.name + '.csv')} and {RESULTS / (args.name + '.md')}")


if __name__ == "__main__":
    main()
