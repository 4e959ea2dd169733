"""Experiment 1 (paper Fig. 5): resources collected at steps 100 ... 1000 on semi-clustered, MAAC vs CPFA vs DDSA.

    python benchmarks/paper/fig5_foraging.py [--episodes 20]

MAAC trained on semi-clustered, CPFA tuned there by the GA, DDSA; writes benchmarks/results/paper/fig5.{csv,md,png}.
"""

from __future__ import annotations

from benchmarks.paper import common as C

MODELS = {"MAAC": "maac_semi", "MAAC sampled": "maac_semi" + C.SAMPLED, "CPFA": "cpfa_semi", "DDSA": "ddsa"}
# the paper's colours
COLORS = {"MAAC": "tab:orange", "MAAC sampled": "tab:brown", "CPFA": "tab:green", "DDSA": "tab:blue"}
ENV = C.LAYOUT_IDS["semi-clustered"]


def run(episodes: int = C.EPISODES) -> str:
    results = {label: C.evaluate(name, ENV, episodes) for label, name in MODELS.items() if C.available(name)}
    rows = []
    for label, res in results.items():
        for j, step in enumerate(res.checkpoints):
            m, h = C.mean_ci(res.collected_at[:, j])
            cm, _ = C.mean_ci(res.ceiling_at[:, j])
            rows.append(dict(controller=label, step=int(step), collected_mean=round(m, 2), collected_ci95=round(h, 2),
                             ceiling_mean=round(cm, 2)))
    C.write_csv(C.RESULTS / "fig5.csv", rows)
    labels = list(results)
    lines = [C.seeds_line(episodes), "", "| step | " + " | ".join(labels) + " |", "|---:|" + "---:|" * len(labels)]
    if results:
        first = next(iter(results.values()))
        for j, step in enumerate(first.checkpoints):
            lines.append(f"| {int(step)} | " + " | ".join(C.pm(results[k].collected_at[:, j]) for k in labels) + " |")
        lines += ["", "Collected ÷ physical ceiling at 1000 steps: " + ", ".join(
            f"{k} {C.pm(100 * results[k].fraction_of_ceiling)} %" for k in labels) + "."]
    lines += C.missing_note(list(MODELS.values())) + C.provenance(list(MODELS.values()))
    text = C.write_md(C.RESULTS / "fig5.md", "Experiment 1 (Fig. 5): foraging on semi-clustered", lines)
    plt = C.figure()
    fig, ax = plt.subplots(figsize=(6, 4))
    for label, res in results.items():
        m = res.collected_at.mean(0)
        h = [C.mean_ci(res.collected_at[:, j])[1] for j in range(len(res.checkpoints))]
        ax.errorbar(res.checkpoints, m, yerr=h, marker="o", ms=4, capsize=3, color=COLORS[label], label=label)
    ax.set_xlabel("step")
    C.save_figure(fig, ax, "fig5", "resources collected",
                  f"Semi-clustered, 6 agents, {episodes} episodes (mean ± 95 % CI)")
    return text

if __name__ == "__main__":
    C.cli(run, __doc__)
