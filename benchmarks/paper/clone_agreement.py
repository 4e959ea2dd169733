"""Where a MAAC policy cloned from the lookahead forager departs from it: agreement per goal, validation worlds.

    python benchmarks/paper/clone_agreement.py [--episodes 5]

The grid rows that start MAAC from the lookahead forager (docs/results.md §6) hold it, or fall short of it. This
plays each row's committed best-on-validation snapshot (benchmarks/paper/models/grid/<row>_<transitions>.pt) by
argmax on validation worlds of semi-clustered (seeds 20000 onwards; the test worlds choose nothing), in the world its
robots observe, and at every step asks the forager (maac_sb3.scripted.Lookahead) what it would do from the same
observation: which goal it has (home, a sensed resource, its plan's waypoint, its last rich site) and which move it
takes. Per goal: the share of robot-steps and how often the policy's move is the forager's. In a world with site
memory the waypoint steps are split by whether a site the forager does not go back to (fewer than 3 others sensed
there) is in view. Writes benchmarks/results/paper/clone_agreement.{md,csv}.
"""

from __future__ import annotations

import numpy as np

from benchmarks.paper import ablations as A
from benchmarks.paper import common as C
from maac_sb3.scripted.reactive import HOME, RESOURCE, SITE, WAYPOINT, Lookahead, lookahead_moves

ROWS = ("test_world_lookahead_bc", "test_world_lookahead_site_bc", "test_world_lookahead_site3_bc")
ENV_ID = C.LAYOUT_IDS["semi-clustered"]
GOALS = {HOME: "home", RESOURCE: "sensed resource", WAYPOINT: "waypoint", SITE: "site"}


class Compare:
    """Acts as the snapshot does (argmax) and counts, per goal of the forager on the same observation, the robot-steps
    and those on which the snapshot's move is the forager's; for :func:`run_episodes`."""

    def __init__(self, snap, config):
        self.snap, self.forager = snap, Lookahead(config=config)
        self.site = self.forager.layout.site if config.site_memory else None
        self.steps, self.same = {}, {}

    def _count(self, key, mask, agree):
        self.steps[key] = self.steps.get(key, 0) + int(mask.sum())
        self.same[key] = self.same.get(key, 0) + int(agree[mask].sum())

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        goal, kind, after = self.forager.goals(obs)
        theirs = lookahead_moves(self.forager.config, goal, kind, after, obs[..., self.forager.layout.own_vel])
        ours, _ = self.snap.predict(obs, deterministic=True)
        agree = np.asarray(ours).reshape(theirs.shape) == theirs
        for k, name in GOALS.items():
            self._count(name, kind == k, agree)
        if self.site is not None:
            poor = obs[..., self.site][..., 2] > 0.5
            self._count("waypoint, a poor site in view", (kind == WAYPOINT) & poor, agree)
            self._count("waypoint, no site in view", (kind == WAYPOINT) & ~poor, agree)
        return ours, state


def agreement(path, episodes: int) -> dict:
    from maac_sb3.common.evaluation import run_episodes
    from maac_sb3.common.seeds import validation_seeds
    from maac_sb3.maac.snapshot import load_policy_snapshot
    from mpe_foraging.lookup import config_for

    snap = load_policy_snapshot(str(path))
    config = config_for(ENV_ID, **{**snap.meta.get("test_world", {}), "max_steps": C.MAX_STEPS})
    compare = Compare(snap, config)
    res = run_episodes(compare, validation_seeds(episodes), config=config)
    total = sum(compare.steps[n] for n in GOALS.values())
    return {"collected": float(np.mean(res.collected_at[:, -1])),
            "goals": {k: (n / total, compare.same[k] / n) for k, n in compare.steps.items() if n}}


def run(episodes: int = 5) -> str:
    from maac_sb3.common.machine import machine_line

    marks = A.best_marks()
    lines = [f"`python benchmarks/paper/clone_agreement.py --episodes {episodes}` on {machine_line()}.", "",
             f"{episodes} validation worlds of {ENV_ID}, 1000-step episodes, each row's best-on-validation snapshot by "
             "argmax. Per goal of the lookahead forager on the same observation: share of robot-steps, and the share "
             "of them on which the policy takes the forager's move.", "",
             "| row (snapshot) | collected | goal | share of steps | same move |", "|---|---:|---|---:|---:|"]
    rows = []
    for row in ROWS:
        path = A.snapshots_dir() / f"{row}_{marks.get(row, -1)}.pt"
        if not path.exists():
            lines.append(f"| {row} | not measured yet | | | |")
            continue
        got = agreement(path, episodes)
        for goal, (share, agree) in got["goals"].items():
            rows.append(dict(row=row, mark=marks[row], collected=got["collected"], goal=goal, share=share,
                             same_move=agree))
            lines.append(f"| {row} ({marks[row]:,}) | {got['collected']:.1f} | {goal} | {100 * share:.1f} % | "
                         f"{100 * agree:.1f} % |")
    C.write_csv(C.RESULTS / "clone_agreement.csv", rows)
    return C.write_md(C.RESULTS / "clone_agreement.md", "Where the cloned policies depart from their forager", lines)


if __name__ == "__main__":
    C.cli(run, __doc__)
