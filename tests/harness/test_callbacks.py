"""ForagingMetricsCallback logs the same foraging/* tags for every algorithm."""

import glob
from pathlib import Path

import numpy as np
import pytest
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from maac_sb3.common.callbacks import ForagingMetricsCallback
from maac_sb3.harness import ALGORITHMS, make_venv

EXPECTED = {"foraging/collected", "foraging/collected_at_50", "foraging/agent_collisions",
            "foraging/block_collisions", "foraging/agent_0_return", "foraging/agent_5_return"}


def tags(folder) -> set[str]:
    (run,) = glob.glob(f"{folder}/*_1")
    acc = EventAccumulator(run)
    acc.Reload()
    return set(acc.Tags()["scalars"])


@pytest.mark.parametrize("algo, kwargs, steps", [
    ("maac", dict(batch_size=32, learning_starts=32, buffer_size=2000), 400),
    ("ppo", dict(n_steps=50, batch_size=100, n_epochs=1), 1200),
    ("ddsa", {}, 200),
])
def test_foraging_metrics_reach_tensorboard(tmp_path, algo, kwargs, steps):
    n_envs = 2 if algo != "ddsa" else 1
    env = make_venv(algo, "ForagingSemiClustered-v0", n_envs, seed=0,
                    env_kwargs=dict(max_steps=100, metrics_interval=50))
    model = ALGORITHMS[algo].zoo_class("MlpPolicy", env, tensorboard_log=str(tmp_path), **kwargs)
    agents = 6 if algo == "ppo" else 1
    model.learn(steps, callback=ForagingMetricsCallback(agents_per_world=agents), log_interval=1)
    assert EXPECTED <= tags(tmp_path), sorted(tags(tmp_path))


def test_ppo_view_marks_time_limits_and_keeps_the_final_metrics():
    import numpy as np
    env = make_venv("ppo", "ForagingSemiClustered-v0", 2, seed=0, env_kwargs=dict(max_steps=30))
    assert env.num_envs == 12 and env.observation_space.shape == (50,)
    env.reset()
    for _ in range(30):
        _, _, dones, infos = env.step(np.random.default_rng(0).integers(0, 5, 12))
    assert dones.all()
    assert all(i["TimeLimit.truncated"] and i["step"] == 30 and "terminal_observation" in i for i in infos)


def test_ppo_view_counts_what_was_off_the_ground_at_the_start_as_done():
    """A world that collected all it had (its drawn count, or what a mid-episode start left) exactly at max_steps
    terminated: it is not marked truncated; one with resources left is."""
    import numpy as np

    from maac_sb3.harness.ppo import MarkTimeLimits

    class Stub:  # the least of a VecEnv that step_wait reads
        num_envs, observation_space, action_space, render_mode = 2, None, None, None

        def step_wait(self):
            infos = [dict(step=30, collected=20, taken_at_start=28), dict(step=30, collected=20, taken_at_start=20)]
            return np.zeros(2), np.zeros(2), np.ones(2, bool), infos

    _, _, _, infos = MarkTimeLimits(Stub(), max_steps=30, n_resources=48).step_wait()
    assert [i["TimeLimit.truncated"] for i in infos] == [False, True]


def test_manifest_survives_a_kill_mid_write(tmp_path, monkeypatch):
    """The manifest is replaced whole: a run killed while writing it keeps the last one and still resumes."""
    import json

    from maac_sb3.harness import runs

    class Model:
        num_timesteps = 400

    first = runs.write_manifest(str(tmp_path), "maac", "ForagingSemiClustered-v0", 0, 800, Model(), 0.0)

    def killed(obj, f, **kwargs):
        f.write('{"algo": "ma')  # half a file, then the process dies
        raise KeyboardInterrupt

    monkeypatch.setattr(json, "dump", killed)
    with pytest.raises(KeyboardInterrupt):
        runs.write_manifest(str(tmp_path), "maac", "ForagingSemiClustered-v0", 0, 800, Model(), 0.0)
    monkeypatch.undo()
    assert json.loads((tmp_path / "manifest.json").read_text()) == first
    again = runs.write_manifest(str(tmp_path), "maac", "ForagingSemiClustered-v0", 0, 800, Model(), 0.0)
    assert again["timesteps"] == 400 and len(again["segments"]) == 1


def test_manifest_records_the_whole_training_world(tmp_path):
    """Every world field, defaults included: a default that changes later cannot silently change the record."""
    from maac_sb3.harness import runs
    from maac_sb3.common import ForagingVecEnv

    env = ForagingVecEnv(1, "ForagingClustered-v0", max_steps=100)

    class Model:
        num_timesteps = 0

        def get_env(self):
            return env

    world = runs.write_manifest(str(tmp_path), "maac", "ForagingClustered-v0", 0, 100, Model(), 0.0)["world"]
    assert world["layout"] == "clustered" and world["max_steps"] == 100 and world["r_dis"] == env.config.r_dis


def test_manifest_records_the_commit_it_trained_with(tmp_path):
    """Each segment names the code: this checkout's git HEAD, and whether tracked files had changes."""
    import subprocess

    from maac_sb3.common.machine import code_version
    from maac_sb3.harness import runs

    class Model:
        num_timesteps = 0

    code = runs.write_manifest(str(tmp_path), "maac", "ForagingSemiClustered-v0", 0, 100, Model(), 0.0)[
        "segments"][0]["code"]
    head = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True).stdout.strip()
    if not head:  # not run from a git checkout: nothing to name
        assert code is None
        return
    assert code == code_version() and code["commit"] == head and isinstance(code["dirty"], bool)


def test_resume_rebuilds_the_recorded_world(tmp_path):
    """A default changed since the run started: the recorded value wins; a field that no longer exists is refused."""
    import dataclasses
    import json

    from maac_sb3.common import config_for
    from maac_sb3.harness import HarnessError, runs

    env = "ForagingClustered-v0"
    manifest = tmp_path / "manifest.json"
    assert runs.recorded_world(str(tmp_path), env, "maac", {"max_steps": 100}) == {"max_steps": 100}  # no manifest
    world = json.loads(json.dumps(dataclasses.asdict(config_for(env, max_steps=100))))
    manifest.write_text(json.dumps({"world": {**world, "r_dis": -0.5}}))
    assert runs.recorded_world(str(tmp_path), env, "maac", {"max_steps": 100}) == {"max_steps": 100, "r_dis": -0.5}
    manifest.write_text(json.dumps({"world": {**world, "grip_strength": 2.0}}))
    with pytest.raises(HarnessError, match="grip_strength"):
        runs.recorded_world(str(tmp_path), env, "maac", {"max_steps": 100})


def test_validation_callback_keeps_the_best_on_validation_worlds(tmp_path):
    import csv

    import numpy as np

    from maac_sb3.common.callbacks import ValidationCallback
    from maac_sb3.common.seeds import TEST_SEEDS, validation_seeds
    from maac_sb3.common.vec_env import config_for
    from tests.maac.helpers import SMALL_ENV_ID, SMALL_WORLD, small_model

    model = small_model(n_envs=2)
    world = config_for(SMALL_ENV_ID, **{**SMALL_WORLD, "max_steps": 60})
    cb = ValidationCallback(world, eval_freq=50, seeds=validation_seeds(3), save_path=str(tmp_path), verbose=0)
    model.learn(300, callback=cb)  # 150 vector steps: evaluations at 50, 100 and 150
    with open(tmp_path / "validation.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [int(r["timesteps"]) for r in rows] == [100, 200, 300]
    collected = [float(r["collected"]) for r in rows]
    assert [float(r["best"]) for r in rows] == list(np.maximum.accumulate(collected))
    assert (tmp_path / "best_model.zip").exists()
    assert not set(cb.seeds) & set(TEST_SEEDS)  # never the test worlds
    # a resumed run keeps the best of its earlier segments
    again = ValidationCallback(world, eval_freq=50, seeds=validation_seeds(3), save_path=str(tmp_path), verbose=0)
    again.init_callback(model)
    assert again.best == max(collected)


def test_the_test_world_drops_what_only_shapes_training():
    from maac_sb3.common.evaluation import test_world_kwargs

    train = dict(n_resources=48, max_steps=100, r_dis=-0.5, hold_reward="holding", share_detections=True,
                 mid_episode_starts=0.5)
    assert test_world_kwargs(train) == dict(share_detections=True)


def test_eval_env_kwargs_change_the_test_world_and_keep_the_robots():
    """--eval-env-kwargs changes the test world a run validates in; the robots stay as they trained (the zoo's
    flag would replace the world, and a run that observes its search plan could not act in the default one)."""
    from types import SimpleNamespace

    from maac_sb3.harness.experiment import ForagingExperimentManager

    train = dict(n_resources=256, max_steps=1000, search_plan=True, r_dis=-0.5)
    world = ForagingExperimentManager.test_world
    assert world(SimpleNamespace(_eval_env_kwargs_args=None), train) == dict(search_plan=True)
    assert world(SimpleNamespace(_eval_env_kwargs_args=dict(max_steps=100)), train) == dict(search_plan=True,
                                                                                            max_steps=100)


def test_checkpoints_and_validations_keep_their_marks_after_a_resume_from_anywhere():
    """A run stopped between two checkpoints resumes from that step; its next checkpoints and validations must
    still land on the run's marks (multiples of save_freq x n_envs), not save_freq calls after the resume."""
    from types import SimpleNamespace

    from maac_sb3.common.callbacks import crossed

    model = SimpleNamespace(n_envs=12, num_timesteps=0)
    fired = []
    for t in range(453_012, 720_000, 12):  # resumed at 453,012 (a stop), every=8333 calls: marks 99,996 x k
        model.num_timesteps = t
        if crossed(model, 8333):
            fired.append(t)
    assert fired == [499_980, 599_976, 699_972]


def test_a_resume_keeps_the_runs_budget_and_frequencies(tmp_path):
    """--resume without -n aims at the run's own budget (its manifest's), not the YAML's; the checkpoint and
    validation frequencies come from the arguments it started with unless given again."""
    import json

    import yaml

    from maac_sb3.train import _kept_frequencies, store_dict

    env = "ForagingSemiClustered-v0"
    (tmp_path / env).mkdir()
    (tmp_path / env / "args.yml").write_text(yaml.dump({"save_freq": 400, "eval_freq": -1, "eval_episodes": 5,
                                                        "tensorboard_log": "", "log_interval": -1,
                                                        "n_timesteps": 3000}))
    (tmp_path / "manifest.json").write_text(json.dumps({"budget_timesteps": 2000}))
    kept = _kept_frequencies(str(tmp_path), env, ["--resume", str(tmp_path)])
    assert kept == ["-n", "2000", "--save-freq", "400", "--eval-freq", "-1", "--eval-episodes", "5",
                    "--log-interval", "-1"]
    assert _kept_frequencies(str(tmp_path), env, ["-n", "9000", "--save-freq", "7"])[:2] == ["--eval-freq", "-1"]
    # the world it validated in, when the run's command changed it
    world = {"max_steps": 100, "layout": "random"}
    (tmp_path / env / "args.yml").write_text(yaml.dump({"eval_freq": 300, "eval_env_kwargs": world}))
    kept = _kept_frequencies(str(tmp_path), env, ["-n", "9000"])
    assert kept == ["--eval-freq", "300", "--eval-env-kwargs", "layout:'random'", "max_steps:100"]
    assert store_dict(kept, "--eval-env-kwargs") == world  # the words read back as the zoo reads them


def test_a_resumed_monitor_drops_a_row_a_kill_cut_short(tmp_path):
    from maac_sb3.harness import make_venv

    path = tmp_path / "monitor.csv"
    path.write_text('#{"t_start": 100.0, "env_id": "None"}\nr,l,t\n-1.5,100,3.2\n-2.0,10')  # cut mid-row
    venv = make_venv("ddsa", "ForagingSemiClustered-v0", 1, seed=0, env_kwargs={"max_steps": 5},
                     monitor_file=str(path), append_monitor=True)
    venv.reset()
    for _ in range(5):
        venv.step(np.zeros((1, 6, 2), np.float32))
    venv.close()
    lines = path.read_text().splitlines()
    assert lines[:3] == ['#{"t_start": 100.0, "env_id": "None"}', "r,l,t", "-1.5,100,3.2"]
    assert len(lines) == 4 and lines[3].split(",")[1] == "5"  # the cut row is gone, the new episode follows


def test_a_resumed_monitor_keeps_the_episodes_its_checkpoint_holds(tmp_path):
    # a checkpoint at 250 transitions: the episodes after it (the third and fourth row) are played again on
    # resume, so their rows go; the new segment's rows follow the first two
    from maac_sb3.harness import make_venv
    from maac_sb3.harness.envs import monitor_rows_until

    text = b'#{"t_start": 1.0}\nr,l,t,collected\n1.0,100,2.0,3\n2.0,100,4.0,4\n3.0,100,6.0,5\n4.0,100,8.0,6\n'
    assert monitor_rows_until(text, 250) == b'#{"t_start": 1.0}\nr,l,t,collected\n1.0,100,2.0,3\n2.0,100,4.0,4\n'
    assert monitor_rows_until(text, 400) == text and monitor_rows_until(text, None) == text
    assert monitor_rows_until(text, 99).count(b"\n") == 2  # the header alone
    path = tmp_path / "monitor.csv"
    path.write_bytes(text.replace(b",collected", b"").replace(b",3\n", b"\n").replace(b",4\n", b"\n")
                     .replace(b",5\n", b"\n").replace(b",6\n", b"\n"))
    venv = make_venv("ddsa", "ForagingSemiClustered-v0", 1, seed=0, env_kwargs={"max_steps": 5},
                     monitor_file=str(path), append_monitor=True, resumed_at=250)
    venv.reset()
    for _ in range(5):
        venv.step(np.zeros((1, 6, 2), np.float32))
    venv.close()
    lines = path.read_text().splitlines()
    assert lines[2:4] == ["1.0,100,2.0", "2.0,100,4.0"] and len(lines) == 5 and lines[4].split(",")[1] == "5"


def test_resume_reads_the_run_from_its_folder_name(tmp_path):
    from maac_sb3.harness import HarnessError, run_folder_name
    from maac_sb3.train import prepare_argv

    run = tmp_path / "logs" / "maac" / "ForagingClustered-v0_3"
    run.mkdir(parents=True)
    assert run_folder_name(str(run)) == ("maac", "ForagingClustered-v0", 3)
    argv, _, resume = prepare_argv(["--resume", str(run)])
    assert argv[argv.index("--algo") + 1] == "maac" and argv[argv.index("--env") + 1] == "ForagingClustered-v0"
    with pytest.raises(HarnessError, match="not a run folder"):
        prepare_argv(["--resume", str(tmp_path)])


def test_conf_file_names_a_shipped_preset_or_a_path(tmp_path, monkeypatch):
    from maac_sb3.train import prepare_argv

    monkeypatch.chdir(tmp_path)  # a user's own folder, with no maac_sb3/ in it
    for name in ("maac_forager", "maac_forager.yml"):
        argv, _, _ = prepare_argv(["--algo", "maac", "--conf-file", name])
        conf = Path(argv[argv.index("--conf-file") + 1])
        assert conf.name == "maac_forager.yml" and conf.is_file() and argv.count("--conf-file") == 1
    (tmp_path / "maac_forager.yml").write_text("ForagingSemiClustered-v0: {}\n")  # a file of the user's wins
    argv, _, _ = prepare_argv(["--algo", "maac", "-conf", "maac_forager.yml"])
    assert argv[argv.index("-conf") + 1] == "maac_forager.yml"
    argv, _, _ = prepare_argv(["--algo", "maac", "--conf-file", "no_such.yml"])  # left to the zoo's error
    assert argv[argv.index("--conf-file") + 1] == "no_such.yml"
