"""Experiment 3 (paper Fig. 6): agent-agent collisions per 1000-step episode, MAAC (trained per distribution) vs DDSA.

    python benchmarks/paper/fig6_agent_collisions.py [--episodes 20]

MAAC trained on each of random, semi-clustered and clustered, evaluated there (over its committed training seeds,
each by its best model on validation and by its last, by argmax and sampled); DDSA on the same seeds. The paper:
MAAC below 100 in all three and fewer than DDSA. Writes benchmarks/results/paper/fig6.{csv,md,png}.
"""

from __future__ import annotations

import numpy as np

from benchmarks.paper import common as C

MAAC = {"random": "maac_random", "semi-clustered": "maac_semi", "clustered": "maac_clustered"}
LABELS = [e.label for e in C.maac_entries("maac_semi")] + ["DDSA"]


def entries(layout: str) -> list[C.Entry]:
    """MAAC trained in ``layout`` (its four rows over its seeds) and DDSA."""
    return [*C.maac_entries(MAAC[layout]), C.Entry("DDSA", "ddsa")]


def collisions(r):
    return r.agent_collisions


def collected(r):
    return r.collected


def per_resource(res: list) -> float:
    """Collisions per resource collected, episode totals over every seed's test episodes."""
    return sum(r.agent_collisions.sum() for r in res) / max(sum(r.collected.sum() for r in res), 1)


def run(episodes: int = C.EPISODES) -> str:
    res = {}
    for layout, env in C.LAYOUT_IDS.items():
        for e in entries(layout):
            if got := C.results(e, env, episodes):
                res[(e.label, layout)] = got
    rows, lines = [], [C.seeds_line(episodes), "", "MAAC trained in each distribution, acting by its argmax (as the "
                       "reference evaluates) and by sampling its policy (as in training), each by its best model on "
                       "validation and its last.", "",
                       "| distribution | " + " | ".join(f"{k} collisions" for k in LABELS) + " | "
                       + " | ".join(f"{k} collected" for k in LABELS) + " |", "|---|" + "---:|" * 2 * len(LABELS)]
    for layout in C.LAYOUT_IDS:
        cells = []
        for label in LABELS:
            r = res.get((label, layout))
            missing = "no validation record" if label.startswith("MAAC") and C.available(MAAC[layout]) else \
                "not trained"  # a run published before validation has no best on validation
            cells.append(C.pm_stat(r, collisions) if r is not None else missing)
            if r is not None:
                m, h, over = C.stat(r, collisions)
                rows.append(dict(controller=label, distribution=layout, agent_collisions_mean=round(m, 2),
                                 agent_collisions_ci95=round(h, 2), collected_mean=round(C.stat(r, collected)[0], 2),
                                 seeds=len(r), ci_over=over))
        got = [C.pm_stat(res[(k, layout)], collected) if (k, layout) in res else "-" for k in LABELS]
        lines.append(f"| {layout} | " + " | ".join(cells + got) + " |")
    C.write_csv(C.RESULTS / "fig6.csv", rows)
    lines += ["", "A collision is counted once per contact (docs/environment.md); the paper reports MAAC below 100 "
              "per episode in all three distributions and fewer than DDSA. Read collisions beside collections: a "
              "robot that stops moving stops colliding too. Collisions per resource collected (episode totals, "
              "MAAC's over its seeds):", ""]
    lines += ["* " + layout + ": " + ", ".join(f"{label} {per_resource(res[(label, layout)]):.2f}" for label in LABELS
                                               if (label, layout) in res) for layout in C.LAYOUT_IDS]
    every = [e for layout in C.LAYOUT_IDS for e in entries(layout)]
    names = list(dict.fromkeys(n for e in every for n in C.entry_runs(e)))
    lines += C.seeds_note([e for e in every if e.which is not None]) + \
        C.missing_note(list(MAAC.values()) + ["ddsa"]) + C.provenance(names)
    text = C.write_md(C.RESULTS / "fig6.md", "Experiment 3 (Fig. 6): agent-agent collisions", lines)
    plt = C.figure()
    fig, ax = plt.subplots(figsize=(8, 4))
    # the paper's colours (DDSA blue, MAAC red), + sampled; MAAC's last models hatched
    bars = (("DDSA", "tab:blue"), ("MAAC, best on validation", "tab:red"), ("MAAC, last", "tab:red"),
            ("MAAC sampled, best on validation", "salmon"), ("MAAC sampled, last", "salmon"))
    width = 0.8 / len(bars)
    for k, (label, color) in enumerate(bars):
        stats = [C.stat(res[(label, l)], collisions) if (label, l) in res else (np.nan, 0, "") for l in C.LAYOUT_IDS]
        ax.bar(np.arange(3) + width * k, [s[0] for s in stats], width, yerr=[s[1] for s in stats], capsize=3,
               color=color, hatch="//" if label.endswith(", last") else None, label=label)
    ax.set_xticks(np.arange(3) + width * (len(bars) - 1) / 2, list(C.LAYOUT_IDS))
    C.save_figure(fig, ax, "fig6", "agent-agent collisions per 1000-step episode")
    return text

if __name__ == "__main__":
    C.cli(run, __doc__)
