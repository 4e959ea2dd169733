"""Changes to the bf16 round, each against what it replaced, in one process: the bias add, the attention, the fused
bias add and LeakyReLU, the attention's forward kernels with constant counts, the observations cast once.

    python benchmarks/maac_bf16_trial.py --change {bias,attention,pointwise,constants,precast} [--rounds 20]
        [--repeats 6] [--float32]

* ``bias``: under bf16 autocast the per-agent layers' products (``torch.bmm``) come out in bf16, and their float32
  bias was added in place (``out.add_(bias)``): torch then converts the whole (6, 1024, 128) output to float32,
  adds, and converts it back, two 3 MB copies per layer. ``maac_sb3.maac.policies.matching`` hands the add the bias
  in the product's dtype instead (a no-op in float32).
* ``attention``: the fused attention kernels ran on float32 copies of the bf16 projections, and autocast cast
  their float32 result back for the next product (and the gradients likewise). ``attention`` now runs the same
  kernels on the bf16 bits, row by row through float32 scratch: the same numbers, without the copies.
* ``pointwise``: a layer's bias add and LeakyReLU after its bf16 product were torch's two in-place bf16 operators,
  each widening every element to float32 and rounding it back; ``policies.bias_leaky_relu_`` makes them one numba
  pass on the product's bits (maac_sb3/maac/pointwise.py), the same bits, and its backward one pass too.
* ``constants``: the attention's forward kernels read the agent and head counts from the arrays at run time; they
  are now built per (agents, heads) with both as compile-time constants (``attention._forward_kernels``), so LLVM
  unrolls the loops over them. It serves float32 as well: ``--float32`` times the float32 round (``MAAC(bf16=False)``)
  instead.
* ``precast``: the normalised observations reached the networks in float32, and autocast cast them to bf16 in every
  first layer that read them (the critics' two encoders and the actors' first layers, targets included: eight casts a
  round), the critic's after concatenating them with the actions in float32; ``MAAC.prepare_batch`` now casts them
  once per batch (``policies.in_dtype``) and the critic concatenates in bf16. The same bits.

The paper's sizes (benchmarks/maac_update.py's model, ``MAAC(bf16=True)``, a 100k buffer), the same sampled
batches for both: blocks of ``--rounds`` update rounds alternate between before and after ``--repeats`` times, so
the machine's drift hits both alike; the profiler then counts each one's copies per round.

Writes benchmarks/results/maac_bf16_trial_CHANGE.md (``--float32``: maac_bf16_trial_CHANGE_float32.md). Measure on a
quiet machine (pause any training run).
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


def attention_on_copies(queries, keys, values, heads, self_mask_j):
    """The attention before: the float32 kernels on float32 copies of the bf16 projections."""
    from maac_sb3.maac.attention import _FusedAttention

    return _FusedAttention.apply(queries.float(), keys.float(), values.float(), heads)


def two_operators(out: th.Tensor, bias: th.Tensor) -> th.Tensor:
    """The bias add and activation before: torch's in-place add (the bias in the product's dtype) and LeakyReLU."""
    from maac_sb3.maac.policies import matching

    return th.nn.functional.leaky_relu(out.add_(matching(bias, out)), inplace=True)


def runtime_counts(kernels):
    """The forward kernels before, for ``attention._forward_kernels``'s place: ``kernels(0, 0)``, the counts read from
    the arrays at run time, one build for every size."""
    return lambda n, heads: kernels(0, 0)


def as_they_are(moments, dtype):
    """The batch statistics before: the normalised observations left in float32 for autocast to cast."""
    return moments


def variants(change: str):
    """(module, attribute, {label: value}) of one change, before first."""
    from maac_sb3.maac import attention as A
    from maac_sb3.maac import maac as M
    from maac_sb3.maac import policies as P

    if change == "bias":
        return P, "matching", {"float32 bias into the bf16 product (before)": float32_bias,
                               "bias in the product's dtype (matching)": P.matching}
    if change == "pointwise":
        return P, "bias_leaky_relu_", {"torch's bf16 add_ and leaky_relu_ (before)": two_operators,
                                       "one fused pass (bias_leaky_relu_)": P.bias_leaky_relu_}
    if change == "precast":
        return M, "in_dtype", {"cast in each first layer (before)": as_they_are,
                               "cast once per batch (in_dtype)": P.in_dtype}
    if change == "constants":
        return A, "_forward_kernels", {"counts at run time (before)": runtime_counts(A._forward_kernels),
                                       "counts as constants (_forward_kernels)": A._forward_kernels}
    return P, "attention", {"float32 kernels on float32 copies (before)": attention_on_copies,
                            "kernels on the bf16 bits (attention)": P.attention}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--change", choices=("bias", "attention", "pointwise", "constants", "precast"), required=True)
    p.add_argument("--rounds", type=int, default=20)
    p.add_argument("--repeats", type=int, default=6)
    p.add_argument("--float32", action="store_true", help="time the float32 round instead (--change constants only: "
                   "the other changes are bf16's alone)")
    args = p.parse_args()
    if args.float32 and args.change != "constants":
        p.error(f"--change {args.change} changes the bf16 round only; --float32 goes with --change constants")
    th.set_num_threads(2)
    load = load_average()
    from torch.profiler import ProfilerActivity, profile

    model = make_model(100_000, bf16=not args.float32)
    fill_buffer(model, 100_000)
    data = [model.replay_buffer.sample(model.batch_size) for _ in range(args.rounds)]
    module, name, options = variants(args.change)
    current = getattr(module, name)
    medians: dict[str, list[float]] = {k: [] for k in options}
    copies: dict[str, float] = {}
    calls: dict[str, float] = {}
    try:
        for _ in range(args.repeats):
            for label, value in options.items():
                setattr(module, name, value)
                for d in data[:3]:  # warm-up
                    model.update_round(d)
                times = []
                for d in data:
                    t0 = time.perf_counter()
                    model.update_round(d)
                    times.append((time.perf_counter() - t0) * 1e3)
                medians[label].append(statistics.median(times))
        for label, value in options.items():
            setattr(module, name, value)
            with profile(activities=[ProfilerActivity.CPU]) as prof:
                for d in data[:5]:
                    model.update_round(d)
            events = prof.key_averages()
            copies[label] = sum(e.count for e in events if e.key == "aten::copy_") / 5
            calls[label] = sum(e.count for e in events) / 5
    finally:
        setattr(module, name, current)
    precision = "float32" if args.float32 else "bf16"
    lines = [f"# {precision} round: {args.change}, a trial", "",
             f"`python benchmarks/maac_bf16_trial.py --change {args.change} --rounds {args.rounds} --repeats "
             f"{args.repeats}{' --float32' if args.float32 else ''}` on "
             f"{cpu_name()}, 2 torch threads, torch {th.__version__}; batch {model.batch_size}, {model.n_agents} "
             f"agents, {'float32' if args.float32 else 'under bf16 autocast'}. Load average before the run: {load}.",
             "",
             f"The update round, median of {args.rounds} rounds per block, {args.repeats} alternating blocks each, "
             "in one process on the same batches:", "",
             f"| {args.change} | block medians (ms) | median of blocks (ms) | copies per round (`aten::copy_`) | "
             "operator calls per round |",
             "|---|---|---:|---:|---:|"]
    for label, ms in medians.items():
        lines.append(f"| {label} | {', '.join(f'{m:.1f}' for m in ms)} | {statistics.median(ms):.1f} | "
                     f"{copies[label]:.0f} | {calls[label]:.0f} |")
    before, after = (statistics.median(v) for v in medians.values())
    lines += ["", f"The round after the change: {100 * (after - before) / before:+.0f} %."]
    RESULTS.mkdir(parents=True, exist_ok=True)
    suffix = "_float32" if args.float32 else ""
    (RESULTS / f"maac_bf16_trial_{args.change}{suffix}.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
