"""Experiment 1 (paper Fig. 5): resources collected at steps 100 ... 1000 on semi-clustered, MAAC vs CPFA vs DDSA.

    python benchmarks/paper/fig5_foraging.py [--episodes 20]

MAAC trained on semi-clustered (over its committed training seeds, each by its best model on validation and by its
last, acting by argmax and sampled), CPFA tuned there by the GA, DDSA; writes
benchmarks/results/paper/fig5.{csv,md,png}.
"""

from __future__ import annotations

from benchmarks.paper import common as C

ENTRIES = [*C.maac_entries("maac_semi"), C.Entry("CPFA", "cpfa_semi"), C.Entry("DDSA", "ddsa")]
# the paper's colours (MAAC orange, CPFA green, DDSA blue); MAAC's last models dashed
COLORS = {"MAAC": "tab:orange", "MAAC sampled": "tab:brown", "CPFA": "tab:green", "DDSA": "tab:blue"}
ENV = C.LAYOUT_IDS["semi-clustered"]


def run(episodes: int = C.EPISODES) -> str:
    results = {e.label: (e, res) for e in ENTRIES if (res := C.results(e, ENV, episodes))}
    rows = []
    for label, (e, res) in results.items():
        for j, step in enumerate(res[0].checkpoints):
            m, h, over = C.stat(res, lambda r: r.collected_at[:, j])
            cm, _, _ = C.stat(res, lambda r: r.ceiling_at[:, j])
            rows.append(dict(controller=label, step=int(step), collected_mean=round(m, 2), collected_ci95=round(h, 2),
                             ceiling_mean=round(cm, 2), seeds=len(res), ci_over=over))
    C.write_csv(C.RESULTS / "fig5.csv", rows)
    labels = list(results)
    lines = [C.seeds_line(episodes), "", "| step | " + " | ".join(labels) + " |", "|---:|" + "---:|" * len(labels)]
    if results:
        first = next(iter(results.values()))[1][0]
        for j, step in enumerate(first.checkpoints):
            lines.append(f"| {int(step)} | " + " | ".join(
                C.pm_stat(results[k][1], lambda r: r.collected_at[:, j]) for k in labels) + " |")
        lines += ["", "Collected ÷ physical ceiling at 1000 steps: " + ", ".join(
            f"{k} {C.pm_stat(results[k][1], lambda r: 100 * r.fraction_of_ceiling)} %" for k in labels) + "."]
    names = [n for e in ENTRIES for n in C.entry_runs(e)] or [e.name for e in ENTRIES]
    lines += C.seeds_note(ENTRIES) + C.missing_note([e.name for e in ENTRIES]) + C.provenance(names)
    text = C.write_md(C.RESULTS / "fig5.md", "Experiment 1 (Fig. 5): foraging on semi-clustered", lines)
    plt = C.figure()
    fig, ax = plt.subplots(figsize=(6, 4))
    for label, (e, res) in results.items():
        steps = res[0].checkpoints
        stats = [C.stat(res, lambda r: r.collected_at[:, j]) for j in range(len(steps))]
        ax.errorbar(steps, [s[0] for s in stats], yerr=[s[1] for s in stats], marker="o", ms=4, capsize=3,
                    color=COLORS[label.split(",")[0]], ls="--" if e.which == "last" else "-", label=label)
    ax.set_xlabel("step")
    C.save_figure(fig, ax, "fig5", "resources collected",
                  f"Semi-clustered, 6 agents, {episodes} episodes (mean ± 95 % CI)")
    return text

if __name__ == "__main__":
    C.cli(run, __doc__)
