"""The headline table (the README's): MAAC over its training seeds beside CPFA and DDSA on the test worlds.

    python benchmarks/paper/headline.py      # after the experiments (reproduce.py runs it last)

MAAC's rows are measured here, with the experiments' own evaluations (common.results: reproduce.py evaluates each
model once): every committed training seed of maac_semi (maac_semi, maac_semi_s3, ...), each by its best
checkpoint on the validation worlds and by its last (a seed lost before its budget, by its best alone, from its
final trace: common.Run.lost), from the runs' committed policy snapshots
(benchmarks/paper/models/<run>/<transitions>.pt), acting by argmax and sampled, on the test worlds of the three
layouts; a cell is the mean over the seeds with a 95 % CI over the seeds' means. CPFA's and DDSA's rows come from
the experiments' CSVs in benchmarks/results/paper/ (Table II, Fig. 6, Fig. 8). Beyond the paper, each preset of
:data:`BEYOND` (maac_sb3/hyperparams/<preset>.yml, one grid row each) gets a row from beyond.csv
(benchmarks/paper/beyond.py) once its row has three training seeds. Writes headline.{md,csv} (the csv also
gives each seed's mean, per layout, in the order of its runs);
tests/test_results_docs.py checks that the README quotes it.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass

from benchmarks.paper import common as C

CONTROLLERS = ("CPFA", "DDSA")  # from the experiments' CSVs; MAAC's rows are measured here, over its training seeds
MAAC_GROUP = "maac_semi"  # MAAC trained on semi-clustered, with its seed runs maac_semi_s3, _s4, _s6 (lost), _s5, _s7
PAPER = {"MAAC": "133.58 (+9.1 % / -11.3 %)", "CPFA": "73.89 (-21.9 % / -30.7 %)"}
WHICH = C.WHICH
FORAGER_SEEDS = 3  # what the README states holds over three training seeds


@dataclass(frozen=True)
class BeyondPreset:
    """A preset beyond the paper that the headline reports once its grid row has FORAGER_SEEDS training seeds."""

    preset: str  # maac_sb3/hyperparams/<preset>.yml: the paper preset with what the row changes, nothing else
    group: str  # its grid row in benchmarks/paper/ablations.py (its seeds: <row>_s1, <row>_s2)
    label: str  # the headline row's words
    what: str  # the note under the table


BEYOND = (
    BeyondPreset("maac_forager", "test_world_lookahead_bc", "MAAC from the lookahead forager",
                 "the search plan, cloned from a script and held by a cloning term, trained on 256 resources in "
                 "1000-step episodes"),
    BeyondPreset("maac_forager_site_plan", "test_world_lookahead_site3_plan_bc",
                 "MAAC from the site-returning lookahead forager with the chosen plan",
                 "maac_forager with site memory that keeps only rich sites and forgets one found empty, and the "
                 "search plan chosen for its forager on the validation worlds: 2 m tracks, a 1.6 m hit radius, "
                 "each robot's spiral turned a quarter turn from the last one's"),
)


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


def maac_rows(episodes: int) -> list[dict]:
    """MAAC's best-on-validation and last models of every committed training seed, by argmax and sampled, on the
    three layouts' test worlds: one row per (selection, mode) with the mean ± 95 % CI over the seeds."""
    rows = []
    for e in sorted(C.maac_entries(MAAC_GROUP), key=lambda e: not e.deterministic):  # argmax rows first
        got = list(C.results_by_run(e, C.LAYOUT_IDS["semi-clustered"], episodes))
        row = dict(mode="argmax" if e.deterministic else "sampled", selection=e.which, runs=" ".join(got),
                   seeds=len(got), marks=" ".join(str(C.selected_mark(n, e.which)) for n in got))
        if got:
            for layout, env in C.LAYOUT_IDS.items():
                res = C.results(e, env, episodes)
                m, h, over = C.stat(res, lambda r: r.collected_at[:, -1])
                row[f"{layout}_mean"], row[f"{layout}_ci95"], row["ci_over"] = m, h, over  # rounded in the csv only
                row[f"{layout}_per_seed"] = " ".join(f"{r.collected_at[:, -1].mean():.1f}" for r in res)
            semi = C.results(e, C.LAYOUT_IDS["semi-clustered"], episodes)
            row["agent_collisions_mean"] = C.stat(semi, lambda r: r.agent_collisions)[0]
            row["agent_collisions_per_seed"] = " ".join(f"{r.agent_collisions.mean():.1f}" for r in semi)
        rows.append(row)
    return rows


def maac_line(row: dict, blocks: str) -> str:
    label = f"MAAC{' sampled' if row['mode'] == 'sampled' else ''}, {WHICH[row['selection']]}"
    if not row["seeds"]:
        why = "no validation record" if row["selection"] == "best" else "not trained"
        return f"| {label} | {why} | {PAPER['MAAC'] if row['mode'] == 'argmax' else '–'} | – | {blocks} |"
    semi = row["semi-clustered_mean"]
    change = [100 * (row[f"{d}_mean"] - semi) / semi for d in ("random", "clustered")]
    seeds = f"{row['seeds']} training seed{'s' if row['seeds'] > 1 else ''}"
    return (f"| {label} ({seeds}) | {semi:.1f} ± {row['semi-clustered_ci95']:.1f} ({change[0]:+.1f} % / "
            f"{change[1]:+.1f} %) | {PAPER['MAAC'] if row['mode'] == 'argmax' else '–'} | "
            f"{row['agent_collisions_mean']:.1f} | {blocks} |")


def forager_line(beyond: list[dict], preset: BeyondPreset = BEYOND[0]) -> str | None:
    """A preset's row from beyond.csv (best on validation, argmax), once it has FORAGER_SEEDS seeds; None
    before."""
    got = {r["layout"]: r for r in beyond if r["group"] == preset.group and r["mode"] == "argmax"}
    if any(d not in got or int(got[d]["seeds"]) < FORAGER_SEEDS for d in C.LAYOUT_IDS):
        return None
    semi = float(got["semi-clustered"]["collected_mean"])
    change = [100 * (float(got[d]["collected_mean"]) - semi) / semi for d in ("random", "clustered")]
    seeds = got["semi-clustered"]["seeds"]
    return (f"| {preset.label} ({preset.preset}), best on validation ({seeds} training seeds) | "
            f"{semi:.1f} ± {float(got['semi-clustered']['collected_ci95']):.1f} ({change[0]:+.1f} % / "
            f"{change[1]:+.1f} %) | – | {float(got['semi-clustered']['agent_collisions_mean']):.1f} | – |")


def shown_presets(beyond: list[dict]) -> list[BeyondPreset]:
    """The presets of BEYOND whose rows have FORAGER_SEEDS seeds in beyond.csv: the ones the headline shows."""
    return [p for p in BEYOND if forager_line(beyond, p) is not None]


def table(episodes: int) -> tuple[list[str], list[dict]]:
    t2, f8 = read("table2"), read("fig8")
    lines = ["| controller | collected by step 1000, semi-clustered (random / clustered change) | paper | agent "
             "collisions, semi-clustered | block collisions, blocks world |", "|---|---:|---:|---:|---:|"]
    maac = maac_rows(episodes)
    for row in maac:
        label = f"MAAC{' sampled' if row['mode'] == 'sampled' else ''}, {WHICH[row['selection']]}"
        lines.append(maac_line(row, cell(f8, "block_collisions_mean", controller=label)))
    beyond = read("beyond")
    lines += [forager_line(beyond, p) for p in shown_presets(beyond)]
    f6 = read("fig6")
    for k in CONTROLLERS:
        semi = cell(t2, "collected_mean", controller=k, distribution="semi-clustered")
        if semi == "–":
            transfer = "not trained"
        else:
            ch = [cell(t2, "change_from_semi_pct", controller=k, distribution=d) for d in ("random", "clustered")]
            ci = cell(t2, "collected_ci95", controller=k, distribution="semi-clustered")
            transfer = f"{semi} ± {ci} ({float(ch[0]):+.1f} % / {float(ch[1]):+.1f} %)"
        coll = cell(f6, "agent_collisions_mean", controller=k, distribution="semi-clustered")
        blocks = cell(f8, "block_collisions_mean", controller=k)
        lines.append(f"| {k} | {transfer} | {PAPER.get(k, '–')} | {coll} | {blocks} |")
    return lines, maac


def run(episodes: int = C.EPISODES) -> str:
    lines, maac = table(episodes)
    # the csv's cells rounded as the experiments' are; the md formats the unrounded means (as fig5.md does), so the
    # two tables never round one number differently
    C.write_csv(C.RESULTS / "headline.csv", [{k: round(v, 2) if isinstance(v, float) else v for k, v in r.items()}
                                              for r in maac])
    lines = [C.seeds_line(episodes), "", *lines, *C.seeds_note(C.maac_entries(MAAC_GROUP)), "",
             "MAAC is trained on semi-clustered. Its block collisions are maac_blocks' (Fig. 8). CPFA and DDSA come "
             "from Table II and Fig. 6. docs/results.md has every experiment.",
             *(["", "Beyond the paper, from beyond.md (benchmarks/paper/beyond.py), over their training seeds by "
                "argmax: " + "; ".join(f"{p.label} (preset {p.preset}: {p.what})" for p in shown) + "."]
               if (shown := shown_presets(read("beyond"))) else [])]
    return C.write_md(C.RESULTS / "headline.md", "Headline: the paper's experiments on our world", lines)


if __name__ == "__main__":
    print(run())
