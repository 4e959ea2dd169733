"""Experiment 4 (paper Fig. 8): agent-block collisions on ForagingRandomBlocks-v0, MAAC vs CPFA vs DDSA.

    python benchmarks/paper/fig8_block_collisions.py [--episodes 20]

MAAC trained there (30,000 episodes x 100 steps; over its committed training seeds, each by its best model on
validation and by its last, by argmax and sampled), CPFA tuned there by the GA, DDSA. The paper: MAAC 43.9 % fewer
than DDSA and 50.93 % fewer than CPFA. Writes benchmarks/results/paper/fig8.{csv,md,png}.
"""

from __future__ import annotations

from benchmarks.paper import common as C

ENTRIES = [C.Entry("DDSA", "ddsa"), C.Entry("CPFA", "cpfa_blocks"), *C.maac_entries("maac_blocks")]
# the paper's colours (DDSA pink, CPFA blue, MAAC green)
COLORS = {"DDSA": "tab:pink", "CPFA": "tab:blue", "MAAC": "tab:green", "MAAC sampled": "yellowgreen"}
PAPER_FEWER = {"DDSA": 43.9, "CPFA": 50.93}
MAAC_ROW = "MAAC, best on validation"


def run(episodes: int = C.EPISODES) -> str:
    res = {e.label: r for e in ENTRIES if (r := C.results(e, C.BLOCKS_ID, episodes))}
    rows, lines = [], [C.seeds_line(episodes), "", "| controller | agent-block collisions | collected | "
                       "agent-agent collisions |", "|---|---:|---:|---:|"]
    metrics = {"block_collisions": lambda r: r.block_collisions, "collected": lambda r: r.collected,
               "agent_collisions": lambda r: r.agent_collisions}
    for label, r in res.items():
        row = dict(controller=label, seeds=len(r))
        for key, metric in metrics.items():
            m, h, row["ci_over"] = C.stat(r, metric)
            row[f"{key}_mean"], row[f"{key}_ci95"] = round(m, 2), round(h, 2)
        rows.append(row)
        lines.append(f"| {label} | " + " | ".join(C.pm_stat(r, metric) for metric in metrics.values()) + " |")
    # the paper's comparison is made for one model; both of MAAC's argmax rows are compared, the selected one first
    for maac_row in [k for k in (MAAC_ROW, "MAAC, last") if k in res]:
        maac = C.stat(res[maac_row], metrics["block_collisions"])[0]
        for other, paper in PAPER_FEWER.items():
            if other in res:
                base = C.stat(res[other], metrics["block_collisions"])[0]
                fewer = 100 * (base - maac) / base if base else float("nan")
                word = "fewer" if fewer >= 0 else "more"
                lines.append(f"\n{maac_row} has {abs(fewer):.1f} % {word} block collisions than {other} "
                             f"(paper: {paper} % fewer).")
    # a controller that stops foraging also stops hitting blocks: contacts per resource collected, beside the totals
    per = [f"{label}: {C.stat(r, metrics['block_collisions'])[0] / c:.2f}" for label, r in res.items()
           if (c := C.stat(r, metrics["collected"])[0]) > 0]
    if per:
        lines.append("\nBlock collisions per resource collected (means' ratio): " + "; ".join(per) + ".")
    C.write_csv(C.RESULTS / "fig8.csv", rows)
    lines += ["", "A block collision is counted once per contact, however many steps it lasts (the paper's rule)."]
    names = [n for e in ENTRIES for n in C.entry_runs(e)]
    lines += C.seeds_note(ENTRIES) + C.missing_note([e.name for e in ENTRIES]) + C.provenance(names)
    text = C.write_md(C.RESULTS / "fig8.md", "Experiment 4 (Fig. 8): agent-block collisions", lines)
    plt = C.figure()
    fig, ax = plt.subplots(figsize=(7, 4))
    labels = list(res)
    stats = [C.stat(res[k], metrics["block_collisions"]) for k in labels]
    bars = ax.bar([k.replace(", ", "\n") for k in labels], [s[0] for s in stats], yerr=[s[1] for s in stats],
                  capsize=4, color=[COLORS[k.split(",")[0]] for k in labels])
    for bar, k in zip(bars, labels):
        if k.endswith(", last"):  # MAAC's last models hatched
            bar.set_hatch("//")
    C.save_figure(fig, ax, "fig8", "agent-block collisions per 1000-step episode", "Random resources + 12 blocks")
    return text

if __name__ == "__main__":
    C.cli(run, __doc__)
