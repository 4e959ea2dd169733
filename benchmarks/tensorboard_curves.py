"""A TensorBoard-like picture of a log folder's curves, for the README (no TensorBoard server needed).

    python benchmarks/tensorboard_curves.py --logdir demo-logs/tb --out docs/img/tensorboard_quickstart.png

Reads every run under ``--logdir`` (``<env>/MAAC_1``, ``<env>/CPFA_1``, ``<env>/DDSA_1`` ...) with
TensorBoard's EventAccumulator and draws the tags a user watches first: the foraging metrics every algorithm
logs (``foraging/collected``), MAAC's losses and entropies, and CPFA's GA fitness.
"""

from __future__ import annotations

import argparse
import glob
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator  # noqa: E402

# (tag, title, x label, whether CPFA's per-trial logs belong on this panel)
PANELS = [
    ("foraging/collected", "foraging/collected (training episodes)", "env transitions", False),
    ("train/critic_loss", "train/critic_loss (MAAC)", "env transitions", False),
    ("train/entropy", "train/entropy (MAAC policies, nats)", "env transitions", False),
    ("train/attention_entropy", "train/attention_entropy (MAAC critic, nats)", "env transitions", False),
    ("foraging/agent_collisions", "foraging/agent_collisions (training episodes)", "env transitions", False),
    ("ga/best_so_far", "ga/best_so_far (CPFA GA: collected, 8 x 1000 steps)", "GA trial", True),
]


def load_runs(logdir: str) -> dict[str, EventAccumulator]:
    runs = {}
    for events in sorted(glob.glob(os.path.join(logdir, "**", "events.out.tfevents.*"), recursive=True)):
        run = os.path.relpath(os.path.dirname(events), logdir)
        if run not in runs:
            acc = EventAccumulator(os.path.dirname(events), size_guidance={"scalars": 0})
            acc.Reload()
            runs[run] = acc
    return runs


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--logdir", default="demo-logs/tb")
    p.add_argument("--out", default="docs/img/tensorboard_quickstart.png")
    args = p.parse_args()
    runs = load_runs(args.logdir)
    if not runs:
        raise SystemExit(f"no TensorBoard runs under {args.logdir}")
    fig, axes = plt.subplots(2, 3, figsize=(13, 6.5))
    for ax, (tag, title, xlabel, ga_panel) in zip(axes.flat, PANELS):
        for run, acc in runs.items():
            if tag in acc.Tags()["scalars"] and ("CPFA" in run) == ga_panel:
                events = acc.Scalars(tag)
                ax.plot([e.step for e in events], [e.value for e in events], label=run, lw=1.2,
                        marker="o" if len(events) < 5 else None)
        ax.set_title(title, fontsize=9)
        ax.set_xlabel(xlabel, fontsize=8)
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=7)
        if ax.lines:
            ax.legend(fontsize=7)
    fig.suptitle(f"TensorBoard scalars of {args.logdir} (benchmarks/tensorboard_curves.py)", fontsize=10)
    fig.tight_layout()
    os.makedirs(os.path.dirname(args.out) or ".", exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out} from {len(runs)} runs: {', '.join(runs)}")


if __name__ == "__main__":
    main()
