"""The headline table (the README's): one row per controller, from the experiments' CSVs in benchmarks/results/paper/.

    python benchmarks/paper/headline.py      # after the experiments (reproduce.py runs it last)

Writes benchmarks/results/paper/headline.md; tests/test_results_docs.py checks that the README quotes it.
"""

from __future__ import annotations

import csv

from benchmarks.paper import common as C

CONTROLLERS = ("MAAC", "MAAC sampled", "CPFA", "DDSA")
PAPER = {"MAAC": "133.58 (+9.1 % / -11.3 %)", "CPFA": "73.89 (-21.9 % / -30.7 %)"}


def read(name: str) -> list[dict]:
    path = C.RESULTS / f"{name}.csv"
    if not path.exists():
        return []
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def cell(rows: list[dict], key: str, digits: int = 1, **match) -> str:
    for r in rows:
        if all(r.get(k) == v for k, v in match.items()):
            return f"{float(r[key]):.{digits}f}"
    return "–"


def table() -> list[str]:
    t2, f6, f8 = read("table2"), read("fig6"), read("fig8")
    lines = ["| controller | collected by step 1000, semi-clustered (random / clustered change) | paper | agent "
             "collisions, semi-clustered | block collisions, blocks world |", "|---|---:|---:|---:|---:|"]
    for k in CONTROLLERS:
        semi = cell(t2, "collected_mean", controller=k, distribution="semi-clustered")
        if semi == "–":
            transfer = "not trained"
        else:
            ch = [cell(t2, "change_from_semi_pct", controller=k, distribution=d) for d in ("random", "clustered")]
            transfer = f"{semi} ({float(ch[0]):+.1f} % / {float(ch[1]):+.1f} %)"
        coll = cell(f6, "agent_collisions_mean", controller=k, distribution="semi-clustered")
        blocks = cell(f8, "block_collisions_mean", controller=k)
        lines.append(f"| {k} | {transfer} | {PAPER.get(k, '–')} | {coll} | {blocks} |")
    return lines


def run(episodes: int = C.EPISODES) -> str:
    lines = [C.seeds_line(episodes), "", *table(), "",
             "MAAC acts by argmax (as the reference evaluates); MAAC sampled samples its policy. MAAC's collisions are "
             "those of the model trained in that world (Fig. 6, Fig. 8). docs/results.md has every experiment."]
    return C.write_md(C.RESULTS / "headline.md", "Headline: the paper's experiments on our world", lines)


if __name__ == "__main__":
    print(run())
