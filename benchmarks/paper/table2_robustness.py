"""Experiment 2 (paper Table II): trained once on semi-clustered, evaluated on random, semi-clustered, clustered.

    python benchmarks/paper/table2_robustness.py [--episodes 20]

MAAC trained on semi-clustered, CPFA tuned there, and DDSA; collected at 1000 steps and the % change from
semi-clustered, beside the paper's numbers. Writes benchmarks/results/paper/table2.{csv,md,png}.
"""

from __future__ import annotations

import numpy as np

from benchmarks.paper import common as C

MODELS = {"MAAC": "maac_semi", "MAAC sampled": "maac_semi" + C.SAMPLED, "CPFA": "cpfa_semi", "DDSA": "ddsa"}
PAPER = {"MAAC": {"random": 145.67, "semi-clustered": 133.58, "clustered": 118.5},
         "CPFA": {"random": 57.7, "semi-clustered": 73.89, "clustered": 51.22}}


def run(episodes: int = C.EPISODES) -> str:
    res = {(label, layout): C.evaluate(name, env, episodes) for label, name in MODELS.items() if C.available(name)
           for layout, env in C.LAYOUT_IDS.items()}
    labels = [k for k in MODELS if (k, "semi-clustered") in res]
    rows, lines = [], [C.seeds_line(episodes), "",
                       "Collected at 1000 steps (% change from semi-clustered); the paper's Table II in brackets.", "",
                       "| distribution | " + " | ".join(labels) + " |",
                       "|---|" + "---|" * len(labels)]
    for layout in C.LAYOUT_IDS:
        cells = []
        for label in labels:
            x = res[(label, layout)].collected_at[:, -1]
            base = res[(label, "semi-clustered")].collected_at[:, -1].mean()
            change = 100 * (x.mean() - base) / base
            paper = PAPER.get(label, {}).get(layout)
            ptxt = f" [{paper}]" if paper is not None else ""
            ctxt = "" if layout == "semi-clustered" else f" ({change:+.1f} %)"
            cells.append(f"{C.pm(x)}{ctxt}{ptxt}")
            m, h = C.mean_ci(x)
            rows.append(dict(controller=label, distribution=layout, collected_mean=round(m, 2),
                             collected_ci95=round(h, 2),
                             change_from_semi_pct=round(change, 2), paper=paper))
        lines.append(f"| {layout} | " + " | ".join(cells) + " |")
    C.write_csv(C.RESULTS / "table2.csv", rows)
    lines += C.missing_note(list(MODELS.values())) + C.provenance(list(MODELS.values()))
    text = C.write_md(C.RESULTS / "table2.md", "Experiment 2 (Table II): robustness across distributions", lines)
    plt = C.figure()
    fig, ax = plt.subplots(figsize=(6.5, 4))
    width = 0.8 / max(len(labels), 1)
    for k, label in enumerate(labels):
        means = [res[(label, layout)].collected_at[:, -1].mean() for layout in C.LAYOUT_IDS]
        errs = [C.mean_ci(res[(label, layout)].collected_at[:, -1])[1] for layout in C.LAYOUT_IDS]
        ax.bar(np.arange(3) + k * width, means, width, yerr=errs, capsize=3, label=label)
    ax.set_xticks(np.arange(3) + width * (len(labels) - 1) / 2, list(C.LAYOUT_IDS))
    C.save_figure(fig, ax, "table2", "collected at 1000 steps", "Trained/tuned once on semi-clustered")
    return text

if __name__ == "__main__":
    C.cli(run, __doc__)
