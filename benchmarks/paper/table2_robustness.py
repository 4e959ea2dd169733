"""Experiment 2 (paper Table II): trained once on semi-clustered, evaluated on random, semi-clustered, clustered.

    python benchmarks/paper/table2_robustness.py [--episodes 20]

MAAC trained on semi-clustered (over its committed training seeds, each by its best model on validation and by its
last, by argmax and sampled), CPFA tuned there, and DDSA; collected at 1000 steps and the % change from
semi-clustered, beside the paper's numbers (the paper's MAAC beside our best-on-validation argmax row). Writes
benchmarks/results/paper/table2.{csv,md,png}.
"""

from __future__ import annotations

import numpy as np

from benchmarks.paper import common as C

ENTRIES = [*C.maac_entries("maac_semi"), C.Entry("CPFA", "cpfa_semi"), C.Entry("DDSA", "ddsa")]
PAPER = {"MAAC": {"random": 145.67, "semi-clustered": 133.58, "clustered": 118.5},
         "CPFA": {"random": 57.7, "semi-clustered": 73.89, "clustered": 51.22}}

PAPER_ROW = {"MAAC, best on validation": "MAAC", "CPFA": "CPFA"}  # our row the paper's number stands beside


def collected(r):
    return r.collected_at[:, -1]


def run(episodes: int = C.EPISODES) -> str:
    res = {(e.label, layout): C.results(e, env, episodes) for e in ENTRIES for layout, env in C.LAYOUT_IDS.items()}
    labels = [e.label for e in ENTRIES if res[(e.label, "semi-clustered")]]
    # the paper's MAAC beside our best on validation, or beside our last where no run has a validation record
    paper_rows = dict(PAPER_ROW) if "MAAC, best on validation" in labels else {"MAAC, last": "MAAC", "CPFA": "CPFA"}
    rows, lines = [], [C.seeds_line(episodes), "",
                       "Collected at 1000 steps (% change from semi-clustered); the paper's Table II in brackets.", "",
                       "| distribution | " + " | ".join(labels) + " |",
                       "|---|" + "---|" * len(labels)]
    for layout in C.LAYOUT_IDS:
        cells = []
        for label in labels:
            m, h, over = C.stat(res[(label, layout)], collected)
            base = C.stat(res[(label, "semi-clustered")], collected)[0]
            change = 100 * (m - base) / base
            paper = PAPER.get(paper_rows.get(label, ""), {}).get(layout)
            ptxt = f" [{paper}]" if paper is not None else ""
            ctxt = "" if layout == "semi-clustered" else f" ({change:+.1f} %)"
            cells.append(f"{C.pm_stat(res[(label, layout)], collected)}{ctxt}{ptxt}")
            rows.append(dict(controller=label, distribution=layout, collected_mean=round(m, 2),
                             collected_ci95=round(h, 2), change_from_semi_pct=round(change, 2), paper=paper,
                             seeds=len(res[(label, layout)]), ci_over=over))
        lines.append(f"| {layout} | " + " | ".join(cells) + " |")
    C.write_csv(C.RESULTS / "table2.csv", rows)
    names = [n for e in ENTRIES for n in C.entry_runs(e)]
    lines += C.seeds_note(ENTRIES) + C.missing_note([e.name for e in ENTRIES]) + C.provenance(names)
    text = C.write_md(C.RESULTS / "table2.md", "Experiment 2 (Table II): robustness across distributions", lines)
    plt = C.figure()
    fig, ax = plt.subplots(figsize=(8, 4))
    width = 0.8 / max(len(labels), 1)
    for k, label in enumerate(labels):
        means = [C.stat(res[(label, layout)], collected)[0] for layout in C.LAYOUT_IDS]
        errs = [C.stat(res[(label, layout)], collected)[1] for layout in C.LAYOUT_IDS]
        ax.bar(np.arange(3) + k * width, means, width, yerr=errs, capsize=3, label=label)
    ax.set_xticks(np.arange(3) + width * (len(labels) - 1) / 2, list(C.LAYOUT_IDS))
    C.save_figure(fig, ax, "table2", "collected at 1000 steps", "Trained/tuned once on semi-clustered")
    return text

if __name__ == "__main__":
    C.cli(run, __doc__)
