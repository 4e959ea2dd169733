"""Why MAAC falls behind on 1000-step episodes: short MAAC runs that change one thing, against the paper's run.

    python benchmarks/paper/ablations.py                       # evaluate the ablations trained so far
    python benchmarks/paper/ablations.py --train horizon_1000  # train (or resume) one first, then evaluate
    python benchmarks/paper/ablations.py --grid-only           # the training-world grid's table alone

Each ablation is maac on ForagingSemiClustered-v0 with the paper's hyperparameters and one change, trained for
its budget (500k transitions unless it says otherwise) into runs/paper/ablations/<name>/ (git-ignored; it resumes
from its last checkpoint like the paper runs). Each of these first ablations keeps the 256 training resources of
the paper run it changes (maac_semi as it trained before the preset moved to 48 resources), and its checkpoint at its
budget is compared with that run's own at the same budget (measured while it was on disk, kept in the committed
ablations.csv), both acting by argmax and by sampling, on the evaluation seeds of every
experiment (nothing is tuned on them: each ablation is one fixed run). A test episode keeps what the ablation
changed in the robots' observation (shared detections), not its training episodes' length or reward. Writes
benchmarks/results/paper/ablations.{md,csv}.

The checkpoints are not committed (the run folders are gigabytes with their replay buffers). A row whose
checkpoint is no longer on disk is kept as the committed ablations.csv has it, what this script measured when
the checkpoint was there, and the table marks it; a row never measured says "not trained".

The training-world grid (``grid(...)`` rows: the paper preset trained in another world, 1M transitions, judged
at every 100k checkpoint) has its own table, ablation_grid.{md,csv}: each checkpoint on the validation worlds
(what selects) and on the test worlds (what is reported), the best on validation beside the last, and a policy
snapshot of each in benchmarks/paper/models/grid/. Rows already in ablation_grid.csv are not measured again
unless ``--remeasure``. The grid's runs, one after another, as a session queues them:

    for n in n48_spu200 n256_spu200 n48_spu200_site n24_spu200 n48_spu200_mid n48_spu200_recruit n96_spu200; do
        python benchmarks/paper/ablations.py --train $n --skip-evaluation; done
    for n in n48 n48_anneal n48_site n48_mid n48_spu50 n24to256 n48_plan n48_plan_reward n48_plan_demo; do
        python benchmarks/paper/ablations.py --train $n --skip-evaluation; done
    for n in n48_plan_demo_bc test_world_plan_demo_bc test_world_lookahead_bc test_world_lookahead_site_bc \
             test_world_lookahead_site3_bc test_world_lookahead_bc03 test_world_lookahead_site3_plan_bc \
             n48_plan_site n48_len200_spu200; do
        python benchmarks/paper/ablations.py --train $n --skip-evaluation; done
    python benchmarks/paper/ablations.py --train n48_buffer_1_5M --skip-evaluation  # on from n48's 1M (start)
    for n in n48_s3 n48_buffer_1_5M_s3 n48_buffer_1M_s3; do  # the buffer test again, on seed 3, with its pair
        python benchmarks/paper/ablations.py --train $n --skip-evaluation; done
    # the normaliser test: maac_semi_s5's first 1M as a grid row, then both go on from its 1M checkpoint
    python benchmarks/paper/ablations.py --train n48_s5 --skip-evaluation
    python benchmarks/paper/reproduce.py --start-from maac_semi_s5=n48_s5 --retrain maac_semi_s5 --train-only
    python benchmarks/paper/ablations.py --train n48_stats_all_s5 --skip-evaluation
    for n in n48_bf16 n48_bf16_s1 n48_bf16_s2; do  # bf16 against float32 (n48's own seeds 0, 1, 2 at 500k)
        python benchmarks/paper/ablations.py --train $n --skip-evaluation; done
    python benchmarks/paper/ablations.py --train n48_buffer_3_5M_s7 --skip-evaluation  # a buffer as large as the run
    python benchmarks/paper/ablations.py --train n48_mid_2M --skip-evaluation  # on from n48_mid's 1M (start)
    for n in n48_spu50_s1 n48_spu50_s2; do  # does learning follow rounds on more than one seed?
        python benchmarks/paper/ablations.py --train $n --skip-evaluation; done
    for n in n96_spu200_s1 n96_spu200_s2; do  # does 96 training resources beat 48 at the paper code's rate?
        python benchmarks/paper/ablations.py --train $n --skip-evaluation; done
    python benchmarks/paper/ablations.py --train n96 --skip-evaluation  # and at the reference's rate?
    for n in n96_s1 n96_s2; do  # its seeds, if it is to be stated against n48's five
        python benchmarks/paper/ablations.py --train $n --skip-evaluation; done
    python benchmarks/paper/ablations.py --train n48_spu200_2M --skip-evaluation  # the paper code's rate to 2M, from 0
    python benchmarks/paper/ablations.py --train n48_spu200_2M_s1 --skip-evaluation  # and its seed 1
    python benchmarks/paper/ablations.py --train n48_spu200_2M_s2 --skip-evaluation  # and its seed 2
    python benchmarks/paper/ablations.py --grid-only

Every row trained before the presets took ``bf16: auto`` trained in float32 (its config.yml has no bf16 key); on a CPU
with bf16 matrix instructions such a row trained again today autocasts to bf16, unless ``-params bf16:False``.

A row with ``start`` goes on from that row's finished run (common.start_from: its folder is copied, the row's
``-params`` written into the copy's config.yml, so ``n48_buffer_1_5M`` resumes n48's 1M checkpoint with a larger
replay buffer, grown from n48's); the table takes its first checkpoints' rows from that row's.

The same rows as trials of an optuna study, so that the queue spreads over machines that share one database
(and runs/): ``--study STORAGE [--train ROW ...]`` (benchmarks/paper/grid_study.py); on one machine it runs them
one after another, as the loop above does.

Then training seeds 1 and 2 of the rows that lead (``<row>_s1``, ``<row>_s2``: n48, n48_spu200,
n48_spu200_site, n48_spu200_anneal, n48_plan, test_world_lookahead_bc, test_world_lookahead_site3_plan_bc and
n48_spu50 so far; n48 also seed 3); the table adds each group's mean over its seeds, with a 95 % CI over the seeds.
"""

from __future__ import annotations

import argparse
import re
from dataclasses import dataclass, replace
from pathlib import Path

from benchmarks.paper import common as C
from maac_sb3.common.evaluation import test_world_kwargs
from maac_sb3.common.seeds import VALIDATION_SEEDS
from maac_sb3.evaluate import evaluate as evaluate_model, parse_env_kwargs

BUDGET = 500_000
GRID_BUDGET = 1_000_000  # 500k is too early to judge a training world
WIDE = 1_500_000  # the grid's checkpoint table goes to here; rows that trained longer go on in a table of their own
ENV = C.LAYOUT_IDS["semi-clustered"]


@dataclass(frozen=True)
class Ablation:
    note: str
    env_kwargs: tuple[str, ...] = ()  # the world's changes on top of the preset's
    params: tuple[str, ...] = ()
    seed: int = 0  # maac_semi's
    budget: int = BUDGET
    grid: bool = False  # a training-world grid run: judged on every 100k checkpoint, selected on validation
    start: str | None = None  # a finished grid row this one goes on from (common.start_from): its first transitions


def ablation(note: str, *env_kwargs: str, **fields) -> Ablation:
    """One of the first ablations: the 256-resource paper run (maac_semi as it trained before the preset moved to
    48 training resources) with one change, so it keeps that run's 256 training resources."""
    return Ablation(note, env_kwargs=("n_resources:256", *env_kwargs), **fields)


def grid(note: str, *env_kwargs: str, params: tuple[str, ...] = ("steps_per_update:200",), seed: int = 0
         ) -> Ablation:
    """A run of the training-world grid: the paper preset in another training world, for GRID_BUDGET transitions."""
    return Ablation(note, env_kwargs=env_kwargs, params=params, seed=seed, budget=GRID_BUDGET, grid=True)


ABLATIONS = {
    "r_dis_per_metre": ablation("distance shaping -0.5 per metre (5x the paper's; this world's default until the "
                                "units fix)", "r_dis:-0.5"),
    "horizon_1000": ablation("1000-step training episodes (the test length) instead of 100", "max_steps:1000"),
    "share_detections": ablation("agents share what they sense (the paper's text; our default is off)",
                                 "share_detections:True"),
    "no_distance_reward": ablation("no distance shaping (r_dis 0)", "r_dis:0.0"),
    "seed_1": ablation("nothing: the paper's run with training seed 1 (how much a seed moves the numbers)", seed=1),
    "buffer_1_5M": ablation("a replay buffer as large as the run (1.5M transitions; the paper's 1M starts "
                            "overwriting at 1M)", params=("buffer_size:1500000",), budget=1_500_000),
    # the training-world grid (train as the paper did): 1M transitions each, tested on the 256-resource world.
    # Centre: 48 resources (the paper code's small semi-clustered world, in our pile split), the paper code's
    # update rate (4 rounds per 200 transitions), 100-step episodes; each other row changes one of the three.
    "n48_spu200": grid("48 training resources and the paper code's update rate (4 rounds per 200 transitions)",
                       "n_resources:48"),
    "n256_spu200": grid("256 training resources (the test world's), 4 rounds per 200 transitions",
                        "n_resources:256"),
    "n24_spu200": grid("24 training resources, 4 rounds per 200 transitions", "n_resources:24"),
    "n96_spu200": grid("96 training resources, 4 rounds per 200 transitions", "n_resources:96"),
    "n48": grid("48 training resources, the reference's update rate (4 rounds per 100 transitions)",
                "n_resources:48", params=()),
    "n96": grid("96 training resources, the reference's update rate (4 rounds per 100 transitions): at the paper "
                "code's rate 96 beat 48 on three seeds; does it beat the preset (n48) at the preset's rate?",
                "n_resources:96", params=()),
    # beyond the paper (issue: learned foragers that search and come back), against the grid's centre
    "n48_spu200_site": grid("the centre plus site memory: each robot observes its last pick-up site and how rich it "
                            "was (world option site_memory; tested with it too)", "n_resources:48",
                            "site_memory:True"),
    "n48_spu200_team": grid("the centre plus the team map: each robot observes the visited fraction of the ground "
                            "around it (world option team_map; tested with it too)", "n_resources:48",
                            "team_map:True"),
    "n48_spu200_mid": grid("the centre plus mid-episode starts: half the training episodes start with up to 75 % of "
                           "the resources taken, the nearest to the nest first, and the robots scattered (world option "
                           "mid_episode_starts; a training-world option, so the test world is the others')",
                           "n_resources:48", "mid_episode_starts:0.5"),
    "n48_spu200_recruit": grid("the centre plus shared recruitment: each robot observes the nearest site that a robot "
                               "reported rich on its way home, and how fresh the report is (world option recruitment; "
                               "tested with it too)", "n_resources:48", "recruitment:True"),
    "n48_spu200_anneal": grid("the centre with its entropy weight annealed: reward_scale from 100 to 1000 over the run "
                              "(alpha 0.01 to 0.001), so the policies it is tested by argmax become near-deterministic "
                              "in training too (MAAC option reward_scale_final)", "n_resources:48",
                              params=("steps_per_update:200", "reward_scale_final:1000")),
    "n48_anneal": grid("48 training resources at the reference's update rate (the grid's lead, n48) with its entropy "
                       "weight annealed: reward_scale from 100 to 1000 over the run (MAAC option reward_scale_final)",
                       "n_resources:48", params=("reward_scale_final:1000",)),
    "n48_site": grid("the grid's lead (n48: 48 resources, 4 rounds per 100 transitions) plus site memory (world "
                     "option site_memory; tested with it too): issue 16's options are judged against the lead",
                     "n_resources:48", "site_memory:True", params=()),
    "n48_mid": grid("the grid's lead (n48) plus mid-episode starts in training (world option mid_episode_starts 0.5: "
                    "half the training episodes start depleted near the nest, the robots scattered)", "n_resources:48",
                    "mid_episode_starts:0.5", params=()),
    "n48_spu50": replace(grid("48 training resources, 8 update rounds per 100 transitions, 500k transitions: the "
                              "same 40,000 rounds (and wall time) as n48's 1M, on half the experience: does "
                              "learning follow rounds?", "n_resources:48", params=("steps_per_update:50",)),
                         budget=500_000),
    # the turn near 1M (the 1M replay buffer starts overwriting there): n48 seed 0 went on to 3.5M as maac_semi
    # with its 1M buffer; this row goes on from the same 1M checkpoint with room for every transition to 1.5M
    "n48_buffer_1_5M": replace(grid("the grid's lead (n48) from its 1M checkpoint on to 1.5M with a 1.5M-transition "
                                    "replay buffer (grown from n48's, nothing overwritten): maac_semi goes on from "
                                    "the same checkpoint with the paper's 1M buffer", "n_resources:48",
                                    params=("buffer_size:1500000",)), budget=1_500_000, start="n48"),
    # beyond the paper (issue 15 item 3): a resource count drawn per training episode, at the lead's update rate
    "n24to256": grid("a resource count drawn per training episode, uniformly from 24 to 256 (world option "
                     "n_resources_min; each episode's layout is the one its count's world has), 4 rounds per 100 "
                     "transitions (n48's rate)", "n_resources:256", "n_resources_min:24", params=()),
    # beyond the paper: a search plan (world option search_plan: each robot observes its next waypoint on a spiral of
    # its own, DDSA's at 0.5 m track spacing), against the lead; a reactive script that follows it collects 159.7 on
    # the test worlds, DDSA 134.5 (benchmarks/paper/search_plan_diagnostic.py)
    "n48_plan": grid("the grid's lead (n48) plus the search plan (world option search_plan: each robot observes the "
                     "offset to its next waypoint on DDSA's interleaved spirals at 0.5 m track spacing; tested with "
                     "it too)", "n_resources:48", "search_plan:True", params=()),
    "n48_plan_reward": grid("n48_plan with a reward for following the plan in training (world option r_plan 0.5: paid "
                            "to a robot per waypoint it reaches while empty; the test world pays none): 100-step "
                            "training episodes show little of the plan, and no other reward points at it",
                            "n_resources:48", "search_plan:True", "r_plan:0.5", params=()),
    "n48_plan_demo": grid("n48_plan started from the reactive forager that follows the plan (MAAC option demonstrator "
                          "'reactive': 200k of its transitions, in 1000-step episodes on 256 resources on training "
                          "seeds, stored and cloned into the actors before the run's own; the first 4000 update "
                          "rounds, 100k transitions, update the critic only)", "n_resources:48", "search_plan:True",
                          params=("demonstrator:'reactive'", "demo_env_kwargs:dict(n_resources=256,max_steps=1000)",
                                  "critic_warmup:4000")),
    "n48_plan_demo_bc": grid("n48_plan_demo with a behaviour-cloning term in every policy update (MAAC option "
                             "demo_bc_weight 1: each actor's cross-entropy to the forager's choices on a batch of the "
                             "demonstrations): without it MAAC's update erased the cloned forager within 150 rounds "
                             "(benchmarks/paper/demo_finetune.py)", "n_resources:48", "search_plan:True",
                             params=("demonstrator:'reactive'", "demo_env_kwargs:dict(n_resources=256,max_steps=1000)",
                                     "critic_warmup:4000", "demo_bc_weight:1.0")),
    "test_world_plan_demo_bc": grid("n48_plan_demo_bc trained in the test world's resource count and episode length "
                                    "(256 resources, 1000-step episodes, training seeds), where its demonstrations "
                                    "ran: in n48's world the update moved the cloned forager towards what pays in "
                                    "100-step episodes on 48 resources (validation 164.9, 160.8, 145.6, 136.1 at "
                                    "100k-400k)", "n_resources:256", "max_steps:1000", "search_plan:True",
                                    params=("demonstrator:'reactive'", "critic_warmup:4000", "demo_bc_weight:1.0")),
    "test_world_lookahead_bc": grid("test_world_plan_demo_bc started from the lookahead forager (demonstrator "
                                    "'lookahead': the reactive forager's goals, each move the one whose next "
                                    "position, from the robot's velocity, lies nearest its goal's zone), which "
                                    "collects more than the axis rule on the validation worlds "
                                    "(benchmarks/paper/demo_worlds.py)", "n_resources:256", "max_steps:1000",
                                    "search_plan:True",
                                    params=("demonstrator:'lookahead'", "critic_warmup:4000", "demo_bc_weight:1.0")),
    "test_world_lookahead_site_bc": grid("test_world_lookahead_bc with site memory that forgets a site found empty "
                                         "(world options site_memory and site_forget_m 0.3): the lookahead forager "
                                         "then goes back to its last rich site, as CPFA's site fidelity does, and "
                                         "the policy observes that site", "n_resources:256", "max_steps:1000",
                                         "search_plan:True", "site_memory:True", "site_forget_m:0.3",
                                         params=("demonstrator:'lookahead'", "critic_warmup:4000",
                                                 "demo_bc_weight:1.0")),
    "test_world_lookahead_site3_bc": grid("test_world_lookahead_site_bc with only rich sites kept (world option "
                                          "site_min_richness 3): the site flag alone then says whether the forager "
                                          "goes back, where the clone of test_world_lookahead_site_bc had to learn "
                                          "a threshold on the site's richness to leave a poor site for the plan",
                                          "n_resources:256", "max_steps:1000", "search_plan:True", "site_memory:True",
                                          "site_forget_m:0.3", "site_min_richness:3",
                                          params=("demonstrator:'lookahead'", "critic_warmup:4000",
                                                  "demo_bc_weight:1.0")),
    "test_world_lookahead_bc03": grid("test_world_lookahead_bc with the cloning term at 0.3 (demo_bc_weight 0.3, not "
                                      "1): at 1 its three seeds hold the lookahead forager's level and no more; a "
                                      "weaker term leaves MAAC's own update room to improve on the forager, or to "
                                      "erase it", "n_resources:256", "max_steps:1000", "search_plan:True",
                                      params=("demonstrator:'lookahead'", "critic_warmup:4000",
                                              "demo_bc_weight:0.3")),
    "test_world_lookahead_site3_plan_bc": grid("test_world_lookahead_site3_bc with the search plan chosen for the "
                                               "site-returning lookahead forager on the validation worlds (world "
                                               "options search_plan_gap_m 2.0, search_plan_hit_m 1.6, "
                                               "search_plan_rotate; benchmarks/paper/forager_bounds.py), where "
                                               "that forager collects more than with the defaults chosen for the "
                                               "axis rule", "n_resources:256", "max_steps:1000", "search_plan:True",
                                               "search_plan_gap_m:2.0", "search_plan_hit_m:1.6",
                                               "search_plan_rotate:True", "site_memory:True",
                                               "site_forget_m:0.3", "site_min_richness:3",
                                               params=("demonstrator:'lookahead'", "critic_warmup:4000",
                                                       "demo_bc_weight:1.0")),
    "n48_plan_site": grid("the search plan and site memory together (world options search_plan and site_memory): "
                          "DDSA's plan and CPFA's site fidelity for the policy to combine, at n48's rate",
                          "n_resources:48", "search_plan:True", "site_memory:True", params=()),
    "n48_len200_spu200": grid("48 training resources, 200-step training episodes (the paper code's 48-resource run), "
                              "4 rounds per 200 transitions", "n_resources:48", "max_steps:200"),
}
# The paper code's rate over twice the grid's budget: n48_spu200's argmax was highest at 1M, its last mark, on all
# three seeds, and the paper code trained for longer than 1M. Trained from 0, not from n48_spu200's 1M: that run's
# folder is gone, so the first 1M is a new run from the same seed (another host's kernels round differently,
# docs/results.md §3) and is read against itself, not against n48_spu200's table row. Its seeds from the loop below.
ABLATIONS["n48_spu200_2M"] = replace(ABLATIONS["n48_spu200"], note=(
    "48 training resources and the paper code's update rate (4 rounds per 200 transitions) for 2M transitions with "
    "the paper's 1M buffer (overwritten from 1M): does the paper code's rate catch up with the reference's given "
    "twice the transitions?"), budget=2_000_000)
# training seeds 1 and 2 of the rows that lead, so a difference counts only beyond the spread between seeds
for _base in ("n48", "n48_spu200", "n48_spu200_site", "n48_spu200_anneal", "n48_plan", "test_world_lookahead_bc",
              "test_world_lookahead_site3_plan_bc", "n48_spu50", "n96_spu200", "n96", "n48_spu200_2M"):
    for _seed in (1, 2):
        ABLATIONS[f"{_base}_s{_seed}"] = replace(ABLATIONS[_base], note=f"{ABLATIONS[_base].note}; training seed "
                                                 f"{_seed}", seed=_seed)


# the buffer test on another seed, and its pair: the same 1M checkpoint on to 1.5M with the paper's 1M buffer (the
# first 1.5M transitions of a paper-preset run), so both sides are measured alike while their folders are on disk.
# On n48's seed 3, not 1 or 2: their folders were lost, and training seed 1 again from scratch did not give the same
# run (validation at 100k 2.4 against the committed 1.6), so a retrain would have mixed two runs under one name.
# Both go on to 1.2M, not 1.5M: 200k of overwriting (seed 0 turned at 1.2M, the 256-resource runs within 250k of
# 1M), what fits one session at the ~195 transitions/s of the 2-core AMD EPYC they ran on; a larger budget here
# resumes them further while their folders are on disk.
SEED3_BUDGET = 1_200_000
ABLATIONS["n48_s3"] = replace(ABLATIONS["n48"], note=f"{ABLATIONS['n48'].note}; training seed 3", seed=3)
ABLATIONS["n48_buffer_1_5M_s3"] = replace(ABLATIONS["n48_buffer_1_5M"], note=(
    "the grid's lead (n48) from its 1M checkpoint on to 1.2M with a 1.5M-transition replay buffer (grown from n48's, "
    "nothing overwritten); training seed 3 (from n48_s3; beside n48_buffer_1M_s3, the same with the paper's 1M "
    "buffer)"), seed=3, budget=SEED3_BUDGET, start="n48_s3")
ABLATIONS["n48_buffer_1M_s3"] = replace(grid(
    "the grid's lead (n48) from its 1M checkpoint on to 1.2M with the paper's 1M buffer, which overwrites from 1M (a "
    "paper-preset run's first 1.2M transitions); training seed 3 (from n48_s3; beside n48_buffer_1_5M_s3)",
    "n_resources:48", params=()), seed=3, budget=SEED3_BUDGET, start="n48_s3")

# What a buffer that is never overwritten buys over a whole paper-scale run (docs/results.md §3: the 1.5M buffer kept
# the 1M level to 1.5M, no further test went past it): the paper preset at its full budget with room for every
# transition (3.5M: about 4.2 GiB), on training seed 7 with the presets' bf16: auto, beside maac_semi_s7, the same seed
# and precision with the paper's 1M buffer. Trained from 0, not from maac_semi_s7's 1M (that checkpoint's buffer is
# gone), so the two differ from the first update on by float round-off (main's bf16 path rounds the bias before its
# add; maac_semi_s7 trained at 79ffb80) as well as by the buffer after 1M: one seed, to explore.
ABLATIONS["n48_buffer_3_5M_s7"] = replace(grid(
    "the paper preset (n48's world and rate) for its full 3.5M transitions with a 3.5M-transition replay buffer that "
    "is never overwritten; training seed 7 (beside maac_semi_s7, the same seed with the paper's 1M buffer)",
    "n_resources:48", params=("buffer_size:3500000",)), seed=7, budget=3_500_000)

# Mid-episode starts against the turn at 1M: n48_mid was still rising at its budget (its best on validation at its last
# mark, 1M) where n48's seed 0 had turned down (70.5 by argmax at 1M against 83.5 at 900k). This row goes on from
# n48_mid's 1M checkpoint to 2M with the paper's 1M buffer, which overwrites from there, as maac_semi went on from
# n48's 1M: does the curriculum carry the policy past the turn? One seed, to explore.
ABLATIONS["n48_mid_2M"] = replace(ABLATIONS["n48_mid"], note=(
    "the grid's lead with mid-episode starts (n48_mid) from its 1M checkpoint on to 2M with the paper's 1M buffer "
    "(overwritten from 1M, as maac_semi from n48's 1M)"), budget=2_000_000, start="n48_mid")

# What turns the preset down once the 1M buffer overwrites (docs/results.md §3): the reward normaliser, whose mean
# moves 2.5x as fast as with a buffer that keeps everything, or the transitions the critic loses. The normaliser's
# side alone: the paper's 1M buffer with reward statistics over every transition ever stored. It goes on from the
# first 1M of training seed 5 (n48_s5), from which maac_semi_s5 goes on too (reproduce.py --start-from
# maac_semi_s5=n48_s5), so its pair is that paper run's own 1.1M and 1.2M and the test costs 200k transitions.
ABLATIONS["n48_s5"] = replace(ABLATIONS["n48"], note=f"{ABLATIONS['n48'].note}; training seed 5 (maac_semi_s5's "
                              "first 1M)", seed=5)
ABLATIONS["n48_stats_all_s5"] = replace(grid(
    "the grid's lead (n48) from its 1M checkpoint on to 1.2M with the paper's 1M buffer, its rewards standardised by "
    "every transition ever stored instead of the stored ones (MAAC's replay_buffer_kwargs reward_stats_over 'all'); "
    "training seed 5 (from n48_s5; beside maac_semi_s5, which goes on from the same checkpoint)", "n_resources:48",
    params=("replay_buffer_kwargs:{'reward_stats_over':'all'}",)), seed=5, budget=SEED3_BUDGET, start="n48_s5")

# bf16 against float32 (docs/maac.md, Speed): the update's forward passes under bfloat16 autocast, which runs a round
# 1.5x faster on a CPU with AVX512_BF16 (and slower on one without). It becomes the default only if learning is
# unchanged on the foraging world: 3 training seeds x 500k transitions each way, on the test worlds. The float32 side
# is the grid's lead (n48: the paper preset) at its 500k checkpoint with the same seeds, so only the bf16 side trains.
BF16_SEEDS = (0, 1, 2)
for _seed in BF16_SEEDS:
    ABLATIONS["n48_bf16" + (f"_s{_seed}" if _seed else "")] = replace(grid(
        "the grid's lead (n48, the paper preset) with the update's forward passes under bfloat16 autocast (MAAC's "
        f"bf16), {BUDGET:,} transitions" + (f"; training seed {_seed}" if _seed else ""), "n_resources:48",
        params=("bf16:True",)), seed=_seed, budget=BUDGET)
PRECISION = {"n48_bf16": "n48"}  # a bf16 row and the float32 row it repeats, at the bf16 row's budget

_ORDER = list(ABLATIONS)
assert all(a.start is None or _ORDER.index(a.start) < _ORDER.index(n) for n, a in ABLATIONS.items()), \
    "a row that goes on from another comes after it (grid_rows takes that row's rows first)"

seed_group = C.seed_group  # the row a seed row repeats: n48_spu200_s2 -> n48_spu200

def ablation_run(name: str) -> C.Run:
    a = ABLATIONS[name]
    return C.Run(name, "maac", ENV, a.note, seed=a.seed, env_kwargs=a.env_kwargs, params=a.params, budget=a.budget,
                 folder=str(C.RUNS_REL / "ablations" / name))


def train_row(name: str, heartbeat=None) -> float | None:
    """Train (or resume) one row with the documented command, first beginning it from its ``start`` row if it goes
    on from one; returns its best validation score (None if it has none: not a MAAC run)."""
    run, start = ablation_run(name), ABLATIONS[name].start
    if start is not None and not C.run_dir(run).exists():
        C.start_from(run, ablation_run(start))
    cmd = C.train_command(run)
    if cmd:
        C.run_training(cmd, heartbeat)
    scores = C.validation_rows(C.run_dir(run))
    return max(r["collected"] for r in scores) if scores else None


def ready(name: str) -> bool:
    """Whether a row can start now: it does not go on from another row, or that row has finished (or it began
    already)."""
    start = ABLATIONS[name].start
    return start is None or C.run_dir(ablation_run(name)).exists() or C.finished(ablation_run(start))


def at_budget(run: C.Run, budget: int) -> Path | None:
    """The run's checkpoint at ``budget`` transitions (to within one vector step), or None before it got there."""
    near = [path for steps, path in C.checkpoints(run) if abs(steps - budget) <= 1000]
    return near[0] if near else None


def test_world(run: C.Run) -> dict:
    """The ablation's world changes that a test episode keeps: what the robots observe (shared detections), not
    the training episodes' length (tests are 1000 steps), their resource count (tests have the paper's 256)
    or the reward (tests count resources)."""
    return test_world_kwargs(parse_env_kwargs(list(run.env_kwargs)))


METRICS = ("at_100", "at_1000", "agent_collisions")
MODES = (("argmax", True), ("sampled", False))
CSV = C.RESULTS / "ablations.csv"


def evaluate(path: Path, deterministic: bool, episodes: int, env_kwargs: dict) -> dict:
    """One checkpoint on the test worlds; sampled actions come from a fixed torch seed, as a snapshot's do
    (common.evaluate_snapshot), so a row measured again gives the same numbers (rows before 2026-12-21 were not)."""
    import torch as th

    th.manual_seed(0)
    res = evaluate_model("maac", str(path), None, ENV, episodes, C.MAX_STEPS, C.SEED, env_kwargs=env_kwargs,
                         deterministic=deterministic, progress=False)
    return {"at_100": res.collected_at[:, 0], "at_1000": res.collected_at[:, -1],
            "agent_collisions": res.agent_collisions}


def measure(name: str, label: str, budget: int, path: Path, world: dict, episodes: int) -> dict:
    """One table row: mean and 95 % CI half-width of every metric, by argmax and by sampling."""
    row = {"name": name, "run": label, "transitions": budget}
    for mode, deterministic in MODES:
        for k, v in evaluate(path, deterministic, episodes, world).items():
            m, h = C.mean_ci(v)
            row[f"{mode}_{k}"], row[f"{mode}_{k}_ci95"] = round(m, 2), round(h, 4)
    return row


def committed_rows() -> dict[tuple[str, int], dict]:
    """The rows of the committed ablations.csv by (name, transitions): what was measured while the checkpoints
    were on disk."""
    import csv

    if not CSV.exists():
        return {}
    with open(CSV, newline="") as f:
        return {(r["name"], int(r["transitions"])): r for r in csv.DictReader(f)}


def cell(row: dict, key: str) -> str:
    return C.pm_ci(row[key], row[f"{key}_ci95"])


GRID_STEP = C.CHECKPOINT_STEP


def grid_csv() -> Path:
    return C.RESULTS / "ablation_grid.csv"


def best_marks() -> dict[str, int]:
    """Each grid run's best checkpoint on validation (transitions), from the committed ablation_grid.csv."""
    import csv

    best: dict[str, tuple[float, int]] = {}
    path = grid_csv()
    if not path.exists():
        return {}
    with open(path, newline="") as f:
        for r in csv.DictReader(f):
            v, mark = float(r["validation"]), int(r["transitions"])
            if r["name"] not in best or v > best[r["name"]][0]:
                best[r["name"]] = (v, mark)
    return {name: mark for name, (_, mark) in best.items()}


def grid_checkpoints(run: C.Run) -> dict[int, Path]:
    """The run's checkpoints at every 100k transitions, by their 100k mark."""
    return C.checkpoint_marks(run)


def grid_measure(name: str, mark: int, path: Path, world: dict, episodes: int) -> dict:
    """One checkpoint of a grid run: collected by step 1000 on the validation worlds (argmax; what selects) and on
    the test worlds (argmax and sampled; what is reported), and the agent collisions on the test worlds."""
    row = {"name": name, "transitions": mark}
    val = evaluate_model("maac", str(path), None, ENV, len(VALIDATION_SEEDS), C.MAX_STEPS, int(VALIDATION_SEEDS[0]),
                         env_kwargs=world, deterministic=True, progress=False)
    row["validation"], row["validation_ci95"] = (round(v, 4) for v in C.mean_ci(val.collected_at[:, -1]))
    for mode, deterministic in MODES:
        res = evaluate(path, deterministic, episodes, world)
        for k in ("at_1000", "agent_collisions"):
            m, h = C.mean_ci(res[k])
            row[f"{mode}_{k}"], row[f"{mode}_{k}_ci95"] = round(m, 2), round(h, 4)
    return row


def grid_rows(episodes: int, remeasure: bool = False) -> list[dict]:
    """Every grid run's checkpoints: as the committed ablation_grid.csv has them, and measured now where a
    checkpoint on disk has no row yet (or every checkpoint on disk, with ``remeasure``)."""
    import csv

    earlier = {}
    if grid_csv().exists():
        with open(grid_csv(), newline="") as f:
            earlier = {(r["name"], int(r["transitions"])): r for r in csv.DictReader(f)}
    rows = []
    for name, a in ABLATIONS.items():
        if not a.grid:
            continue
        run = ablation_run(name)
        found = grid_checkpoints(run)
        # a row that went on from another (a.start) has that row's checkpoints up to its budget: their rows, not
        # measured again (once it has begun: a row not yet started shows nothing)
        begun = C.run_dir(run).exists() or any(n == name for (n, _) in earlier)
        inherited = {int(r["transitions"]): r for r in rows if a.start is not None and begun and r["name"] == a.start
                     and int(r["transitions"]) <= ABLATIONS[a.start].budget}
        marks = sorted(set(found) | set(inherited) | {m for (n, m) in earlier if n == name})
        for mark in marks:
            if mark in inherited:
                rows.append({**inherited[mark], "name": name})
            elif mark in found and (remeasure or (name, mark) not in earlier):
                rows.append(grid_measure(name, mark, found[mark], test_world(run), episodes))
            else:
                rows.append({**earlier[(name, mark)], **({} if mark in found else {"kept": "1"})})
    return rows


def snapshots_dir() -> Path:
    return C.MODELS / "grid"


def snapshot(name: str, marks: set[int]) -> None:
    """Commit-sized policy snapshots of a grid run's best-on-validation and last checkpoints (the run folders are
    git-ignored and do not always survive): benchmarks/paper/models/grid/<name>_<transitions>.pt."""
    run = ablation_run(name)
    found = grid_checkpoints(run)
    folder = snapshots_dir()
    folder.mkdir(parents=True, exist_ok=True)
    for old in folder.glob("*.pt"):  # only the current best and last are kept (while the checkpoint is on disk)
        m = re.fullmatch(rf"{re.escape(name)}_(\d+)", old.stem)
        if m and int(m.group(1)) not in marks and int(m.group(1)) in found:
            old.unlink()
    for mark in marks:
        path = folder / f"{name}_{mark}.pt"
        if mark in found:
            C.snapshot_checkpoint(run, mark, found[mark], path, test_world(run))


SIGNALS = ("foraging/collected", "foraging/agent_collisions", "train/critic_loss", "train/q_mean", "train/policy_loss",
           "train/entropy", "train/attention_entropy", "train/critic_grad_norm", "train/policy_grad_norm",
           "train/reward_norm_mean", "train/reward_norm_std")
SIGNAL_BIN = 10_000  # transitions per row of a run's exported training signals


def signals_csv(name: str) -> Path:
    return C.RESULTS / "grid_signals" / f"{name}.csv"


def export_signals(name: str) -> None:
    """A grid run's training signals from its TensorBoard log (the critic's loss and Q, the policies' loss and
    entropy, the attention's entropy, gradient norms, the training episodes' collections), averaged over bins of
    SIGNAL_BIN transitions into benchmarks/results/paper/grid_signals/<name>.csv: a small committed trace that
    outlives the run folder, for reading a run's turns after it is gone. Kept as committed when the log is gone."""
    curve = C.learning_curve(ablation_run(name), SIGNALS)
    if not curve:
        return
    bins: dict[int, dict[str, list[float]]] = {}
    for row in curve:
        b = bins.setdefault((row["step"] // SIGNAL_BIN + 1) * SIGNAL_BIN, {})
        for tag, value in row.items():
            if tag != "step":
                b.setdefault(tag, []).append(value)
    C.write_csv(signals_csv(name), [{"transitions": k, **{tag: round(sum(v) / len(v), 5) for tag, v in bins[k].items()}}
                                    for k in sorted(bins)])


def seeds_table(by_run: dict[str, list[dict]]) -> list[str]:
    """Rows trained with more than one seed: each seed's best-on-validation checkpoint on the test worlds, and their
    mean with a 95 % CI over training seeds (Student t over the seeds' means, so it holds the spread between seeds
    and, through each mean, the test episodes')."""
    groups: dict[str, list[tuple[int, dict]]] = {}
    for name, rs in by_run.items():
        best = max(rs, key=lambda r: float(r["validation"]))
        groups.setdefault(seed_group(name), []).append((ABLATIONS[name].seed, best))
    groups = {g: sorted(v, key=lambda x: x[0]) for g, v in groups.items() if len(v) > 1}
    if not groups:
        return []
    lines = ["", "Over training seeds (each seed's best on validation, test worlds; mean ± 95 % CI over the seeds):",
             "", "| run | seeds | argmax by 1000, per seed | argmax by 1000 | sampled by 1000, per seed | "
             "sampled by 1000 |", "|---|---:|---|---:|---|---:|"]
    for group, seeded in groups.items():
        cells = []
        for key in ("argmax_at_1000", "sampled_at_1000"):
            values = [float(best[key]) for _, best in seeded]
            cells += [", ".join(f"{v:.1f}" for v in values), C.pm(values)]
        lines.append(f"| {group} | {', '.join(str(seed) for seed, _ in seeded)} | " + " | ".join(cells) + " |")
    return lines


# a row that goes on from another's checkpoint, beside the paper run that goes on from the same one (start_from)
# (a paper run, from its committed validation scores and policy snapshots, or another grid row)
# or a row trained from 0 beside a paper run of the same training seed (compared from the first checkpoint on)
PAIRED = {"n48_buffer_1_5M": "maac_semi", "n48_buffer_1_5M_s3": "n48_buffer_1M_s3", "n48_stats_all_s5": "maac_semi_s5",
          "n48_buffer_3_5M_s7": "maac_semi_s7"}


def partner_cells(partner: str, marks: list[int], by_run: dict[str, list[dict]], episodes: int
                  ) -> dict[int, tuple[str, str, str]]:
    """A PAIRED row's partner at ``marks``: (validation, argmax, sampled) cells. A grid row's come from its table
    rows; a paper run's from its committed validation scores and policy snapshots: its record once published, its
    trace while it trains (models/<run>/progress.json, ``reproduce.py --progress``); none without either."""
    if partner in ABLATIONS:
        return {int(r["transitions"]): (cell(r, "validation"), cell(r, "argmax_at_1000"), cell(r, "sampled_at_1000"))
                for r in by_run.get(partner, [])}
    if not C.run_record(partner):
        return {}
    val = {int(r["transitions"]): r for r in C.validation_of(partner)}
    cells = {}
    for mark in marks:
        theirs = {}
        snap = C.snapshot_path(partner, mark)
        if snap.exists():
            for mode, deterministic in MODES:
                theirs[mode] = C.pm(C.evaluate_snapshot(snap, ENV, episodes, deterministic).collected_at[:, -1])
        v = val.get(mark)
        cells[mark] = (C.pm_ci(v["collected"], v["collected_ci95"]) if v else "–", theirs.get("argmax", "–"),
                       theirs.get("sampled", "–"))
    return cells


def paired_table(by_run: dict[str, list[dict]], episodes: int) -> list[str]:
    """Each PAIRED row beside its partner, checkpoint by checkpoint after their shared start: the same state at
    the start row's budget, one change after it (for n48_buffer_1_5M a replay buffer that is not overwritten)."""
    lines = []
    for name, partner in PAIRED.items():
        if name not in by_run:
            continue
        origin = ABLATIONS[name].start
        start = ABLATIONS[origin].budget if origin else 0
        ours = {int(r["transitions"]): r for r in by_run[name] if int(r["transitions"]) >= start}
        theirs = partner_cells(partner, sorted(ours), by_run, episodes)
        if not theirs:
            continue
        shared = (f"from the same {start:,}-transition checkpoint of `{origin}`" if origin else
                  f"each trained from 0 on training seed {ABLATIONS[name].seed}")
        lines += ["", f"`{name}` beside `{partner}`, {shared} (validation, and test worlds by step 1000):", "",
                  f"| transitions | {name}: validation | {partner}: validation | {name}: argmax | {partner}: argmax | "
                  f"{name}: sampled | {partner}: sampled |", "|---:|---:|---:|---:|---:|---:|---:|"]
        for mark in sorted(ours):
            v, a, s = theirs.get(mark, ("–", "–", "–"))
            lines.append(f"| {mark:,} | {cell(ours[mark], 'validation')} | {v} | {cell(ours[mark], 'argmax_at_1000')} "
                         f"| {a} | {cell(ours[mark], 'sampled_at_1000')} | {s} |")
    return lines


def precision_table(by_run: dict[str, list[dict]]) -> list[str]:
    """Each PRECISION pair over the training seeds both have reached the bf16 row's budget with: per seed the test
    score of the checkpoint at that budget and of the best on validation up to it, and their mean with a 95 % CI
    over the seeds (as seeds_table)."""
    lines = []
    for ours, theirs in PRECISION.items():
        budget = ABLATIONS[ours].budget
        reached: dict[str, dict[int, list[dict]]] = {}
        for name, rs in by_run.items():
            upto = [r for r in rs if int(r["transitions"]) <= budget]
            if seed_group(name) in (ours, theirs) and any(int(r["transitions"]) == budget for r in upto):
                reached.setdefault(seed_group(name), {})[ABLATIONS[name].seed] = upto
        seeds = sorted(set(reached.get(ours, {})) & set(reached.get(theirs, {})))
        if not seeds:
            continue
        lines += ["", f"`{ours}` beside `{theirs}` (its float32 twin) at {budget:,} transitions, training seeds "
                  f"{', '.join(map(str, seeds))} (test worlds by step 1000; mean ± 95 % CI over the seeds):", "",
                  "| run | checkpoint | argmax, per seed | argmax | sampled, per seed | sampled |",
                  "|---|---|---|---:|---|---:|"]
        for label, pick in ((f"{budget // 1000}k", lambda rs: next(r for r in rs if int(r["transitions"]) == budget)),
                            (f"best on validation up to {budget // 1000}k",
                             lambda rs: max(rs, key=lambda r: float(r["validation"])))):
            for group in (theirs, ours):
                chosen = [pick(reached[group][seed]) for seed in seeds]
                cells = []
                for key in ("argmax_at_1000", "sampled_at_1000"):
                    values = [float(r[key]) for r in chosen]
                    cells += [", ".join(f"{v:.1f}" for v in values), C.pm(values)]
                marks = ", ".join(f"{int(r['transitions']) // 1000}k" for r in chosen)
                where = f"{label} ({marks})" if label.startswith("best") else label
                lines.append(f"| {group} | {where} | " + " | ".join(cells) + " |")
    return lines


def checkpoint_tables(by_run: dict[str, list[dict]]) -> list[str]:
    """Every row's test score (argmax by step 1000) at each checkpoint up to WIDE, and past it a second table for the
    rows that trained longer (one table as wide as a 3.5M row would be unreadable)."""
    scores = {name: {int(r["transitions"]): f"{float(r['argmax_at_1000']):.1f}" for r in rs}
              for name, rs in by_run.items()}
    every = sorted({m for cells in scores.values() for m in cells})
    early, later = [m for m in every if m <= WIDE], [m for m in every if m > WIDE]

    def table(marks: list[int], label) -> list[str]:  # the rows with a checkpoint among marks (all, for the first)
        return ["| run | " + " | ".join(label(m) for m in marks) + " |", "|---|" + "---:|" * len(marks),
                *(f"| {name} | " + " | ".join(cells.get(m, "") for m in marks) + " |" for name, cells in scores.items()
                  if marks is early or any(m in cells for m in marks))]

    lines = table(early, lambda m: f"{m // 1000}k")
    if later:
        lines += ["", f"The same past {WIDE // 1000}k, for the rows that trained longer:", "",
                  *table(later, lambda m: f"{m / 1e6:g}M")]
    return lines


def grid_report(episodes: int, remeasure: bool = False) -> str:
    """The training-world grid: each run's test score at every 100k checkpoint, and its best-on-validation and last
    checkpoints side by side. Writes ablation_grid.{md,csv}."""
    rows = grid_rows(episodes, remeasure)
    by_run: dict[str, list[dict]] = {}
    for r in rows:
        by_run.setdefault(r["name"], []).append(r)
    lines = [f"MAAC on {ENV}, trained in the world each row names for {GRID_BUDGET:,} transitions unless it says "
             "otherwise (training seed "
             "0 unless named), and tested in the paper's world (256 resources, 1000-step episodes). "
             f"Selection uses the {len(VALIDATION_SEEDS)} validation worlds (seeds {VALIDATION_SEEDS[0]}.."
             f"{VALIDATION_SEEDS[-1]}); the reported numbers are on the test worlds: " + C.seeds_line(episodes), "",
             "Collected by step 1000, argmax, at every checkpoint (test worlds):", "", *checkpoint_tables(by_run)]
    lines += ["", "Best on validation against last (test worlds; 95 % CI over test episodes of one training seed):",
              "", "| run | what it changes | best on validation at | validation | argmax by 1000 | sampled by 1000 | "
              "last: argmax by 1000 | last: sampled by 1000 | sampled agent collisions (best) |",
              "|---|---|---:|---:|---:|---:|---:|---:|---:|"]
    for name, rs in by_run.items():
        best = max(rs, key=lambda r: float(r["validation"]))
        last = max(rs, key=lambda r: int(r["transitions"]))
        snapshot(name, {int(best["transitions"]), int(last["transitions"])})
        export_signals(name)
        lines.append(f"| {name} | {ABLATIONS[name].note} | {int(best['transitions']):,} | "
                     f"{cell(best, 'validation')} | {cell(best, 'argmax_at_1000')} | {cell(best, 'sampled_at_1000')} | "
                     f"{cell(last, 'argmax_at_1000')} ({int(last['transitions']) // 1000}k) | "
                     f"{cell(last, 'sampled_at_1000')} | {cell(best, 'sampled_agent_collisions')} |")
    lines += seeds_table(by_run) + paired_table(by_run, episodes) + precision_table(by_run)
    if any(r.get("kept") for r in rows):
        lines += ["", "Rows whose checkpoints are no longer on disk are kept from the committed ablation_grid.csv."]
    lines += ["", "Train a row: `python benchmarks/paper/ablations.py --train NAME` (the command it runs is printed)."]
    C.write_csv(grid_csv(), [{k: v for k, v in r.items() if k != "kept"} for r in rows])
    return C.write_md(C.RESULTS / "ablation_grid.md", "MAAC training-world grid", lines)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--train", nargs="*", default=[], metavar="NAME", help=f"train these first: {', '.join(ABLATIONS)}")
    p.add_argument("--episodes", type=int, default=C.EPISODES)
    p.add_argument("--skip-evaluation", action="store_true", help="train only (a queue of runs evaluates once, after)")
    p.add_argument("--grid-only", action="store_true", help="only the training-world grid's table")
    p.add_argument("--remeasure", action="store_true", help="measure again the grid checkpoints that have rows")
    p.add_argument("--study", metavar="STORAGE", help="train the --train rows (default: every grid row) as trials of "
                   "an optuna study in STORAGE (a journal file or an RDB URL): every worker given the same storage "
                   "takes the next row no other holds (benchmarks/paper/grid_study.py)")
    p.add_argument("--study-name", default="maac_grid", help="the study's name in STORAGE (default: maac_grid)")
    args = p.parse_args()
    for name in args.train:
        if name not in ABLATIONS:
            raise SystemExit(f"ablations.py: error: unknown ablation {name!r}; valid: {', '.join(ABLATIONS)}")
    if args.study is not None:
        from benchmarks.paper import grid_study

        rows = args.train or [n for n, a in ABLATIONS.items() if a.grid]
        grid_study.work(args.study, rows, train_row, study_name=args.study_name, ready=ready)
    else:
        for name in args.train:
            train_row(name)
    if args.skip_evaluation:
        return
    print(grid_report(args.episodes, args.remeasure))
    if args.grid_only:
        return
    models = []  # (name, label, budget, checkpoint, test world): the paper run at every budget an ablation uses, first
    for budget in sorted({a.budget for a in ABLATIONS.values() if not a.grid}):
        # the first ablations' reference: maac_semi as it trained on 256 resources, measured while its checkpoints
        # were on disk (the paper run of that name now trains on 48, so its checkpoints are not this reference)
        models.append(("maac_semi", "maac_semi on 256 training resources (the paper's run before the preset moved "
                       "to 48; its checkpoint)", budget, None, {}))
        models += [(name, f"{name}: {a.note}", budget, at_budget(ablation_run(name), budget),
                    test_world(ablation_run(name))) for name, a in ABLATIONS.items()
                   if a.budget == budget and not a.grid]
    ddsa = C.evaluate("ddsa", ENV, args.episodes)
    lines = [f"MAAC on {ENV}: the paper's hyperparameters plus one change, each against the paper's run at the same "
             "budget. " + C.seeds_line(args.episodes), "",
             f"DDSA on the same seeds: {C.pm(ddsa.collected_at[:, 0])} by step 100, {C.pm(ddsa.collected_at[:, -1])} "
             "by step 1000.", "",
             "| run | transitions | argmax by 100 | argmax by 1000 | sampled by 100 | sampled by 1000 | sampled agent "
             "collisions |", "|---|---:|---:|---:|---:|---:|---:|"]
    earlier, rows, kept = committed_rows(), [], False
    for name, label, budget, path, world in models:
        if path is not None:
            row, mark = measure(name, label, budget, path, world, args.episodes), ""
        elif (name, budget) in earlier:
            row, mark, kept = {**earlier[(name, budget)], "run": label}, " *", True
        else:
            lines.append(f"| {label} | {budget:,} | not trained | | | | |")
            continue
        lines.append(f"| {label} | {budget:,}{mark} | " + " | ".join(
            cell(row, k) for k in ("argmax_at_100", "argmax_at_1000", "sampled_at_100", "sampled_at_1000",
                                   "sampled_agent_collisions")) + " |")
        rows.append(row)
    if kept:
        lines += ["", "\\* Kept from the committed ablations.csv: its checkpoint is no longer on disk (run folders "
                  "are git-ignored), so it was not evaluated again; the row is what this script measured when it was."]
    C.write_csv(CSV, rows)
    print(C.write_md(C.RESULTS / "ablations.md", "MAAC ablations on semi-clustered", lines))


if __name__ == "__main__":
    main()
