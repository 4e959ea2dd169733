"""Where a MAAC update round's time goes, and the floor its matmuls set at the round's own shapes.

    python benchmarks/maac_round_profile.py [--rounds 20] [--threads 2] [--buffer-size 100000] [--bf16] [--mkl]
        [--batch-size 1024] [--name maac_round_profile]

The round is ``MAAC.update_round`` on the paper's sizes (benchmarks/maac_update.py's model and buffer). Two
measurements, in one process:

* **the profile**: ``torch.profiler`` over ``--rounds`` rounds, each operator's own (self) CPU time summed by
  family: matrix products (mm, bmm, addmm, ...), element-wise and reductions, the optimiser's fused Adam, copies
  and fills, everything else; what no operator accounts for (Python, numba's attention kernels, dispatch) is the
  rest of the wall time. The profiler's own overhead inflates every row a little; the whole is given beside an
  unprofiled round.
* **the matmul floor**: every matrix product of one round, by its shapes (recorded by the profiler), timed alone
  in a loop (median over repeats, inputs in cache), summed over the round. That is what the round's matmuls cost
  if nothing else ran: no round of these semantics at these shapes on this machine with torch's matmuls can be
  faster, and the element-wise traffic comes on top. Each product is timed in the dtype it ran in (``--bf16``:
  the round under ``MAAC(bf16=True)``'s autocast, whose forward products and their gradients run in bfloat16),
  on the library the round's float32 products ran on (oneDNN where ``MAAC(onednn_float32=True)``, the default,
  moves them there; ``--mkl``: the round and the floor on torch's own choice).

``--batch-size`` samples fewer rows a round than the paper's 1024: at a handful of rows the round costs what does not
shrink with the batch (operator dispatch, autograd, the optimisers, products that read whole weights for few rows).

Writes benchmarks/results/NAME.md (``--name``, default maac_round_profile, with ``--bf16``
maac_round_profile_bf16). Measure on a quiet machine (pause any training run).
"""

from __future__ import annotations

import argparse
import time
from collections import Counter
from pathlib import Path

import torch as th

from benchmarks.maac_update import fill_buffer, make_model, matmul_peak_gflops, median_ms
from maac_sb3.common.machine import cpu_name, load_average

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results"

# the kernels that compute, timed alone below; baddbmm_ is the critic's Q head accumulating its second product in place
PRODUCTS = ("aten::mm", "aten::bmm", "aten::addmm", "aten::baddbmm", "aten::baddbmm_")
MATMUL = {*PRODUCTS, "aten::addbmm", "aten::matmul", "aten::linear", "aten::_addmm_activation"}
ADAM = {"aten::_fused_adam_", "aten::_fused_adamw_"}
COPY = {"aten::copy_", "aten::fill_", "aten::zero_", "aten::zeros", "aten::empty", "aten::empty_strided",
        "aten::clone", "aten::contiguous", "aten::index", "aten::index_select", "aten::gather", "aten::cat",
        "aten::stack", "aten::to", "aten::_to_copy", "aten::empty_like", "aten::zeros_like", "aten::ones_like"}


def family(name: str) -> str:
    if name in MATMUL:
        return "matrix products"
    if name in ADAM:
        return "optimiser (fused Adam)"
    if name in COPY:
        return "copies, fills, allocation, indexing"
    return "element-wise, reductions, everything else torch runs"


def profile(model, rounds: int):
    """Self CPU time per family (ms per round), operator calls per round, and one round's matmuls by shapes and
    dtype."""
    from torch.profiler import ProfilerActivity, profile as torch_profile

    data = [model.replay_buffer.sample(model.batch_size) for _ in range(rounds)]
    t0 = time.perf_counter()
    with torch_profile(activities=[ProfilerActivity.CPU], record_shapes=True) as prof:
        for d in data:
            model.update_round(d)
    wall = (time.perf_counter() - t0) * 1e3 / rounds
    by_family, calls, shapes = Counter(), 0, Counter()
    for e in prof.key_averages():
        by_family[family(e.key)] += e.self_cpu_time_total / 1e3 / rounds
        calls += e.count
    for e in prof.events():
        # under autocast the product the code calls (float32 inputs) casts them and calls the bf16 product inside
        # it: only the innermost one computes
        if e.name in PRODUCTS and e.input_shapes and not any(c.name in PRODUCTS for c in e.cpu_children):
            dtype = next((d for d in e.input_dtypes if d), "float")
            shapes[(e.name, tuple(tuple(s) for s in e.input_shapes), dtype)] += 1 / rounds
    return wall, dict(by_family), calls / rounds, shapes


def isolated_ms(op: str, shapes: tuple, dtype: str = "float", repeats: int = 50) -> float:
    """One matrix product of these shapes and this dtype (the profiler's name: float, c10::BFloat16) on its own
    (median ms, inputs in cache)."""
    dt = th.bfloat16 if "BFloat16" in dtype else th.float32
    ins = [th.randn(*s, dtype=dt) if len(s) else th.tensor(1.0, dtype=dt) for s in shapes]
    if op == "aten::mm":
        fn = lambda: th.mm(ins[0], ins[1])  # noqa: E731
    elif op == "aten::bmm":
        fn = lambda: th.bmm(ins[0], ins[1])  # noqa: E731
    elif op == "aten::addmm":
        fn = lambda: th.addmm(ins[0], ins[1], ins[2])  # noqa: E731
    elif op == "aten::baddbmm":
        fn = lambda: th.baddbmm(ins[0], ins[1], ins[2])  # noqa: E731
    else:  # aten::baddbmm_, accumulating into its first input as the round does
        fn = lambda: ins[0].baddbmm_(ins[1], ins[2])  # noqa: E731
    return median_ms(fn, repeats, warmup=5)[0]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--rounds", type=int, default=20)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--buffer-size", type=int, default=100_000)
    p.add_argument("--bf16", action="store_true", help="profile the round under MAAC(bf16=True)'s autocast")
    p.add_argument("--mkl", action="store_true", help="float32 matmuls on torch's choice (MAAC(onednn_float32="
                   "False)) where the default moves them to oneDNN")
    p.add_argument("--batch-size", type=int, default=None, help="rows a round (default the model's, the paper's 1024)")
    p.add_argument("--name", default=None, help="results file name (default maac_round_profile[_bf16])")
    args = p.parse_args()
    if args.batch_size is not None and args.batch_size < 1:
        p.error(f"--batch-size must be at least 1, not {args.batch_size}")
    out_name = args.name or ("maac_round_profile_bf16" if args.bf16 else "maac_round_profile")
    th.set_num_threads(args.threads)
    load_before = load_average()
    from maac_sb3.common.perf import flush_denormals, float32_matmul_library, keep_freed_memory, \
        onednn_float32_matmuls

    model = make_model(args.buffer_size, bf16=args.bf16)
    if args.batch_size:
        model.batch_size = args.batch_size
    model.onednn_float32 = not args.mkl
    library = float32_matmul_library(model.onednn_float32) or "torch's choice"
    fill_buffer(model, args.buffer_size)
    keep_freed_memory()
    flush_denormals()
    plain = lambda: model.update_round(model.replay_buffer.sample(model.batch_size))  # noqa: E731
    plain_ms, plain_min = median_ms(plain, args.rounds, warmup=5)
    wall, by_family, calls, shapes = profile(model, args.rounds)
    with onednn_float32_matmuls(model.onednn_float32):  # the floor on the library the round's products ran on
        floor = {key: isolated_ms(*key) * n for key, n in shapes.items()}
        peak = matmul_peak_gflops()
    floor_ms = sum(floor.values())
    peak_bf16 = matmul_peak_gflops(th.bfloat16) if args.bf16 else None
    flops = sum(2 * n * _mm_flops(op, s) for (op, s, _), n in shapes.items())
    n_bf16 = sum(n for (_, _, d), n in shapes.items() if "BFloat16" in d)
    accounted = sum(by_family.values())
    lines = ["# MAAC update round: where the time goes", "",
             f"`python benchmarks/maac_round_profile.py --rounds {args.rounds} --threads {args.threads} "
             f"--buffer-size {args.buffer_size}{' --bf16' if args.bf16 else ''}{' --mkl' if args.mkl else ''}"
             f"{f' --batch-size {args.batch_size}' if args.batch_size else ''}"
             f"{f' --name {args.name}' if args.name else ''}` on "
             f"{cpu_name()}, "
             f"{args.threads} torch threads, torch "
             f"{th.__version__}; batch {model.batch_size}, {model.n_agents} agents. Load average before the run: "
             f"{load_before}. Float32 matmuls on {library}."
             + (" The round runs under bf16 autocast (`MAAC(bf16=True)`)." if args.bf16 else ""),
             "",
             f"An unprofiled round: **{plain_ms:.1f} ms** median ({plain_min:.1f} min) over {args.rounds} rounds; "
             f"profiled: {wall:.1f} ms, {calls:.0f} operator calls per round.", "",
             "| per round, profiled | ms | of the profiled round |", "|---|---:|---:|"]
    for name, ms in sorted(by_family.items(), key=lambda kv: -kv[1]):
        lines.append(f"| {name} (operators' self time) | {ms:.1f} | {100 * ms / wall:.0f} % |")
    lines.append(f"| not in any operator (Python, numba's attention kernels, dispatch) | {wall - accounted:.1f} | "
                 f"{100 * (wall - accounted) / wall:.0f} % |")
    lines += ["", f"The matmul floor: the round's {sum(shapes.values()):.0f} matrix products "
              f"({flops / 1e9:.2f} GFLOP of the round's matmuls; {n_bf16:.0f} of them in bf16) timed alone at their "
              f"own shapes and dtypes sum to **{floor_ms:.1f} ms** ({flops / floor_ms / 1e6:.0f} GFLOP/s; a 2048² "
              f"float32 product reaches {peak:.0f} GFLOP/s in the same run"
              + (f", a bf16 one {peak_bf16:.0f}" if peak_bf16 else "") + "). The costliest shapes:", "",
              "| operator | input shapes | dtype | per round | alone, ms each | ms per round |",
              "|---|---|---|---:|---:|---:|"]
    for (op, s, d), ms in sorted(floor.items(), key=lambda kv: -kv[1])[:12]:
        n = shapes[(op, s, d)]
        shown = " · ".join("x".join(map(str, x)) for x in s if x)
        lines.append(f"| {op} | {shown} | {d.replace('c10::', '')} | {n:g} | {ms / n:.3f} | {ms:.2f} |")
    lines += ["", "Reading it: a round of these semantics cannot run faster than its matmul floor plus the "
              "element-wise passes it needs; the rows above say how much of today's round each part is."]
    (RESULTS / f"{out_name}.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


def _mm_flops(op: str, shapes: tuple) -> float:
    """Multiply-adds of one product from its input shapes (the bias of addmm/baddbmm is not a product)."""
    a, b = (shapes[0], shapes[1]) if op in ("aten::mm", "aten::bmm") else (shapes[1], shapes[2])
    batch = a[0] if len(a) == 3 else 1
    return batch * a[-2] * a[-1] * b[-1]


if __name__ == "__main__":
    main()
