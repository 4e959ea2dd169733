"""Does ``torch.compile`` speed up the critic's pass on CPU? One trial, kept so its numbers can be regenerated.

    python benchmarks/maac_compile_trial.py [--calls 40] [--bf16]

The critic's forward and backward on the paper's sizes (6 agents, batch 1024; benchmarks/maac_update.py's model
and buffer), the loss a stand-in (mean square of Q plus the attention regulariser), three ways in one process:
eager with the fused numba attention (what training runs), eager with the attention in torch operators (what a
compiled graph has to trace: numba's kernels are opaque to it), and ``torch.compile`` (inductor, default mode,
static shapes) of the forward with the torch attention, whose backward AOTAutograd compiles with it. ``--bf16``
runs all three under ``torch.autocast("cpu", bfloat16)``, as ``MAAC(bf16=True)`` does. The first compile takes
minutes on 2 cores; inductor's cache makes later runs start in seconds.

Writes benchmarks/results/maac_compile_trial[_bf16].md. Measure on a quiet machine (pause any training run).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import torch as th

from benchmarks.maac_update import fill_buffer, make_model, median_ms
from maac_sb3.common.machine import cpu_name, load_average

RESULTS = Path(__file__).resolve().parent / "results"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--calls", type=int, default=40)
    p.add_argument("--bf16", action="store_true", help="under bf16 autocast, as MAAC(bf16=True)")
    args = p.parse_args()
    th.set_num_threads(2)
    load = load_average()
    from maac_sb3.common.perf import flush_denormals, keep_freed_memory
    from maac_sb3.maac import attention as A
    from maac_sb3.maac import policies as P

    model = make_model(20_000, bf16=args.bf16)
    fill_buffer(model, 20_000)
    keep_freed_memory()
    flush_denormals()
    batch = model.prepare_batch(model.replay_buffer.sample(model.batch_size))
    critic = model.critic
    def step(forward) -> None:
        with model._autocast():  # the update's own: bf16 autocast under --bf16, nothing otherwise
            out = forward(batch.obs, batch.onehot, batch.moments)
        loss = out.q.float().square().mean() + out.attention_logit_sq.float()
        critic.optimizer.zero_grad(set_to_none=True)
        loss.backward()

    def timed(forward) -> float:
        return median_ms(lambda: step(forward), args.calls, warmup=5)[0]

    rows = [("eager, fused numba attention (training's)", timed(critic.forward))]
    fused = P.attention
    P.attention = A.attention_torch
    try:
        rows.append(("eager, attention in torch operators", timed(critic.forward)))
        compiled = th.compile(critic.forward, dynamic=False)
        t0 = time.perf_counter()
        step(compiled)
        compile_s = time.perf_counter() - t0
        rows.append(("torch.compile (inductor), attention in torch operators", timed(compiled)))
    finally:
        P.attention = fused
    name = "maac_compile_trial_bf16" if args.bf16 else "maac_compile_trial"
    lines = ["# torch.compile of the critic's pass: a trial", "",
             f"`python benchmarks/maac_compile_trial.py --calls {args.calls}{' --bf16' if args.bf16 else ''}` on "
             f"{cpu_name()}, 2 torch threads, torch {th.__version__}; batch {model.batch_size}, {model.n_agents} "
             f"agents{', under bf16 autocast' if args.bf16 else ''}. Load average before the run: {load}.", "",
             f"The critic's forward and backward, median of {args.calls} calls (the first compiled call, which "
             f"compiles or reads inductor's cache, took {compile_s:.0f} s):", "",
             "| critic forward + backward | ms |", "|---|---:|"]
    lines += [f"| {label} | {ms:.2f} |" for label, ms in rows]
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / f"{name}.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
