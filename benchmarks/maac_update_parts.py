"""What the speed work on MAAC's update round bought, part by part, measured in one run.

    python benchmarks/maac_update_parts.py [--against REV] [--rounds 40] [--repeats 2] [--out NAME.md] [--bf16]

* the critic's attention core alone, on the paper's shapes (6 agents, batch 1024, 4 heads of 32): torch
  operators (``attention_torch``) against the fused numba kernels (``attention``), forward without gradients,
  and forward plus backward;
* page faults per update round without and with ``keep_freed_memory`` (each in a fresh process, since glibc's
  setting holds for the whole process);
* the whole round (1M-transition buffer, as ``benchmarks/maac_update.py`` times it) of this checkout against
  the code at git revision ``--against`` (default: the commit before the fused attention), in alternating fresh
  processes, ``--repeats`` each (2 by default; more where the machine's speed drifts), the first of each pair
  alternating too: the honest before-and-after on the same machine at the same time.

``--bf16`` measures all of it under ``MAAC(bf16=True)``'s autocast: the attention core on bf16 projections (the
fused kernels then run on their bf16 bits) and both rounds in bf16.

Writes benchmarks/results/maac_update_parts.md. Time it on a quiet machine (pause a training run first).
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path

from benchmarks.checkouts import ROOT, run_in, worktree
from maac_sb3.common.machine import code_version, cpu_name, load_average

RESULTS = ROOT / "benchmarks" / "results"
BEFORE = "9a17cce"  # the last commit before the fused attention core and keep_freed_memory

# run inside a fresh interpreter on the code of the checkout ``root`` (fresh_round sets cwd and PYTHONPATH)
ROUND = r"""
import sys, resource
root, malloc = sys.argv[1], sys.argv[2] == "1"
import torch as th
th.set_num_threads(2)
from benchmarks.maac_update import make_model, fill_buffer, median_ms
import maac_sb3
assert maac_sb3.__file__.startswith(root), maac_sb3.__file__
model = make_model(int(sys.argv[3]), **({"bf16": True} if sys.argv[5] == "1" else {}))
fill_buffer(model, int(sys.argv[3]))
from maac_sb3.common import perf
if malloc and hasattr(perf, "keep_freed_memory"):
    perf.keep_freed_memory()
perf.flush_denormals()
f = lambda: model.update_round(model.replay_buffer.sample(1024))
for _ in range(5):
    f()
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
med, best = median_ms(f, int(sys.argv[4]), warmup=0)
faults = (resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before) / int(sys.argv[4])
print(f"RESULT {med:.2f} {best:.2f} {faults:.1f}")
"""


def fresh_round(root: Path, malloc: bool, buffer: int, rounds: int, bf16: bool = False
                ) -> tuple[float, float, float]:
    """One round's timing in a fresh interpreter on the code of checkout ``root``."""
    out = run_in(root, ROUND, str(root), "1" if malloc else "0", str(buffer), str(rounds), "1" if bf16 else "0")
    line = next(x for x in out.splitlines() if x.startswith("RESULT"))
    med, best, faults = map(float, line.split()[1:])
    return med, best, faults


def attention_rows(repeats: int = 30, bf16: bool = False) -> list[tuple[str, float, float]]:
    import contextlib

    import torch as th

    from benchmarks.maac_update import median_ms
    from maac_sb3.maac.attention import attention, attention_torch

    th.set_num_threads(2)
    n, b, heads, hidden = 6, 1024, 4, 128
    mask = th.eye(n, dtype=th.bool).view(n, 1, 1, n)
    dtype = th.bfloat16 if bf16 else th.float32
    q, k, v = (th.randn(n, b, hidden, dtype=dtype, requires_grad=True) for _ in range(3))
    grad_x = th.randn(n, b, hidden)
    grads = {th.float32: grad_x, th.bfloat16: grad_x.bfloat16()}  # in x's dtype: no promotion timed with the core
    cast = (lambda: th.autocast("cpu", dtype=th.bfloat16)) if bf16 else contextlib.nullcontext

    def timed(fn) -> float:
        return median_ms(fn, repeats)[0]

    rows = []
    for name, core in (("torch operators", lambda: attention_torch(q, k, v, heads, mask)),
                       ("fused numba kernels", lambda: attention(q, k, v, heads, mask))):
        def forward(core=core):
            with th.no_grad(), cast():
                core()

        def both(core=core):
            with cast():
                x, _, reg = core()
            ((x * grads[x.dtype]).sum() + reg).backward()

        rows.append((name, timed(forward), timed(both)))
    return rows


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--against", default=BEFORE, help=f"git revision to compare the round with (default {BEFORE})")
    p.add_argument("--rounds", type=int, default=40)
    p.add_argument("--buffer-size", type=int, default=1_000_000)
    p.add_argument("--repeats", type=int, default=2, help="fresh processes per checkout, alternating")
    p.add_argument("--bf16", action="store_true", help="everything under MAAC(bf16=True)'s autocast")
    p.add_argument("--out", default="maac_update_parts.md", help="results file name in benchmarks/results/ (another "
                   "name keeps the committed comparison when measuring a later change)")
    args = p.parse_args()
    load = load_average()
    att = attention_rows(bf16=args.bf16)
    faults = {m: fresh_round(ROOT, m, 100_000, args.rounds, args.bf16) for m in (False, True)}
    rounds: dict[str, list[tuple[float, float, float]]] = {"before": [], "after": []}
    order: list[tuple[str, int]] = []  # (label, repeat) in the order the processes ran, for the table
    with worktree(args.against) as old:
        for k in range(args.repeats):
            pair = (("before", old), ("after", ROOT))
            for label, root in pair if k % 2 == 0 else pair[::-1]:
                rounds[label].append(fresh_round(root, True, args.buffer_size, args.rounds, args.bf16))
                order.append((label, k))
    rev = code_version()["commit"][:7]  # this checkout's HEAD, as every run's manifest records it
    lines = ["# MAAC update round: the speed work, part by part", "",
             f"`python benchmarks/maac_update_parts.py --against {args.against}"
             f"{'' if args.out == 'maac_update_parts.md' else ' --out ' + args.out}"
             f"{' --buffer-size ' + str(args.buffer_size) if args.buffer_size != 1_000_000 else ''}"
             f"{' --rounds ' + str(args.rounds) if args.rounds != 40 else ''}"
             f"{' --repeats ' + str(args.repeats) if args.repeats != 2 else ''}"
             f"{' --bf16' if args.bf16 else ''}` at {rev} on {cpu_name()}, 2 torch "
             f"threads; load average before the run {load}.", "",
             "The critic's attention core alone (6 agents, batch 1024, 4 heads of 32"
             + (", bf16 projections under autocast" if args.bf16 else "") + "), median of 30 calls:", "",
             "| core | forward, no gradients (ms) | forward and backward (ms) |", "|---|---:|---:|"]
    lines += [f"| {name} | {fwd:.2f} | {both:.2f} |" for name, fwd, both in att]
    lines += ["", f"Page faults per update round (100k-transition buffer, {args.rounds} rounds, fresh processes): "
              f"{faults[False][2]:.0f} without `keep_freed_memory`, {faults[True][2]:.1f} with it "
              f"(rounds {faults[False][0]:.1f} and {faults[True][0]:.1f} ms).", "",
              f"The whole round ({args.buffer_size:,}-transition buffer, median of {args.rounds} rounds), this "
              f"checkout against {args.against}, alternating fresh processes:", "",
              "| run | code at | median ms | min ms |", "|---|---|---:|---:|"]
    code = {"before": args.against, "after": rev}
    for label, k in order:
        med, best, _ = rounds[label][k]
        lines.append(f"| {label} {k + 1} | {code[label]} | {med:.1f} | {best:.1f} |")
    before = statistics.mean(r[0] for r in rounds["before"])
    after = statistics.mean(r[0] for r in rounds["after"])
    change = 100 * (after / before - 1)
    lines += ["", f"Mean of the medians: {before:.1f} ms before, {after:.1f} ms after ({change:+.0f} %)."]
    if args.repeats > 2:  # a drifting machine: the median of the medians too
        mid = {label: statistics.median(r[0] for r in rounds[label]) for label in rounds}
        lines[-1] += (f" Median of the medians: {mid['before']:.1f} before, {mid['after']:.1f} after "
                      f"({100 * (mid['after'] / mid['before'] - 1):+.0f} %).")
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / args.out).write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
