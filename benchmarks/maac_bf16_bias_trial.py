"""What the bf16 round's bias adds cost: the float32 bias added in place into a bf16 product, against its bf16 copy.

    python benchmarks/maac_bf16_bias_trial.py [--rounds 20] [--repeats 6]

Under bf16 autocast the per-agent layers' products (``torch.bmm``) come out in bf16, and their float32 bias was
added in place (``out.add_(bias)``): torch then converts the whole (6, 1024, 128) output to float32, adds, and
converts it back, two 3 MB copies per layer. ``maac_sb3.maac.policies.matching`` hands the add the bias in the
product's dtype instead (a no-op in float32). One process, the paper's sizes (benchmarks/maac_update.py's model,
``MAAC(bf16=True)``, a 100k buffer), the same sampled batches for both: blocks of ``--rounds`` update rounds
alternate between the old add and the new ``--repeats`` times, so the machine's drift hits both alike; the profiler
then counts each one's copies per round.

Writes benchmarks/results/maac_bf16_bias_trial.md. Measure on a quiet machine (pause any training run).
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import torch as th

from benchmarks.maac_update import fill_buffer, make_model
from maac_sb3.common.machine import cpu_name, load_average

RESULTS = Path(__file__).resolve().parent / "results"


def float32_bias(bias: th.Tensor, out: th.Tensor) -> th.Tensor:
    """The add before: the parameter as it is, whatever the product's dtype."""
    return bias


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--rounds", type=int, default=20)
    p.add_argument("--repeats", type=int, default=6)
    args = p.parse_args()
    th.set_num_threads(2)
    load = load_average()
    from torch.profiler import ProfilerActivity, profile

    from maac_sb3.maac import policies as P

    model = make_model(100_000, bf16=True)
    fill_buffer(model, 100_000)
    data = [model.replay_buffer.sample(model.batch_size) for _ in range(args.rounds)]
    variants = {"float32 bias into the bf16 product (before)": float32_bias,
                "bias in the product's dtype (matching)": P.matching}
    medians: dict[str, list[float]] = {k: [] for k in variants}
    copies: dict[str, float] = {}
    try:
        for _ in range(args.repeats):
            for label, fn in variants.items():
                P.matching = fn
                for d in data[:3]:  # warm-up
                    model.update_round(d)
                times = []
                for d in data:
                    t0 = time.perf_counter()
                    model.update_round(d)
                    times.append((time.perf_counter() - t0) * 1e3)
                medians[label].append(statistics.median(times))
        for label, fn in variants.items():
            P.matching = fn
            with profile(activities=[ProfilerActivity.CPU]) as prof:
                for d in data[:5]:
                    model.update_round(d)
            copies[label] = sum(e.count for e in prof.key_averages() if e.key == "aten::copy_") / 5
    finally:
        P.matching = variants["bias in the product's dtype (matching)"]
    lines = ["# bf16 round: the bias add's dtype, a trial", "",
             f"`python benchmarks/maac_bf16_bias_trial.py --rounds {args.rounds} --repeats {args.repeats}` on "
             f"{cpu_name()}, 2 torch threads, torch {th.__version__}; batch {model.batch_size}, {model.n_agents} "
             f"agents, under bf16 autocast. Load average before the run: {load}.", "",
             f"The update round, median of {args.rounds} rounds per block, {args.repeats} alternating blocks each, "
             "in one process on the same batches:", "",
             "| bias add | block medians (ms) | median of blocks (ms) | copies per round (`aten::copy_`) |",
             "|---|---|---:|---:|"]
    for label, ms in medians.items():
        lines.append(f"| {label} | {', '.join(f'{m:.1f}' for m in ms)} | {statistics.median(ms):.1f} | "
                     f"{copies[label]:.0f} |")
    before, after = (statistics.median(v) for v in medians.values())
    lines += ["", f"The round with the bias in the product's dtype: {100 * (after - before) / before:+.0f} %."]
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "maac_bf16_bias_trial.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
