"""Beyond the paper: each MAAC preset and world option on every layout, beside CPFA and DDSA, from committed models.

    python benchmarks/paper/beyond.py [--episodes 20]

Every MAAC row is a group of training-world grid runs (benchmarks/paper/ablations.py) that differ only in their
training seed; each seed contributes the policy snapshot of its best checkpoint on the validation worlds
(benchmarks/paper/models/grid/<run>_<transitions>.pt, picked from ablation_grid.csv), so nothing here is chosen on
the test worlds. All of them trained once on semi-clustered and are tested, like CPFA (GA-tuned on semi-clustered)
and DDSA, on the four test worlds: random, semi-clustered, clustered and random with 12 blocks, each with the
paper's 256 resources and 1000-step episodes, and what the robots observe kept from training (site memory, the
team map, the search plan). A MAAC cell is the mean over its seeds with a 95 % CI over the seeds' means (Student
t, so it holds the spread between seeds and, through each mean, the test episodes'); a group with one seed so far
gives the CI over its test episodes and says so. Writes benchmarks/results/paper/beyond.{md,csv}.
"""

from __future__ import annotations

from dataclasses import dataclass


from benchmarks.paper import ablations as A
from benchmarks.paper import common as C
from benchmarks.paper import headline as H

LAYOUTS = {**C.LAYOUT_IDS, "blocks": C.BLOCKS_ID}
MODES = (("argmax", True), ("sampled", False))


@dataclass(frozen=True)
class Preset:
    label: str
    group: str  # the grid row whose seed rows (<group>, <group>_s1, ...) this preset's seeds are
    what: str


PRESETS = [
    Preset("MAAC, grid centre", "n48_spu200", "the paper's method as the grid's centre: 48 training resources, "
           "100-step episodes, 4 update rounds per 200 transitions"),
    Preset("MAAC, paper preset", "n48", "the paper preset (maac.yml) as the grid trains it, 1M transitions: the "
           "centre at the MAAC reference's rate, 4 update rounds per 100 transitions (the grid's lead)"),
    Preset("+ annealed entropy, reference rate", "n48_anneal", "n48 with alpha annealed from 0.01 to 0.001 over the "
           "run (MAAC option reward_scale_final 1000)"),
    Preset("+ site memory, reference rate", "n48_site", "n48 plus site memory (world option site_memory)"),
    Preset("+ mid-episode starts, reference rate", "n48_mid", "n48 plus mid-episode starts in training (world option "
           "mid_episode_starts 0.5)"),
    Preset("+ drawn resource count, reference rate", "n24to256", "a resource count drawn per training episode from "
           "24 to 256 (world option n_resources_min) instead of 48, at n48's rate"),
    Preset("+ search plan, reference rate", "n48_plan", "n48 plus the search plan (world option search_plan: the "
           "offset to each robot's next waypoint on DDSA's spirals at 0.5 m spacing)"),
    Preset("+ search plan rewarded in training, reference rate", "n48_plan_reward", "n48_plan with the reward r_plan "
           "0.5 per waypoint reached while empty in its training world (not in the test world)"),
    Preset("+ search plan, started from the reactive forager", "n48_plan_demo", "n48_plan whose actors are first "
           "cloned from the reactive forager that follows the plan (MAAC option demonstrator), critic warmed up "
           "for 4000 rounds"),
    Preset("+ search plan, from the forager, with a cloning term", "n48_plan_demo_bc", "n48_plan_demo with a "
           "behaviour-cloning term in every policy update (MAAC option demo_bc_weight 1)"),
    Preset("+ search plan, from the forager, cloning term, test-sized training world", "test_world_plan_demo_bc",
           "n48_plan_demo_bc trained on 256 resources in 1000-step episodes (training seeds)"),
    Preset("+ search plan, from the lookahead forager, cloning term, test-sized training world",
           "test_world_lookahead_bc", "test_world_plan_demo_bc started from the lookahead forager (demonstrator "
           "'lookahead': the same goals, each move chosen by one step of lookahead from the robot's velocity)"),
    Preset("+ search plan, lookahead forager, site return, cloning term, test-sized training world",
           "test_world_lookahead_site_bc", "test_world_lookahead_bc with site memory that forgets a site found empty "
           "(world options site_memory, site_forget_m 0.3): the forager goes back to its last rich site"),
    Preset("+ search plan, lookahead forager, rich sites only, cloning term, test-sized training world",
           "test_world_lookahead_site3_bc", "test_world_lookahead_site_bc keeping only sites where the robot sensed "
           "at least 3 others (world option site_min_richness 3), so the site flag says whether to go back"),
    Preset("+ chosen search plan, lookahead forager, rich sites only, cloning term, test-sized training world",
           "test_world_lookahead_site3_plan_bc", "test_world_lookahead_site3_bc with the plan chosen for its forager "
           "on the validation worlds: 2 m tracks, a 1.6 m hit radius, each robot's spiral turned a quarter turn from "
           "the last one's (world options search_plan_gap_m, search_plan_hit_m, search_plan_rotate)"),
    Preset("+ search plan and site memory, reference rate", "n48_plan_site", "n48 plus the search plan and site "
           "memory (world options search_plan and site_memory)"),
    Preset("+ site memory", "n48_spu200_site", "the centre plus site memory (world option site_memory)"),
    Preset("+ team map", "n48_spu200_team", "the centre plus the team map (world option team_map)"),
    Preset("+ annealed entropy", "n48_spu200_anneal", "the centre with alpha annealed from 0.01 to 0.001 over the "
           "run (MAAC option reward_scale_final 1000)"),
    Preset("+ shared recruitment", "n48_spu200_recruit", "the centre plus shared recruitment (world option "
           "recruitment)"),
    Preset("+ mid-episode starts", "n48_spu200_mid", "the centre plus mid-episode starts in training (world option "
           "mid_episode_starts 0.5)"),
]
BASELINES = {"CPFA (GA-tuned)": "cpfa_semi", "DDSA": "ddsa"}
PAPER_ROW = "n48"  # the paper preset (maac_sb3/hyperparams/maac.yml) as the grid trains it: 1M of its 3.5M


def hyperparams(group: str) -> str:
    """The shipped preset (maac_sb3/hyperparams/<preset>.yml, ``--conf-file <preset>``) that trains ``group``'s
    runs, or "" for an ablation that no preset keeps."""
    if group == PAPER_ROW:
        return "maac"
    return next((p.preset for p in H.BEYOND if p.group == group), "")


def shown(group: str) -> str:
    """The table's hyperparameters cell for ``group``'s MAAC row."""
    preset = hyperparams(group)
    if not preset:
        return "-"
    return f"`{preset}`" + (" (the paper's, 1M of its 3.5M)" if group == PAPER_ROW else "")


def seed_snapshots(group: str, marks: dict[str, int]) -> list[tuple[str, object]]:
    """(run, snapshot path) of every seed of ``group`` whose best-on-validation snapshot is committed."""
    out = []
    for name in sorted(n for n in A.ABLATIONS if A.seed_group(n) == group):
        path = A.snapshots_dir() / f"{name}_{marks.get(name, -1)}.pt"
        if path.exists():
            out.append((name, path))
    return out


def run(episodes: int = C.EPISODES) -> str:
    marks = A.best_marks()
    rows, table = [], []
    for p in PRESETS:
        seeds = seed_snapshots(p.group, marks)
        if not seeds:
            continue
        for mode, deterministic in MODES:
            cells, semi = [], None
            for layout, env_id in LAYOUTS.items():
                res = [C.evaluate_snapshot(path, env_id, episodes, deterministic) for _, path in seeds]
                m, h, over = C.over_seeds([r.collected_at[:, -1] for r in res])
                coll, _, _ = C.over_seeds([r.agent_collisions for r in res])
                semi = (m, coll) if layout == "semi-clustered" else semi
                cells.append((layout, m, h))
                rows.append(dict(preset=p.label, hyperparams=hyperparams(p.group), group=p.group, mode=mode,
                                 layout=layout, seeds=len(seeds),
                                 runs=" ".join(n for n, _ in seeds), ci_over=over, collected_mean=round(m, 2),
                                 collected_ci95=round(h, 2), agent_collisions_mean=round(coll, 2)))
            table.append((f"{p.label} ({mode}; {len(seeds)} seed{'s' if len(seeds) > 1 else ''})",
                          shown(p.group), cells, semi))
    for label, name in BASELINES.items():
        if not C.available(name):
            continue
        cells, semi = [], None
        for layout, env_id in LAYOUTS.items():
            r = C.evaluate(name, env_id, episodes)
            m, h = C.mean_ci(r.collected_at[:, -1])
            coll = float(r.agent_collisions.mean())
            semi = (m, coll) if layout == "semi-clustered" else semi
            cells.append((layout, m, h))
            rows.append(dict(preset=label, hyperparams=name, group=name, mode="scripted", layout=layout, seeds=1,
                             runs=name,
                             ci_over="episodes", collected_mean=round(m, 2), collected_ci95=round(h, 2),
                             agent_collisions_mean=round(coll, 2)))
        table.append((label, f"models/{name}.zip", cells, semi))
    C.write_csv(C.RESULTS / "beyond.csv", rows)
    lines = [C.seeds_line(episodes), "",
             "Collected by step 1000 (mean ± 95 % CI; MAAC: over training seeds where a row has several, else over "
             "test episodes). Change across layouts: the largest change of random or clustered from semi-clustered. "
             "Agent collisions on semi-clustered. Hyperparameters: the shipped preset that trains the row "
             "(`python -m maac_sb3.train --algo maac --conf-file <preset>`), \"-\" for an ablation no preset "
             "keeps.", "",
             "| preset | hyperparameters | " + " | ".join(LAYOUTS) + " | change across layouts | agent collisions |",
             "|---|---|" + "---:|" * (len(LAYOUTS) + 2)]
    for label, preset, cells, semi in table:
        by = {layout: (m, h) for layout, m, h in cells}
        change = max(abs(by[k][0] - semi[0]) / max(semi[0], 1e-9) * 100 for k in ("random", "clustered"))
        lines.append(f"| {label} | {preset} | " + " | ".join(f"{m:.1f} ± {h:.1f}" for _, m, h in cells)
                     + f" | ±{change:.0f} % | {semi[1]:.1f} |")
    lines += ["", "The rows, each a group of grid runs that differ only in their training seed "
              "(`python benchmarks/paper/ablations.py --train <run>` trains one):", ""]
    for p in PRESETS:
        seeds = seed_snapshots(p.group, marks)
        runs = ", ".join(f"`{n}` ({marks[n]:,})" for n, _ in seeds) if seeds else "not trained yet"
        lines.append(f"* {p.label}: {p.what}. Runs (best on validation at): {runs}.")
    lines += ["* CPFA: the GA-tuned parameters of benchmarks/paper/models/cpfa_semi.zip (tuned on semi-clustered). "
              "DDSA has no parameters."]
    return C.write_md(C.RESULTS / "beyond.md", "Beyond the paper: presets and world options on every layout", lines)


if __name__ == "__main__":
    C.cli(run, __doc__)
