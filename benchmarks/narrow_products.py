"""The update round's narrow products (5 action outputs) in the layout they run in and transposed.

    python benchmarks/narrow_products.py [--threads 2] [--repeats 50] [--name narrow_products]

The per-agent output layers (the critic's Q head and the actors' last layer, ``AgentLinear(128, 5)``) run as
``bmm((N, B, 128), (N, 128, 5))`` forward and ``bmm((N, 128, B), (N, B, 5))`` for their weight gradient. A product
whose output is 5 wide can also be run with the 5 as its rows: ``bmm(W^T, x^T)^T`` and ``bmm(g^T, x)^T`` give the
same numbers (to float round-off) with the operands' transposes as strided views, no copies. This times each form at
the round's shapes (N = 6 agents, B = 1024 rows, float32 on torch's choice of library), and the layer's whole
forward and backward by autograd of each form (for the transposed one autograd's input gradient is then the
transposed ``bmm(W, g^T)``, not the ``bmm(g, W^T)`` of the table), and writes benchmarks/results/<name>.md. The
timed transposed forward leaves its output a strided view: what later operators pay to read it is not counted.
An output layer with its own backward (the forward and the weight gradient transposed) was tried in the round on
an AVX2-only EPYC and not kept (docs/maac.md, Speed).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch as th

from benchmarks.maac_update import median_ms
from maac_sb3.common.machine import command_line, cpu_name, load_average

RESULTS = Path(__file__).resolve().parent / "results"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=50)
    parser.add_argument("--name", default="narrow_products")
    args = parser.parse_args()
    th.set_num_threads(args.threads)
    load_before = load_average()
    g = th.Generator().manual_seed(0)
    n, b, h, a = 6, 1024, 128, 5
    x = th.randn(n, b, h, generator=g, requires_grad=True)
    w = th.randn(n, h, a, generator=g, requires_grad=True)
    grad = th.randn(n, b, a, generator=g)
    xd, wd = x.detach(), w.detach()
    products = [  # (what, form, fn)
        ("forward (N, B, 128) · (N, 128, 5)", "as the round runs it: bmm(x, W)", lambda: th.bmm(xd, wd)),
        ("", "transposed: bmm(W^T, x^T)^T", lambda: th.bmm(wd.transpose(1, 2), xd.transpose(1, 2)).transpose(1, 2)),
        ("weight gradient (N, 128, B) · (N, B, 5)", "as autograd runs it: bmm(x^T, g)",
         lambda: th.bmm(xd.transpose(1, 2), grad)),
        ("", "transposed: bmm(g^T, x)^T", lambda: th.bmm(grad.transpose(1, 2), xd).transpose(1, 2)),
        ("input gradient (N, B, 5) · (N, 5, 128)", "as autograd runs it: bmm(g, W^T)",
         lambda: th.bmm(grad, wd.transpose(1, 2))),
        ("reference: a square layer (N, B, 128) · (N, 128, 128)", "bmm(x, W)",
         (lambda sq: lambda: th.bmm(xd, sq))(th.randn(n, h, h, generator=g))),
    ]
    rows = [(what, form, median_ms(fn, args.repeats)[0]) for what, form, fn in products]

    def layer(transposed: bool):
        def run():
            out = (th.bmm(w.transpose(1, 2), x.transpose(1, 2)).transpose(1, 2) if transposed else th.bmm(x, w))
            out.backward(grad)
            x.grad = w.grad = None
        return run

    whole = [(form, median_ms(layer(t), args.repeats)[0]) for form, t in (("bmm(x, W)", False),
                                                                        ("bmm(W^T, x^T)^T", True))]
    with th.no_grad():
        plain = th.bmm(xd, wd)
        diff = (th.bmm(wd.transpose(1, 2), xd.transpose(1, 2)).transpose(1, 2) - plain).abs().max().item()
    for what, form, ms in rows:
        print(f"{what[:40]:40s} {form:36s} {ms:7.3f} ms")
    for form, ms in whole:
        print(f"layer forward+backward, {form:20s} {ms:7.3f} ms")
    command = command_line("benchmarks/narrow_products.py")
    lines = [
        "# The round's narrow products, as they run and transposed",
        "",
        f"`{command}` on {cpu_name()}, {args.threads} torch threads, torch {th.__version__}, float32 on torch's "
        f"choice of library; N = {n}, B = {b}. Median of {args.repeats} calls. Load average before the run: "
        f"{load_before}.",
        "",
        "| product | form | median ms |",
        "|---|---|---:|",
        *[f"| {what} | {form} | {ms:.3f} |" for what, form, ms in rows],
        "",
        "The output layer's forward and backward (autograd of the form; x and W both need their gradients):",
        "",
        "| form | median ms |",
        "|---|---:|",
        *[f"| {form} | {ms:.3f} |" for form, ms in whole],
        "",
        f"Largest difference between the two forward forms: {diff:.2e} (outputs up to {plain.abs().max():.1f}).",
    ]
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / f"{args.name}.md").write_text("\n".join(lines) + "\n")
    print(f"wrote {RESULTS / (args.name + '.md')}")


if __name__ == "__main__":
    main()
