"""benchmarks/paper/common.py: a paper run starts fresh, resumes a killed or stopped run from its checkpoint, or is
done."""

import json
import sys
from pathlib import Path

import pytest

from benchmarks.paper import common as C


@pytest.fixture
def run(tmp_path):
    return C.Run("ablation", "maac", "ForagingSemiClustered-v0", "test", env_kwargs=("max_steps:1000",),
                 params=("buffer_size:20000",), budget=500_000, folder=str(tmp_path / "runs"))


def flag(cmd, name):
    return cmd[cmd.index(name) + 1] if name in cmd else None


def test_fresh_run_names_its_budget_and_world(run):
    cmd = C.train_command(run)
    assert cmd[1:3] == ["-m", "maac_sb3.train"]
    assert flag(cmd, "-n") == "500000" and flag(cmd, "--env-kwargs") == "max_steps:1000"
    assert flag(cmd, "-params") == "buffer_size:20000"
    assert flag(cmd, "--save-freq") == "100000" and "--resume" not in cmd


def test_killed_run_resumes_from_its_folder_with_its_own_world(run):
    folder = C.run_dir(run)
    folder.mkdir(parents=True)
    (folder / "rl_model_100000_steps.zip").write_bytes(b"")
    cmd = C.train_command(run)
    assert Path(flag(cmd, "--resume")) == folder
    assert "--env-kwargs" not in cmd and "-params" not in cmd  # a resumed run keeps its world and hyperparameters


def test_run_killed_before_its_first_checkpoint_starts_over(run):
    folder = C.run_dir(run)
    folder.mkdir(parents=True)
    (folder / "config.yml").write_text("")
    cmd = C.train_command(run)
    assert "--resume" not in cmd and not folder.exists()


def test_finished_run_is_not_retrained(run):
    folder = C.run_dir(run)
    folder.mkdir(parents=True)
    (folder / f"{run.env}.zip").write_bytes(b"")
    assert C.train_command(run) == []
    (folder / "manifest.json").write_text(json.dumps({"timesteps": 500_004, "budget_timesteps": 500_000}))
    assert C.train_command(run) == []


def test_run_stopped_before_its_budget_resumes(run):
    """Ctrl-C saves the final model (the zoo's way); the manifest says how far it got, and --retrain goes on."""
    folder = C.run_dir(run)
    folder.mkdir(parents=True)
    (folder / f"{run.env}.zip").write_bytes(b"")
    (folder / "rl_model_300000_steps.zip").write_bytes(b"")
    (folder / "manifest.json").write_text(json.dumps({"timesteps": 300_012, "budget_timesteps": 500_000}))
    assert Path(flag(C.train_command(run), "--resume")) == folder


def test_sampled_entries_name_the_same_model():
    assert C.model_path("maac_semi" + C.SAMPLED) == C.model_path("maac_semi")
    assert C.base_name("maac_semi" + C.SAMPLED) == "maac_semi"


def test_ablations_keep_the_rows_whose_checkpoints_are_gone(tmp_path, monkeypatch):
    """Run folders are git-ignored: an ablation measured earlier keeps its committed row, marked, instead of
    turning into "not trained" when its checkpoint is not on this disk."""
    from benchmarks.paper import ablations as A

    monkeypatch.setattr(C, "RESULTS", tmp_path)
    monkeypatch.setattr(A, "snapshots_dir", lambda: tmp_path / "models")
    monkeypatch.setattr(A, "CSV", tmp_path / "ablations.csv")
    monkeypatch.setattr(A, "at_budget", lambda run, budget: None)  # no checkpoint on disk
    monkeypatch.setattr(A, "grid_checkpoints", lambda run: {})  # nor any of the grid's
    row = {"name": "horizon_1000", "run": "old label", "transitions": "500000"}
    for mode in ("argmax", "sampled"):
        for k in A.METRICS:
            row[f"{mode}_{k}"], row[f"{mode}_{k}_ci95"] = "53.05", "9.4"
    C.write_csv(A.CSV, [row])
    monkeypatch.setattr(sys, "argv", ["ablations.py", "--episodes", "2"])
    A.main()
    md = (tmp_path / "ablations.md").read_text()
    line = next(x for x in md.splitlines() if x.startswith("| horizon_1000:"))
    assert "| 500,000 * | 53.0 ± 9.4 | 53.0 ± 9.4 |" in line  # the new label, the kept numbers, marked
    assert "| seed_1: " in md and "not trained" in md and "Kept from the committed ablations.csv" in md
    kept = A.committed_rows()[("horizon_1000", 500_000)]
    assert kept["sampled_at_1000"] == "53.05" and kept["run"].startswith("horizon_1000: ")
    assert not (tmp_path / "models").exists() or not any((tmp_path / "models").rglob("*.pt"))


def test_ablation_grid_keeps_measured_rows_and_reports_best_on_validation(tmp_path, monkeypatch):
    from benchmarks.paper import ablations as A

    monkeypatch.setattr(C, "RESULTS", tmp_path)
    monkeypatch.setattr(A, "snapshots_dir", lambda: tmp_path / "models")
    monkeypatch.setattr(A, "grid_checkpoints", lambda run: {})
    rows = []
    for mark, val, test in ((100_000, "5.0", "4.0"), (200_000, "30.0", "28.0"), (300_000, "20.0", "35.0")):
        row = {"name": "n48_spu200", "transitions": str(mark), "validation": val, "validation_ci95": "1.0"}
        for mode in ("argmax", "sampled"):
            for k in ("at_1000", "agent_collisions"):
                row[f"{mode}_{k}"], row[f"{mode}_{k}_ci95"] = test, "2.0"
        rows.append(row)
    C.write_csv(A.grid_csv(), rows)
    md = A.grid_report(20)
    assert "| n48_spu200 | 4.0 | 28.0 | 35.0 |" in md  # every checkpoint, on the test worlds
    best = next(x for x in md.splitlines() if x.startswith("| n48_spu200 | 48 training"))
    # selected on validation (200k), not on the test worlds (300k would win there); the last beside it
    assert "| 200,000 | 30.0 ± 1.0 | 28.0 ± 2.0 |" in best and "35.0 ± 2.0 (300k)" in best
    assert "kept from the committed ablation_grid.csv" in md


def test_beyond_selects_each_seed_on_validation_and_gives_the_ci_over_seeds(tmp_path, monkeypatch):
    import numpy as np

    from benchmarks.paper import ablations as A

    monkeypatch.setattr(C, "RESULTS", tmp_path)
    rows = [{"name": n, "transitions": str(m), "validation": v} for n, m, v in
            (("n48_spu200_site", 800_000, "40"), ("n48_spu200_site", 900_000, "60"), ("n48_spu200_site", 1_000_000,
             "50"), ("n48_spu200_site_s1", 900_000, "30"), ("n48_spu200_site_s1", 1_000_000, "31"))]
    C.write_csv(A.grid_csv(), rows)
    assert A.best_marks() == {"n48_spu200_site": 900_000, "n48_spu200_site_s1": 1_000_000}
    m, h, over = C.over_seeds([np.array([10.0, 20.0]), np.array([30.0, 50.0])])  # seed means 15 and 40
    assert (m, over) == (27.5, "seeds") and h == pytest.approx(C.mean_ci([15.0, 40.0])[1])
    assert C.over_seeds([np.array([1.0, 3.0])])[2] == "episodes"


def test_trap_metrics_and_the_reactive_reference():
    import numpy as np

    from benchmarks.paper import maac_traps as T
    from maac_sb3.scripted import Reactive
    from mpe_foraging import ForagingConfig, ObservationLayout

    class Still:  # always no-op: trapped and at rest the whole episode
        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            return np.zeros(obs.shape[:2], int), state

    r = T.measure(Still(), 2, True)
    assert r["collected"] == 0 and r["trapped_pct"] == 100 and r["at_rest_pct"] > 99
    assert r["noop_at_rest_pct"] == 100 and r["longest_rest"] >= 999
    L = ObservationLayout.from_config(ForagingConfig())
    obs = np.zeros((1, 3, L.dim), np.float32)
    obs[0, 0, :2] = [2.0, 0.5]  # holding, east of the nest: heads west (-x)
    obs[0, 0, L.own_holding] = 1
    obs[0, 1, L.resources][:3] = [0.1, -0.3, 1.0]  # a sensed resource south: heads south (-y)
    obs[0, 2, L.resources][:3] = [0.4, 0.2, 1.0]  # one east: +x
    actions, _ = Reactive().predict(obs)
    assert actions.tolist() == [[2, 4, 1]]
    # with the search plan, a robot that neither holds nor senses heads for its waypoint (here 2 m south)
    cfg = ForagingConfig(search_plan=True)
    L = ObservationLayout.from_config(cfg)
    obs = np.zeros((1, 2, L.dim), np.float32)
    obs[0, :, L.plan] = [[0.5, -2.0], [-1.0, 0.2]]
    actions, _ = Reactive(config=cfg).predict(obs)
    assert actions.tolist() == [[4, 2]]


def test_paper_runs_have_seed_runs_in_their_own_folders():
    seeds = [r for r in C.RUN_LIST if C.seed_group(r.name) == "maac_semi"]
    assert [(r.name, r.seed) for r in seeds] == [("maac_semi", 0), ("maac_semi_s3", 3), ("maac_semi_s4", 4),
                                                  ("maac_semi_s5", 5), ("maac_semi_s6", 6), ("maac_semi_s7", 7)]
    assert len({C.run_dir(r) for r in seeds}) == 6  # the zoo numbers runs per env: each seed needs its own -f
    assert all(r.env == "ForagingSemiClustered-v0" and r.budget is None for r in seeds)  # the preset's budget


def test_publish_snapshots_every_checkpoint_and_keeps_the_validation_scores(tmp_path, monkeypatch):
    from tests.maac.helpers import small_model

    monkeypatch.setattr(C, "MODELS", tmp_path / "models")
    run = C.Run("maac_semi_s1", "maac", "ForagingSemiClustered-v0", "test", seed=1, folder=str(tmp_path / "runs"))
    folder = C.run_dir(run)
    folder.mkdir(parents=True)
    model = small_model()
    model.save(folder / "rl_model_99996_steps.zip")
    # a newer score than the checkpoints listed (the run trains on while its snapshots are written) stays out of
    # the trace: a trace's scores are those of the marks it holds
    (folder / "validation.csv").write_text("timesteps,collected,collected_ci95,best,seconds\n99996,12.0,1.0,12.0,1\n"
                                           "199992,19.5,1.2,19.5,1\n")
    # still training: its trace so far (reproduce.py --progress) is committed, but it is not a published run
    progress = json.loads(C.write_progress(run).read_text())
    assert progress["in_progress"] and [v["collected"] for v in progress["validation"]] == [12.0]
    assert (tmp_path / "models" / "maac_semi_s1" / "100000.pt").exists() and not C.available(run.name)
    committed = (tmp_path / "models" / "maac_semi_s1" / "100000.pt").read_bytes()
    # the folder lost and the seed trained again elsewhere: another run, which must not extend the committed trace
    small_model(seed=2).save(folder / "rl_model_99996_steps.zip")
    with pytest.raises(SystemExit, match="another run than the committed snapshot"):
        C.write_progress(run)
    assert (tmp_path / "models" / "maac_semi_s1" / "100000.pt").read_bytes() == committed
    model.save(folder / "rl_model_99996_steps.zip")  # the same run again: it goes on
    model.save(folder / "rl_model_199992_steps.zip")
    model.save(folder / f"{run.env}.zip")
    (folder / "validation.csv").write_text("timesteps,collected,collected_ci95,best,seconds\n"
                                           "99996,12.0,1.0,12.0,1\n199992,9.5,1.2,12.0,1\n")
    C.publish(run)  # keeps the snapshot written while training, adds the rest; its record replaces progress.json
    assert sorted(p.name for p in (tmp_path / "models" / "maac_semi_s1").iterdir()) == ["100000.pt", "200000.pt"]
    assert C.record("maac_semi_s1")["validation"][0] == {"transitions": 100_000, "collected": 12.0,
                                                         "collected_ci95": 1.0}
    assert C.selected_mark("maac_semi_s1", "best") == 100_000  # selected on validation, not the last
    assert C.selected_mark("maac_semi_s1", "last") == 200_000
    from maac_sb3.maac.snapshot import load_policy_snapshot

    meta = load_policy_snapshot(str(C.snapshot_path("maac_semi_s1", 100_000))).meta
    assert meta["run"] == "maac_semi_s1" and meta["seed"] == 1 and meta["transitions"] == 100_000


def test_a_run_without_validation_has_no_best_and_its_zip_is_its_last(tmp_path, monkeypatch):
    monkeypatch.setattr(C, "MODELS", tmp_path)
    (tmp_path / "maac_semi.json").write_text("{}")
    assert C.selected_mark("maac_semi", "best") is None and C.selected_mark("maac_semi", "last") is None
    assert C.evaluate_selected("maac_semi", "best", "ForagingSemiClustered-v0", 1) is None
    assert C.seed_runs("maac_semi") == []  # no model committed


def test_a_run_trained_again_over_its_published_record_keeps_that_record_until_it_is_published(tmp_path, monkeypatch):
    """maac_clustered trained again under a new preset: its published zip (no snapshots) stays its last model while the
    new run's snapshots and progress.json accumulate beside it; the experiments never mix the two runs."""
    monkeypatch.setattr(C, "MODELS", tmp_path)
    (tmp_path / "maac_clustered.zip").write_bytes(b"")
    (tmp_path / "maac_clustered.json").write_text("{}")
    (tmp_path / "maac_clustered").mkdir()
    (tmp_path / "maac_clustered" / "100000.pt").write_bytes(b"")
    (tmp_path / "maac_clustered" / "progress.json").write_text(json.dumps({"in_progress": True, "validation": [
        {"transitions": 100_000, "collected": 5.0, "collected_ci95": 1.0}]}))
    assert C.selected_mark("maac_clustered", "last") is None and C.selected_mark("maac_clustered", "best") is None
    assert C.selected_model("maac_clustered", "last") == tmp_path / "maac_clustered.zip"
    assert C.selected_model("maac_clustered:sampled", "best") is None
    (tmp_path / "maac_clustered" / "progress.json").unlink()  # published: its record replaces the trace
    assert C.selected_mark("maac_clustered", "last") == 100_000


def test_best_on_validation_is_evaluated_from_its_committed_snapshot(tmp_path, monkeypatch):
    import shutil

    monkeypatch.setattr(C, "MODELS", tmp_path)
    (tmp_path / "maac_semi").mkdir()
    shutil.copyfile(C.ROOT / "benchmarks" / "paper" / "models" / "grid" / "n48_900000.pt",
                    tmp_path / "maac_semi" / "900000.pt")
    (tmp_path / "maac_semi.json").write_text(json.dumps({"validation": [
        {"transitions": 900_000, "collected": 100.8, "collected_ci95": 12.8}]}))
    res = C.evaluate_selected("maac_semi", "best", "ForagingSemiClustered-v0", 1)
    again = C.evaluate_snapshot(tmp_path / "maac_semi" / "900000.pt", "ForagingSemiClustered-v0", 1)
    assert res.collected_at.shape[0] == 1 and res.collected_at[0, -1] == again.collected_at[0, -1]


def test_a_seed_without_its_selected_snapshot_is_left_out_of_the_rows_and_their_note(tmp_path, monkeypatch):
    """A lost seed whose best mark has no committed snapshot gives no cell, so the note does not name it either."""
    import shutil

    monkeypatch.setattr(C, "MODELS", tmp_path)
    for name in ("maac_semi_s3", "maac_semi_s4"):
        (tmp_path / name).mkdir()
        (tmp_path / name / "progress.json").write_text(json.dumps({"validation": [
            {"transitions": 900_000, "collected": 100.8, "collected_ci95": 12.8}]}))
    shutil.copyfile(C.ROOT / "benchmarks" / "paper" / "models" / "grid" / "n48_900000.pt",
                    tmp_path / "maac_semi_s3" / "900000.pt")
    best = C.Entry("MAAC, best on validation", "maac_semi", "best")
    assert C.seed_runs("maac_semi", "best") == ["maac_semi_s3", "maac_semi_s4"]
    assert C.entry_runs(best) == ["maac_semi_s3"] and C.entry_marks(best) == [("maac_semi_s3", 900_000)]
    note = " ".join(C.seeds_note([best]))
    assert "`maac_semi_s3`" in note and "maac_semi_s4" not in note


def test_checkpoint_table_regenerates_from_the_committed_snapshots(tmp_path, monkeypatch):
    """Once the run folder is gone, maac_checkpoints.py reads the run's committed snapshots and validation scores."""
    import shutil

    from benchmarks.paper import maac_checkpoints as K

    monkeypatch.setattr(C, "MODELS", tmp_path / "models")
    monkeypatch.setattr(C, "RESULTS", tmp_path / "results")
    (tmp_path / "models" / "maac_semi_s4").mkdir(parents=True)
    shutil.copyfile(C.ROOT / "benchmarks" / "paper" / "models" / "grid" / "n48_900000.pt",
                    tmp_path / "models" / "maac_semi_s4" / "900000.pt")
    shutil.copyfile(C.ROOT / "benchmarks" / "paper" / "models" / "ddsa.zip", tmp_path / "models" / "ddsa.zip")
    (tmp_path / "models" / "maac_semi_s4.json").write_text(json.dumps({"validation": [
        {"transitions": 900_000, "collected": 100.8, "collected_ci95": 12.8}]}))
    monkeypatch.setattr(sys, "argv", ["maac_checkpoints.py", "--run", "maac_semi_s4", "--episodes", "1"])
    K.main()
    md = (tmp_path / "results" / "maac_semi_s4_checkpoints.md").read_text()
    assert "| 900,000 | 100.8 |" in md


def test_reward_normaliser_reads_the_windows_of_a_saved_buffer(tmp_path, monkeypatch):
    import numpy as np

    from benchmarks.paper import ablations as A
    from benchmarks.paper import reward_normaliser as R
    from tests.maac.helpers import fill_buffer, small_model

    run = C.Run("n48", "maac", "ForagingSemiClustered-v0", "test", folder=str(tmp_path / "runs"))
    monkeypatch.setattr(A, "ablation_run", lambda name: run)
    monkeypatch.setattr(C, "RESULTS", tmp_path / "results")
    model = small_model()
    fill_buffer(model, 50)
    C.run_dir(run).mkdir(parents=True)
    model.save_replay_buffer(C.run_dir(run) / "rl_model_replay_buffer_200_steps.pkl")
    monkeypatch.setattr(sys, "argv", ["reward_normaliser.py", "--run", "n48", "--mark", "200"])
    monkeypatch.setattr(R, "WINDOWS", ((0, 1e-4),))  # the first 100 transitions: 25 rows of 4 worlds
    R.main()
    rewards = model.replay_buffer.agent_rewards[:25].reshape(-1, model.n_agents).astype(np.float64)
    md = (tmp_path / "results" / "reward_normaliser_n48.md").read_text()
    assert f"| [0.0, 0.0) | {rewards.mean(0).mean():+.3f} | {rewards.std(0).mean():.3f} |" in md


def _finished_source(tmp_path, seed=0, **world_changes):
    """A finished 1M-transition grid-like run of the MAAC preset on disk: config.yml, manifest (with its world),
    a checkpoint, its replay buffer and the final model (placeholders: start_from copies, it does not load)."""
    import dataclasses

    import yaml

    from mpe_foraging.lookup import config_for

    source = C.Run("grid_row", "maac", "ForagingSemiClustered-v0", "test", seed=seed, budget=1_000_000,
                   folder=str(tmp_path / "grid"))
    folder = C.run_dir(source)
    (folder / source.env).mkdir(parents=True)
    saved = {**C.preset(source), "n_timesteps": 1_000_000, "optimize_memory_usage": False}
    (folder / source.env / "config.yml").write_text(yaml.dump(saved))
    world = json.loads(json.dumps(dataclasses.asdict(config_for(source.env, **saved["env_kwargs"]))))
    (folder / "manifest.json").write_text(json.dumps({"timesteps": 1_000_008, "budget_timesteps": 1_000_000,
                                                      "world": {**world, **world_changes}}))
    for name in ("rl_model_999960_steps.zip", "rl_model_replay_buffer_999960_steps.pkl", f"{source.env}.zip",
                 "monitor.csv"):
        (folder / name).write_bytes(b"x")
    (tmp_path / "grid" / "tb" / source.env / "MAAC_1").mkdir(parents=True)
    return source


def test_a_paper_run_starts_from_a_finished_grid_run_of_its_preset(tmp_path):
    import os

    source = _finished_source(tmp_path)
    run = C.Run("maac_semi", "maac", "ForagingSemiClustered-v0", "test", folder=str(tmp_path / "paper"))
    C.start_from(run, source)
    dst, src = C.run_dir(run), C.run_dir(source)
    pkl = "rl_model_replay_buffer_999960_steps.pkl"
    assert os.path.samefile(dst / pkl, src / pkl)  # the buffer is linked, not copied
    assert not os.path.samefile(dst / "monitor.csv", src / "monitor.csv")  # a resumed run rewrites its monitor
    assert (tmp_path / "paper" / "tb" / run.env / "MAAC_1").is_dir()
    assert not C.finished(run)  # its manifest holds the grid's 1M; the run's budget is the preset's
    cmd = C.train_command(run)
    assert Path(flag(cmd, "--resume")) == dst and flag(cmd, "-n") == str(C.preset(run)["n_timesteps"])
    with pytest.raises(SystemExit, match="exists already"):
        C.start_from(run, source)


def test_a_run_starts_from_another_with_the_hyperparameters_its_params_change(tmp_path):
    """A grid row that goes on from another with one change (n48_buffer_1_5M: a larger replay buffer): the change
    is written into the copied config.yml, which a resumed run trains with, and the manifest says so."""
    import yaml

    source = _finished_source(tmp_path)
    run = C.Run("n48_buffer", "maac", "ForagingSemiClustered-v0", "test", params=("buffer_size:1500000",),
                budget=1_500_000, folder=str(tmp_path / "row"))
    C.start_from(run, source)
    with open(C.run_dir(run) / run.env / "config.yml") as f:
        config = dict(yaml.load(f, Loader=yaml.UnsafeLoader))
    assert config["buffer_size"] == 1_500_000
    assert {k: v for k, v in config.items() if k != "buffer_size"} == \
        {k: v for k, v in {**C.preset(source), "n_timesteps": 1_000_000, "optimize_memory_usage": False}.items()
         if k != "buffer_size"}
    with open(C.run_dir(source) / source.env / "config.yml") as f:  # the source's record is untouched
        assert dict(yaml.load(f, Loader=yaml.UnsafeLoader))["buffer_size"] == C.preset(source)["buffer_size"]
    started = json.loads((C.run_dir(run) / "manifest.json").read_text())["started_from"]
    assert started["run"] == "grid_row" and started["timesteps"] == 1_000_008
    assert started["changed"] == {"buffer_size": [C.preset(source)["buffer_size"], 1_500_000]}
    assert flag(C.train_command(run), "-n") == "1500000"  # resumed to its own budget
    # a change the run does not name is still refused
    other = C.Run("n48_other", "maac", "ForagingSemiClustered-v0", "test", params=("buffer_size:1500000",),
                  folder=str(tmp_path / "other"))
    (C.run_dir(source) / source.env / "config.yml").write_text(yaml.dump(
        {**C.preset(source), "n_timesteps": 1_000_000, "batch_size": 7}))
    with pytest.raises(SystemExit, match="batch_size"):
        C.start_from(other, source)


def test_the_normaliser_row_and_maac_semi_s5_go_on_from_one_checkpoint(tmp_path):
    """n48_stats_all_s5 goes on from n48_s5 with MAAC's replay_buffer_kwargs changed (a dict, written into the
    copied config.yml as one), beside maac_semi_s5, which may start from the same finished n48_s5."""
    import dataclasses

    import yaml

    from benchmarks.paper import ablations as A

    assert A.ABLATIONS["n48_stats_all_s5"].start == "n48_s5" and A.PAIRED["n48_stats_all_s5"] == "maac_semi_s5"
    source = _finished_source(tmp_path, seed=5)
    row = dataclasses.replace(A.ablation_run("n48_stats_all_s5"), folder=str(tmp_path / "row"))
    C.start_from(row, source)
    with open(C.run_dir(row) / row.env / "config.yml") as f:
        config = dict(yaml.load(f, Loader=yaml.UnsafeLoader))
    assert config["replay_buffer_kwargs"] == {"reward_stats_over": "all"}
    assert config["buffer_size"] == C.preset(source)["buffer_size"]  # the paper's 1M buffer
    paper = dataclasses.replace(C.RUNS["maac_semi_s5"], folder=str(tmp_path / "paper"))
    C.start_from(paper, source)  # the same seed, preset and world: its first 1M is n48_s5's
    assert not C.finished(paper)


def test_a_grid_row_that_goes_on_from_another_reuses_its_rows(tmp_path, monkeypatch):
    """ablations.grid_rows: the row's checkpoints up to its start row's budget are that row's, not measured again."""
    from benchmarks.paper import ablations as A

    monkeypatch.setattr(A, "ABLATIONS", {
        "n48": A.grid("lead", "n_resources:48", params=()),
        "n48_more": A.replace(A.grid("on", "n_resources:48", params=("buffer_size:1500000",)), budget=1_500_000,
                              start="n48"),
        "n48_later": A.replace(A.grid("not begun", "n_resources:48", params=("buffer_size:1500000",)),
                               budget=1_500_000, start="n48")})
    monkeypatch.setattr(A, "ablation_run", lambda name: C.Run(name, "maac", A.ENV, "test",
                                                              folder=str(tmp_path / "runs" / name)))
    monkeypatch.setattr(A, "grid_checkpoints", lambda run: {})
    monkeypatch.setattr(C, "RESULTS", tmp_path)
    row = {"validation": "90.0", "validation_ci95": "1", "argmax_at_1000": "80"}
    C.write_csv(tmp_path / "ablation_grid.csv", [{"name": "n48", "transitions": m, **row} for m in (900_000, 1_000_000)]
                + [{"name": "n48_more", "transitions": 1_100_000, **row}])
    rows = A.grid_rows(episodes=1)
    assert [(r["name"], int(r["transitions"])) for r in rows] == [
        ("n48", 900_000), ("n48", 1_000_000), ("n48_more", 900_000), ("n48_more", 1_000_000), ("n48_more", 1_100_000)]


def test_start_from_a_run_recorded_before_a_world_field_existed(tmp_path):
    """A source whose manifest predates a world field (here n_resources_min) trained with its default: accepted."""
    import dataclasses

    from mpe_foraging.lookup import config_for

    source = _finished_source(tmp_path)
    manifest = json.loads((C.run_dir(source) / "manifest.json").read_text())
    manifest["world"].pop("n_resources_min")
    (C.run_dir(source) / "manifest.json").write_text(json.dumps(manifest))
    run = C.Run("maac_semi", "maac", "ForagingSemiClustered-v0", "test", folder=str(tmp_path / "paper"))
    C.start_from(run, source)
    assert C.run_dir(run).is_dir()
    assert "n_resources_min" in {f.name for f in dataclasses.fields(config_for(run.env))}


@pytest.mark.parametrize("seed, world, why", [(1, {}, "training seed"), (0, {"n_agents": 5}, "the world")])
def test_start_from_refuses_a_run_that_differs(tmp_path, seed, world, why):
    source = _finished_source(tmp_path, seed=seed, **world)
    run = C.Run("maac_semi", "maac", "ForagingSemiClustered-v0", "test", folder=str(tmp_path / "paper"))
    with pytest.raises(SystemExit, match=why):
        C.start_from(run, source)
    assert not C.run_dir(run).exists()


@pytest.fixture
def two_seeds(tmp_path, monkeypatch):
    """Two committed seeds of maac_semi (maac_semi, maac_semi_s3), each with its validation scores and two policy
    snapshots (from the committed grid snapshots), in a models folder of their own; 100-step test episodes."""
    import shutil

    monkeypatch.setattr(C, "MODELS", tmp_path)
    monkeypatch.setattr(C, "MAX_STEPS", 100)  # short test episodes: the same selection and arithmetic
    grid = C.ROOT / "benchmarks" / "paper" / "models" / "grid"
    for name, best, last in (("maac_semi", "n48_900000", "n48_1000000"), ("maac_semi_s3", "n48_s1_700000",
                                                                          "n48_s1_1000000")):
        (tmp_path / name).mkdir()
        marks = {int(best.rsplit("_", 1)[1]): best, int(last.rsplit("_", 1)[1]): last}
        for mark, snap in marks.items():
            shutil.copyfile(grid / f"{snap}.pt", tmp_path / name / f"{mark}.pt")
        (tmp_path / f"{name}.zip").write_bytes(b"")  # committed (the rows read the snapshots)
        validation = [{"transitions": m, "collected": 50.0 + (m == min(marks)) * 10, "collected_ci95": 1.0}
                      for m in sorted(marks)]
        (tmp_path / f"{name}.json").write_text(json.dumps({"validation": validation}))
    return tmp_path


def test_headline_gives_maac_over_its_training_seeds(two_seeds):
    """The headline's MAAC rows are the mean over the seeds of each seed's best-on-validation (or last) model, with
    the CI over the seeds."""
    from benchmarks.paper import headline as H

    tmp_path = two_seeds
    rows = {(r["mode"], r["selection"]): r for r in H.maac_rows(1)}
    best = rows[("argmax", "best")]
    assert best["runs"] == "maac_semi maac_semi_s3" and best["marks"] == "900000 700000"
    assert rows[("argmax", "last")]["marks"] == "1000000 1000000"
    per_seed = [C.evaluate_snapshot(tmp_path / n / f"{m}.pt", "ForagingSemiClustered-v0", 1).collected_at[0, -1]
                for n, m in (("maac_semi", 900_000), ("maac_semi_s3", 700_000))]
    m, h = C.mean_ci(per_seed)
    assert best["ci_over"] == "seeds" and best["semi-clustered_mean"] == pytest.approx(m)
    assert best["semi-clustered_ci95"] == pytest.approx(h)


def test_a_seed_lost_before_its_budget_gives_its_best_on_validation_from_its_trace(two_seeds):
    """A run declared lost (Run.lost: its folder went before its budget) counts among the seeds of the best-on-
    validation rows from its committed trace (progress.json and its snapshots), and not among the last's."""
    from benchmarks.paper import headline as H

    assert C.RUNS["maac_semi_s3"].lost and C.RUNS["maac_semi_s4"].lost and not C.RUNS["maac_semi_s5"].lost
    record = json.loads((two_seeds / "maac_semi_s3.json").read_text())
    for suffix in (".zip", ".json"):  # maac_semi_s3 as it is committed: never published, its trace only
        (two_seeds / f"maac_semi_s3{suffix}").unlink()
    assert C.seed_runs("maac_semi", "best") == C.seed_runs("maac_semi") == ["maac_semi"]  # no trace yet
    (two_seeds / "maac_semi_s3" / "progress.json").write_text(json.dumps(
        {"in_progress": True, "validation": record["validation"], "manifest": {"timesteps": 1_844_916}}))
    assert C.seed_runs("maac_semi", "best") == ["maac_semi", "maac_semi_s3"]
    assert C.seed_runs("maac_semi", "last") == ["maac_semi"] and not C.available("maac_semi_s3")
    rows = {(r["mode"], r["selection"]): r for r in H.maac_rows(1)}
    assert rows[("argmax", "best")]["runs"] == "maac_semi maac_semi_s3"
    assert rows[("argmax", "best")]["marks"] == "900000 700000"  # its best from the trace's validation scores
    assert rows[("sampled", "last")]["runs"] == "maac_semi" and rows[("sampled", "last")]["seeds"] == 1
    note = C.seeds_note(C.maac_entries("maac_semi"))[1]
    assert "Lost before their budget with their run folders (`maac_semi_s3` at 1,844,916 transitions)" in note
    assert "last: `maac_semi` at 1,000,000." in note
    assert any("`maac_semi_s3`" in line and "lost there with its run folder" in line
               for line in C.provenance(C.seed_runs("maac_semi", "best")))
    (two_seeds / "maac_semi_s3" / "progress.json").write_text(json.dumps({"validation": record["validation"],
                                                                          "manifest": {}}))
    assert C.lost_reach("maac_semi_s3") == 1_000_000  # no manifest yet: its last snapshot's mark


def test_experiments_give_maac_over_its_seeds_with_both_selections(two_seeds, monkeypatch):
    """Fig. 5 and Table II give MAAC's four rows (best on validation and last, argmax and sampled) over its seeds,
    from the same evaluations as the headline's."""
    import csv

    from benchmarks.paper import fig5_foraging, headline as H, table2_robustness

    monkeypatch.setattr(C, "RESULTS", two_seeds / "results")
    fig5_foraging.run(1)
    table2_robustness.run(1)
    with open(two_seeds / "results" / "fig5.csv", newline="") as f:
        fig5 = {r["controller"]: r for r in csv.DictReader(f)}
    with open(two_seeds / "results" / "table2.csv", newline="") as f:
        table2 = {r["controller"]: r for r in csv.DictReader(f) if r["distribution"] == "semi-clustered"}
    assert set(fig5) == set(table2) == {"MAAC, best on validation", "MAAC, last", "MAAC sampled, best on validation",
                                        "MAAC sampled, last"}  # CPFA and DDSA are not in this models folder
    head = {(r["mode"], r["selection"]): r for r in H.maac_rows(1)}
    for (mode, which), row in head.items():
        label = f"MAAC{' sampled' if mode == 'sampled' else ''}, {C.WHICH[which]}"
        assert float(fig5[label]["collected_mean"]) == float(table2[label]["collected_mean"]) == \
            round(row["semi-clustered_mean"], 2)
        assert fig5[label]["seeds"] == "2" and fig5[label]["ci_over"] == "seeds"
    md = (two_seeds / "results" / "fig5.md").read_text()
    assert "`maac_semi` at 900,000, `maac_semi_s3` at 700,000" in md


def test_grid_study_workers_take_the_rows_no_trial_holds(tmp_path):
    """The grid as an optuna study: a worker trains every row no trial holds, skips one a live worker elsewhere is
    training, runs again a row whose worker died (its process gone on this host, or its heartbeat stale), takes
    a claim whose worker died before asking, waits with a row that is not ready, and leaves other rows alone."""
    import os
    import subprocess
    import time

    import optuna

    from benchmarks.paper import grid_study as G
    from maac_sb3.scripted.tuning import HEARTBEAT_ATTR, WORKER_ATTR, open_storage

    storage = str(tmp_path / "grid.journal")
    rows = ["a", "b", "c", "d", "e", "f", "g"]
    study = optuna.create_study(storage=open_storage(storage), study_name=G.STUDY_NAME, direction="maximize",
                                load_if_exists=True)

    def running(row: str, worker: dict, beat: float) -> None:
        study.enqueue_trial({}, user_attrs={G.ROW: row})
        t = study.ask()
        t.set_user_attr(WORKER_ATTR, worker)
        t.set_user_attr(HEARTBEAT_ATTR, beat)

    study.enqueue_trial({}, user_attrs={G.ROW: "a"})
    study.tell(study.ask(), 1.0)  # "a" is finished already
    dead = subprocess.Popen(["true"])
    dead.wait()
    running("b", {"host": "elsewhere", "pid": 1, "id": "x"}, time.time())  # alive on another machine
    running("c", {"host": "elsewhere", "pid": 1, "id": "y"}, time.time() - 3600)  # its heartbeat is an hour old
    running("d", {"host": os.uname().nodename, "pid": dead.pid, "id": "z"}, time.time())  # its process is gone
    study.enqueue_trial({}, user_attrs={G.ROW: "f"})  # claimed by a worker that died before asking
    beats = []

    def train(row, heartbeat):
        heartbeat()
        beats.append(row)
        return float(ord(row))

    trained = G.work(storage, rows[:-1] + ["h"], train, stale_after_s=600, ready=lambda row: row != "h")
    assert sorted(trained) == sorted(beats) == ["c", "d", "e", "f"]
    by_row = {}
    for t in study.get_trials(deepcopy=False):
        by_row.setdefault(G.trial_row(t), []).append(t.state.name)
    assert by_row["b"] == ["RUNNING"] and by_row["c"] == ["FAIL", "COMPLETE"] and by_row["e"] == ["COMPLETE"]
    assert "g" not in by_row and "h" not in by_row  # not this worker's row; not ready
    assert G.work(storage, ["a", "b", "c"], train) == []  # nothing left for a second worker with those rows
    assert G.work(storage, ["g"], train) == ["g"]  # a worker given another row takes it


def test_the_buffer_row_is_shown_beside_the_paper_run_from_the_same_checkpoint(two_seeds):
    """ablations.paired_table: n48_buffer_1_5M's checkpoints from n48's 1M on, beside maac_semi's (its committed
    validation scores and snapshots), which went on from the same checkpoint."""
    from benchmarks.paper import ablations as A

    row = {"validation": "70.0", "validation_ci95": "2.0", "argmax_at_1000": "60.0", "argmax_at_1000_ci95": "3.0",
           "sampled_at_1000": "80.0", "sampled_at_1000_ci95": "4.0"}
    by_run = {"n48_buffer_1_5M": [{"name": "n48_buffer_1_5M", "transitions": m, **row}
                                  for m in (900_000, 1_000_000, 1_100_000)]}
    lines = A.paired_table(by_run, episodes=1)
    table = [line for line in lines if line.startswith("| 1,")]
    assert [line.split(" | ")[0] for line in table] == ["| 1,000,000", "| 1,100,000"]  # from the shared start on
    one = C.evaluate_snapshot(two_seeds / "maac_semi" / "1000000.pt", "ForagingSemiClustered-v0", 1)
    assert table[0].split(" | ")[1:5] == ["70.0 ± 2.0", "50.0 ± 1.0", "60.0 ± 3.0", C.pm(one.collected_at[:, -1])]
    assert table[1].split(" | ")[2] == "–"  # maac_semi has no record at 1.1M here


def test_a_row_trained_from_0_is_shown_beside_its_paper_run_from_the_first_checkpoint(two_seeds):
    """ablations.paired_table: n48_buffer_3_5M_s7, trained from 0 (no start row), beside maac_semi_s7 of the same
    training seed, from its first checkpoint on (the partner's cells from its committed trace)."""
    import shutil

    from benchmarks.paper import ablations as A

    assert A.ABLATIONS["n48_buffer_3_5M_s7"].start is None and A.PAIRED["n48_buffer_3_5M_s7"] == "maac_semi_s7"
    (two_seeds / "maac_semi_s7").mkdir()
    shutil.copyfile(two_seeds / "maac_semi" / "1000000.pt", two_seeds / "maac_semi_s7" / "100000.pt")
    (two_seeds / "maac_semi_s7" / "progress.json").write_text(json.dumps(
        {"in_progress": True, "validation": [{"transitions": 100_000, "collected": 30.0, "collected_ci95": 1.0}]}))
    row = {"validation": "20.0", "validation_ci95": "2.0", "argmax_at_1000": "10.0", "argmax_at_1000_ci95": "3.0",
           "sampled_at_1000": "15.0", "sampled_at_1000_ci95": "4.0"}
    by_run = {"n48_buffer_3_5M_s7": [{"name": "n48_buffer_3_5M_s7", "transitions": m, **row}
                                     for m in (100_000, 200_000)]}
    lines = A.paired_table(by_run, episodes=1)
    assert any("each trained from 0 on training seed 7" in line for line in lines)
    table = [line for line in lines if line.startswith("| 100,") or line.startswith("| 200,")]
    assert [line.split(" | ")[0] for line in table] == ["| 100,000", "| 200,000"]
    assert table[0].split(" | ")[1:3] == ["20.0 ± 2.0", "30.0 ± 1.0"] and table[1].split(" | ")[2] == "–"


def test_the_grid_table_goes_on_past_1_5M_in_a_table_of_its_own():
    """ablations.checkpoint_tables: checkpoints up to 1.5M in the first table for every row; a row that trained
    longer gets its later checkpoints in a second table, and rows that did not are not in it."""
    from benchmarks.paper import ablations as A

    def rows(name, marks):
        return [{"name": name, "transitions": m, "argmax_at_1000": str(m / 1e5)} for m in marks]

    lines = A.checkpoint_tables({"short": rows("short", (100_000, 200_000)),
                                 "long": rows("long", (100_000, 1_500_000, 1_600_000, 3_500_000))})
    first, second = lines[:lines.index("")], lines[lines.index("") + 3:]
    assert first[0] == "| run | 100k | 200k | 1500k |" and first[2:] == ["| short | 1.0 | 2.0 |  |",
                                                                          "| long | 1.0 |  | 15.0 |"]
    assert second == ["| run | 1.6M | 3.5M |", "|---|---:|---:|", "| long | 16.0 | 35.0 |"]
    assert "" not in A.checkpoint_tables({"short": rows("short", (100_000,))})  # nothing past 1.5M: one table


def test_a_row_is_shown_beside_a_paper_run_still_training(two_seeds):
    """ablations.partner_cells: a paper run not yet published gives its cells from its committed trace (progress.json
    and the snapshots beside it), so a pair shows before the paper run reaches its budget."""
    import shutil

    from benchmarks.paper import ablations as A

    (two_seeds / "maac_semi_s5").mkdir()
    shutil.copyfile(two_seeds / "maac_semi" / "1000000.pt", two_seeds / "maac_semi_s5" / "1000000.pt")
    assert A.partner_cells("maac_semi_s5", [1_000_000], {}, episodes=1) == {}  # no trace yet
    (two_seeds / "maac_semi_s5" / "progress.json").write_text(json.dumps(
        {"in_progress": True, "validation": [{"transitions": 1_000_000, "collected": 40.0, "collected_ci95": 2.0}]}))
    cells = A.partner_cells("maac_semi_s5", [1_000_000, 1_100_000], {}, episodes=1)
    one = C.evaluate_snapshot(two_seeds / "maac_semi_s5" / "1000000.pt", "ForagingSemiClustered-v0", 1)
    assert cells[1_000_000][:2] == ("40.0 ± 2.0", C.pm(one.collected_at[:, -1]))
    assert cells[1_100_000] == ("–", "–", "–")  # not reached yet
    assert not C.available("maac_semi_s5")  # and nothing else reads it as published


def test_the_buffer_row_of_another_seed_is_shown_beside_its_grid_row_pair():
    """ablations.paired_table: n48_buffer_1_5M_s3 beside n48_buffer_1M_s3, another grid row that went on from the same
    n48_s3 checkpoint with the paper's buffer: both sides from their own table rows, from the shared start on."""
    from benchmarks.paper import ablations as A

    pair, ours = A.ABLATIONS["n48_buffer_1M_s3"], A.ABLATIONS["n48_buffer_1_5M_s3"]
    assert pair.start == ours.start == "n48_s3"
    assert pair.params == () and pair.budget == ours.budget

    def rows(name, value):
        return [{"name": name, "transitions": m, "validation": str(value), "validation_ci95": "1.0",
                 "argmax_at_1000": str(value + 1), "argmax_at_1000_ci95": "1.0", "sampled_at_1000": str(value + 2),
                 "sampled_at_1000_ci95": "1.0"} for m in (900_000, 1_000_000, 1_100_000)]

    by_run = {"n48_buffer_1_5M_s3": rows("n48_buffer_1_5M_s3", 70), "n48_buffer_1M_s3": rows("n48_buffer_1M_s3", 30)}
    table = [line for line in A.paired_table(by_run, episodes=1) if line.startswith("| 1,")]
    assert [line.split(" | ")[0] for line in table] == ["| 1,000,000", "| 1,100,000"]
    assert table[1].split(" | ")[1:] == ["70.0 ± 1.0", "30.0 ± 1.0", "71.0 ± 1.0", "31.0 ± 1.0", "72.0 ± 1.0",
                                         "32.0 ± 1.0 |"]
    assert A.paired_table({"n48_buffer_1_5M_s3": rows("n48_buffer_1_5M_s3", 70)}, episodes=1) == []  # no pair yet


def test_each_preset_beyond_the_paper_is_its_grid_row_and_nothing_else():
    """Each preset of headline.BEYOND (maac_forager.yml, maac_forager_site_plan.yml) is the paper preset with what
    its grid row changes, and nothing else."""
    import ast

    import yaml

    from benchmarks.paper.ablations import ABLATIONS
    from benchmarks.paper.headline import BEYOND

    hyper = C.ROOT / "maac_sb3" / "hyperparams"
    for preset in BEYOND:
        row = ABLATIONS[preset.group]  # the row the headline reports as the preset
        for env_id in ("ForagingRandom-v0", "ForagingSemiClustered-v0", "ForagingClustered-v0",
                       "ForagingRandomBlocks-v0"):
            paper = yaml.safe_load((hyper / "maac.yml").read_text())[env_id]
            expected = {**paper, "n_timesteps": row.budget}
            expected["env_kwargs"] = {**paper["env_kwargs"], **{k: ast.literal_eval(v) for k, v in
                                                                (kv.split(":", 1) for kv in row.env_kwargs)}}
            expected.update({k: ast.literal_eval(v) for k, v in (kv.split(":", 1) for kv in row.params)})
            assert yaml.safe_load((hyper / f"{preset.preset}.yml").read_text())[env_id] == expected


def test_beyond_names_the_shipped_preset_of_each_row():
    """beyond.md's hyperparameters column: the paper preset's grid row, each preset of headline.BEYOND, and none for
    an ablation that no preset keeps; every name it gives is a file we ship."""
    from benchmarks.paper import beyond as B
    from benchmarks.paper.headline import BEYOND

    assert B.hyperparams(B.PAPER_ROW) == "maac" and B.hyperparams("n48_spu200_team") == ""
    assert [B.hyperparams(p.group) for p in BEYOND] == [p.preset for p in BEYOND]
    named = {B.hyperparams(p.group) for p in B.PRESETS} - {""}
    assert named == {"maac", *(p.preset for p in BEYOND)}
    assert all((C.ROOT / "maac_sb3" / "hyperparams" / f"{n}.yml").exists() for n in named)


def test_the_headline_gains_the_forager_preset_only_with_three_seeds():
    from benchmarks.paper import headline as H

    def rows(seeds):
        return [dict(group=H.BEYOND[0].group, mode=mode, layout=layout, seeds=str(seeds), collected_mean=str(mean),
                     collected_ci95="2.0", agent_collisions_mean="50.0")
                for mode in ("argmax", "sampled")
                for layout, mean in (("random", 176.0), ("semi-clustered", 160.0), ("clustered", 152.0))]

    assert H.forager_line(rows(2)) is None and H.forager_line([]) is None
    line = H.forager_line(rows(3))
    assert "(3 training seeds)" in line and "| 160.0 ± 2.0 (+10.0 % / -5.0 %) |" in line and "| 50.0 |" in line


def test_bf16_rows_are_set_beside_their_float32_twin_over_the_seeds_both_reached():
    """ablations.precision_table: n48_bf16's seeds beside n48's same seeds at the bf16 rows' 500k budget, both at
    that checkpoint and at the best on validation up to it; a seed that has not reached 500k on both sides is left
    out, and n48's checkpoints past 500k are not its candidates."""
    from benchmarks.paper import ablations as A

    for seed in A.BF16_SEEDS:
        name = "n48_bf16" + (f"_s{seed}" if seed else "")
        a = A.ABLATIONS[name]
        assert (a.seed, a.budget, a.params, a.env_kwargs) == (seed, 500_000, ("bf16:True",), ("n_resources:48",))
        twin = A.ABLATIONS["n48" + (f"_s{seed}" if seed else "")]
        assert twin.params == () and twin.env_kwargs == a.env_kwargs and twin.seed == seed

    def rows(name, marks, base):
        # validation peaks at 400k; the test score rises with the mark
        return [{"name": name, "transitions": m, "validation": str(90.0 if m == 400_000 else 10.0),
                 "argmax_at_1000": str(base + m / 100_000), "sampled_at_1000": str(base + 50 + m / 100_000)}
                for m in marks]

    upto = [100_000 * k for k in range(1, 6)]
    by_run = {"n48": rows("n48", upto + [600_000, 700_000], 10), "n48_s1": rows("n48_s1", upto, 20),
              "n48_s2": rows("n48_s2", upto, 30), "n48_bf16": rows("n48_bf16", upto, 11),
              "n48_bf16_s1": rows("n48_bf16_s1", upto, 21), "n48_bf16_s2": rows("n48_bf16_s2", upto[:3], 31)}
    lines = A.precision_table(by_run)
    assert "training seeds 0, 1 (" in lines[1]  # seed 2's bf16 run is short of 500k
    table = {tuple(cell.strip() for cell in line.split("|")[1:3]): line.split(" | ")[2:]
             for line in lines if line.startswith("| n48")}
    assert table[("n48", "500k")][0] == "15.0, 25.0"
    assert table[("n48_bf16", "500k")][0] == "16.0, 26.0"
    assert table[("n48", "best on validation up to 500k (400k, 400k)")][0] == "14.0, 24.0"
    assert table[("n48_bf16", "best on validation up to 500k (400k, 400k)")][2] == "65.0, 75.0"
    assert A.precision_table({k: v for k, v in by_run.items() if "bf16" not in k}) == []
