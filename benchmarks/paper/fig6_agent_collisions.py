"""Experiment 3 (paper Fig. 6): agent-agent collisions per 1000-step episode, MAAC (trained per distribution) vs DDSA.

    python benchmarks/paper/fig6_agent_collisions.py [--episodes 20]

MAAC trained on each of random, semi-clustered and clustered, evaluated there; DDSA on the same seeds. The paper:
MAAC below 100 in all three and fewer than DDSA. Writes benchmarks/results/paper/fig6.{csv,md,png}.
"""

from __future__ import annotations

import numpy as np

from benchmarks.paper import common as C

MAAC = {"random": "maac_random", "semi-clustered": "maac_semi", "clustered": "maac_clustered"}


def run(episodes: int = C.EPISODES) -> str:
    res = {}
    for layout, env in C.LAYOUT_IDS.items():
        entries = {"MAAC": MAAC[layout], "MAAC sampled": MAAC[layout] + C.SAMPLED, "DDSA": "ddsa"}
        for label, name in entries.items():
            if C.available(name):
                res[(label, layout)] = C.evaluate(name, env, episodes)
    labels = ("MAAC", "MAAC sampled", "DDSA")
    rows, lines = [], [C.seeds_line(episodes), "", "MAAC trained in each distribution, acting by its argmax (as the "
                       "reference evaluates) and by sampling its policy (as in training).", "",
                       "| distribution | " + " | ".join(f"{k} collisions" for k in labels) + " | "
                       + " | ".join(f"{k} collected" for k in labels) + " |", "|---|" + "---:|" * 2 * len(labels)]
    for layout in C.LAYOUT_IDS:
        cells = []
        for label in labels:
            r = res.get((label, layout))
            cells.append(C.pm(r.agent_collisions) if r is not None else "not trained")
            if r is not None:
                m, h = C.mean_ci(r.agent_collisions)
                rows.append(dict(controller=label, distribution=layout, agent_collisions_mean=round(m, 2),
                                 agent_collisions_ci95=round(h, 2), collected_mean=round(r.collected.mean(), 2)))
        collected = [C.pm(res[(k, layout)].collected) if (k, layout) in res else "-" for k in labels]
        lines.append(f"| {layout} | " + " | ".join(cells + collected) + " |")
    C.write_csv(C.RESULTS / "fig6.csv", rows)
    lines += ["", "A collision is counted once per contact (docs/environment.md); the paper reports MAAC below 100 "
              "per episode in all three distributions and fewer than DDSA. Read collisions beside collections: a "
              "robot that stops moving stops colliding too. Collisions per resource collected (episode totals):", ""]
    lines += ["* " + layout + ": " + ", ".join(
        f"{label} {res[(label, layout)].agent_collisions.sum() / max(res[(label, layout)].collected.sum(), 1):.2f}"
        for label in labels if (label, layout) in res) for layout in C.LAYOUT_IDS]
    lines += C.missing_note(list(MAAC.values()) + ["ddsa"]) + C.provenance(list(MAAC.values()) + ["ddsa"])
    text = C.write_md(C.RESULTS / "fig6.md", "Experiment 3 (Fig. 6): agent-agent collisions", lines)
    plt = C.figure()
    fig, ax = plt.subplots(figsize=(6, 4))
    bars = (("DDSA", "tab:blue"), ("MAAC", "tab:red"), ("MAAC sampled", "salmon"))  # the paper's colours, + sampled
    for k, (label, color) in enumerate(bars):
        means = [res[(label, l)].agent_collisions.mean() if (label, l) in res else np.nan for l in C.LAYOUT_IDS]
        errs = [C.mean_ci(res[(label, l)].agent_collisions)[1] if (label, l) in res else 0 for l in C.LAYOUT_IDS]
        ax.bar(np.arange(3) + 0.27 * k, means, 0.27, yerr=errs, capsize=3, color=color, label=label)
    ax.set_xticks(np.arange(3) + 0.27, list(C.LAYOUT_IDS))
    C.save_figure(fig, ax, "fig6", "agent-agent collisions per 1000-step episode")
    return text

if __name__ == "__main__":
    C.cli(run, __doc__)
