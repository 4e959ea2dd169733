"""Experiment 4 (paper Fig. 8): agent-block collisions on ForagingRandomBlocks-v0, MAAC vs CPFA vs DDSA.

    python benchmarks/paper/fig8_block_collisions.py [--episodes 20]

MAAC trained there (30,000 episodes x 100 steps), CPFA tuned there by the GA, DDSA. The paper: MAAC 43.9 % fewer
than DDSA and 50.93 % fewer than CPFA. Writes benchmarks/results/paper/fig8.{csv,md,png}.
"""

from __future__ import annotations

from benchmarks.paper import common as C

MODELS = {"DDSA": "ddsa", "CPFA": "cpfa_blocks", "MAAC": "maac_blocks", "MAAC sampled": "maac_blocks" + C.SAMPLED}
# the paper's colours
COLORS = {"DDSA": "tab:pink", "CPFA": "tab:blue", "MAAC": "tab:green", "MAAC sampled": "yellowgreen"}
PAPER_FEWER = {"DDSA": 43.9, "CPFA": 50.93}


def run(episodes: int = C.EPISODES) -> str:
    res = {label: C.evaluate(name, C.BLOCKS_ID, episodes) for label, name in MODELS.items() if C.available(name)}
    rows, lines = [], [C.seeds_line(episodes), "", "| controller | agent-block collisions | collected | "
                       "agent-agent collisions |", "|---|---:|---:|---:|"]
    for label, r in res.items():
        m, h = C.mean_ci(r.block_collisions)
        rows.append(dict(controller=label, block_collisions_mean=round(m, 2), block_collisions_ci95=round(h, 2),
                         collected_mean=round(r.collected.mean(), 2),
                         agent_collisions_mean=round(r.agent_collisions.mean(), 2)))
        lines.append(f"| {label} | {C.pm(r.block_collisions)} | {C.pm(r.collected)} | {C.pm(r.agent_collisions)} |")
    if "MAAC" in res:
        maac = res["MAAC"].block_collisions.mean()
        for other, paper in PAPER_FEWER.items():
            if other in res:
                base = res[other].block_collisions.mean()
                fewer = 100 * (base - maac) / base if base else float("nan")
                word = "fewer" if fewer >= 0 else "more"
                lines.append(f"\nMAAC has {abs(fewer):.1f} % {word} block collisions than {other} "
                             f"(paper: {paper} % fewer).")
    C.write_csv(C.RESULTS / "fig8.csv", rows)
    lines += ["", "A block collision is counted once per contact, however many steps it lasts (the paper's rule)."]
    lines += C.missing_note(list(MODELS.values())) + C.provenance(list(MODELS.values()))
    text = C.write_md(C.RESULTS / "fig8.md", "Experiment 4 (Fig. 8): agent-block collisions", lines)
    plt = C.figure()
    fig, ax = plt.subplots(figsize=(5, 4))
    labels = list(res)
    ax.bar(labels, [res[k].block_collisions.mean() for k in labels],
           yerr=[C.mean_ci(res[k].block_collisions)[1] for k in labels], capsize=4,
           color=[COLORS[k] for k in labels])
    C.save_figure(fig, ax, "fig8", "agent-block collisions per 1000-step episode", "Random resources + 12 blocks")
    return text

if __name__ == "__main__":
    C.cli(run, __doc__)
