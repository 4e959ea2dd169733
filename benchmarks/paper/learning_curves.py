"""Learning curves of the paper runs (from the TensorBoard logs recorded in each model's JSON) as one PNG.

    python benchmarks/paper/learning_curves.py

Writes benchmarks/results/paper/learning_curves.{png,md}: MAAC's training-episode foraging/collected (100-step
episodes) per run, and CPFA's GA best-so-far per trial; the md also summarises the curves of the 256-resource runs
kept in benchmarks/paper/models/n256/.
"""

from __future__ import annotations

from benchmarks.paper import common as C


def run() -> str:
    plt = C.figure()
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4))
    lines = ["Each run's curve is stored in benchmarks/paper/models/<run>.json (exported from its TensorBoard log).",
             "", "| run | points | last value |", "|---|---:|---:|"]
    for name, run in C.RUNS.items():
        curve = C.record(name).get("learning_curve", [])
        tag, ax = ("foraging/collected", ax1) if run.algo == "maac" else ("ga/best_so_far", ax2)
        pts = [(r["step"], r[tag]) for r in curve if tag in r]
        if pts:
            ax.plot(*zip(*pts), label=name, lw=1)
            lines.append(f"| {name} | {len(pts)} | {pts[-1][1]:.1f} |")
    block = 250_000  # MAAC's curves summarised per block of training transitions: where they rise and fall
    # the paper runs, then the same runs as they trained on 256 resources before the preset moved (models/n256/, the
    # ablation docs/results.md §3 reads their curves from)
    maac = [(name, C.record(name)) for name, run in C.RUNS.items() if run.algo == "maac"]
    maac += [(f"{p.stem} (256 training resources, models/n256/)", C.record(f"{C.N256.name}/{p.stem}"))
             for p in sorted(C.N256.glob("*.json"))]
    for name, rec in maac:
        curve = [r for r in rec.get("learning_curve", []) if "rollout/ep_rew_mean" in r]
        if not curve:
            continue
        lines += ["", f"**{name}**, means over each {block:,} training transitions of the 100-step training "
                  "episodes' reward (`rollout/ep_rew_mean`, summed over the robots) and collections:", "",
                  "| transitions | reward | collected |", "|---|---:|---:|"]
        steps = sorted(r["step"] for r in curve)
        last, spacing = steps[-1], max(b - a for a, b in zip(steps, steps[1:])) if len(steps) > 1 else 0
        for start in range(0, last, block):
            part = [r for r in curve if start < r["step"] <= start + block]
            if part:
                reward = sum(r["rollout/ep_rew_mean"] for r in part) / len(part)
                collected = sum(r.get("foraging/collected", 0.0) for r in part) / len(part)
                # a run stopped mid-block: say where its last block ends, not where a full one would
                end = f"{(start + block) / 1e6:.2f}M" if start + block <= last + spacing else f"{last:,} (partial)"
                lines.append(f"| {start / 1e6:.2f}M-{end} | {reward:,.0f} | {collected:.1f} |")
    ax1.set(xlabel="training transitions", ylabel="collected per 100-step training episode", title="MAAC")
    ax2.set(xlabel="GA trial", ylabel="best mean collected so far (1000-step episodes)", title="CPFA GA")
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
        if ax.lines:
            ax.legend(fontsize=8)
    fig.tight_layout()
    C.RESULTS.mkdir(parents=True, exist_ok=True)
    fig.savefig(C.RESULTS / "learning_curves.png", dpi=110)
    plt.close(fig)
    return C.write_md(C.RESULTS / "learning_curves.md", "Learning curves", lines)


if __name__ == "__main__":
    print(run())
