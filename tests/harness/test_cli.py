"""The CLIs as users run them: subprocesses with tiny budgets."""

import glob
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

ENV = "ForagingSemiClustered-v0"
SMALL = ["--env-kwargs", "max_steps:50"]
# tiny budgets per algorithm: a few hundred steps, small batches
TINY = {
    "maac": ["-n", "600", "-params", "batch_size:64", "learning_starts:64", "buffer_size:5000", "n_envs:4"],
    "ppo": ["-n", "1200", "-params", "n_envs:1", "n_steps:100", "batch_size:100", "n_epochs:1"],
    "ddsa": ["-n", "600"],
    "cpfa": ["-n", "1200", "-params", "population_size:4", "n_eval_episodes:2"],
}


def run(module: str, *args: str, timeout: float = 300, check: bool = True) -> subprocess.CompletedProcess:
    proc = subprocess.run([sys.executable, "-m", module, *args], capture_output=True, text=True, timeout=timeout,
                          env={**os.environ, "PYTHONUNBUFFERED": "1"})
    if check and proc.returncode != 0:
        raise AssertionError(f"{module} {' '.join(args)} failed ({proc.returncode}):\n{proc.stdout[-3000:]}\n"
                             f"{proc.stderr[-3000:]}")
    return proc


def run_all(calls: list[tuple[str, list[str]]], timeout: float = 300) -> list[subprocess.CompletedProcess]:
    """Several ``run(module, *args, check=False)`` at once, each in its own process: the error cases below spend
    their time starting Python and importing torch, one core each, so two cores take them two at a time."""
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    procs = [subprocess.Popen([sys.executable, "-m", module, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True, env=env) for module, args in calls]
    done = []
    try:
        for (module, args), proc in zip(calls, procs):
            out, err = proc.communicate(timeout=timeout)
            done.append(subprocess.CompletedProcess([module, *args], proc.returncode, out, err))
    finally:  # a timeout leaves none of them running
        for proc in procs:
            if proc.poll() is None:
                proc.kill()
    return done


@pytest.mark.slow
@pytest.mark.parametrize("algo", ["maac", "ppo", "ddsa", "cpfa"])
def test_cli_every_algo_trains_saves_evaluates_and_continues(tmp_path, algo):
    logs = str(tmp_path / "logs")
    run("maac_sb3.train", "--algo", algo, "--env", ENV, "-f", logs, "--eval-freq", "-1", "--save-freq", "300",
        "--seed", "0", *SMALL, *TINY[algo])
    run_dir = Path(logs) / algo / f"{ENV}_1"
    assert (run_dir / f"{ENV}.zip").exists()
    assert (run_dir / ENV / "config.yml").exists() and (run_dir / ENV / "command.txt").exists()
    from maac_sb3.harness import model_world  # every model zip carries the whole world it trained in

    assert model_world(str(run_dir / f"{ENV}.zip"))["max_steps"] == 50
    out = run("maac_sb3.evaluate", "--algo", algo, "-f", logs, "--env", ENV, "--episodes", "2", "--max-steps", "100",
              "--no-progress").stdout
    assert "| step |" in out and "agent-agent collisions" in out
    # outputs go to <folder>/eval, named for the algorithm, the mode, the world and the seeds
    (path,) = (Path(logs) / "eval").glob("*.json")
    assert path.name == f"evaluation_{algo}-argmax-run1_{ENV}_100steps_seeds1000-1001.json"
    data = json.loads(path.read_text())
    collected = np.array(data["episodes"][algo]["collected_at"])
    assert collected.shape == (2, 1) and np.all(collected <= np.array(data["episodes"][algo]["ceiling_at"]))
    assert path.with_suffix(".csv").read_text().startswith("model,metric,step,mean,ci95")
    assert not list(run_dir.glob("evaluation_*"))
    # continue from the saved model (-i), as rl_zoo3 does: a second run folder, the counters go on
    checkpoint = sorted(run_dir.glob("rl_model_*_steps.zip"))
    start = str(checkpoint[-1] if checkpoint else run_dir / f"{ENV}.zip")
    out = run("maac_sb3.train", "--algo", algo, "--env", ENV, "-f", logs, "--eval-freq", "-1", "-i", start, *SMALL,
              *TINY[algo]).stdout
    assert (Path(logs) / algo / f"{ENV}_2" / f"{ENV}.zip").exists()
    if algo == "maac":  # the checkpoint's own replay buffer comes with it
        assert "rl_model_replay_buffer_600_steps.pkl" in out


def test_cli_maac_validates_in_the_test_world_on_validation_seeds(tmp_path):
    """--eval-freq for MAAC: the model is validated in 1000-step, 256-resource worlds (the test world), not in
    the 48-resource, 50-step world it trains in, and the best is kept as best_model.zip."""
    import csv

    logs = str(tmp_path / "logs")
    out = run("maac_sb3.train", "--algo", "maac", "--env", ENV, "-f", logs, "--eval-freq", "300", "--eval-episodes",
              "2", "--seed", "0", "--env-kwargs", "max_steps:50", "n_resources:48", *TINY["maac"]).stdout
    run_dir = Path(logs) / "maac" / f"{ENV}_1"
    with open(run_dir / "validation.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [int(r["timesteps"]) for r in rows] == [300, 600]
    assert "collected by step 1000 on 2 validation worlds" in out
    assert (run_dir / "best_model.zip").exists()


def test_cli_compare_mode_uses_the_same_seeds(tmp_path):
    logs = str(tmp_path / "logs")
    for algo in ("ddsa", "cpfa"):
        run("maac_sb3.train", "--algo", algo, "--env", ENV, "-f", logs, "--eval-freq", "-1", *SMALL, *TINY[algo])
    out = run("maac_sb3.evaluate", "--compare", "ddsa", "cpfa", "-f", logs, "--env", ENV, "--episodes", "3",
              "--max-steps", "100", "--no-progress").stdout
    assert "ddsa collected" in out and "cpfa collected" in out
    (path,) = glob.glob(str(tmp_path / "logs" / "eval" / "*.json"))
    data = json.loads(Path(path).read_text())
    assert data["episodes"]["ddsa"]["seeds"] == data["episodes"]["cpfa"]["seeds"] == [1000, 1001, 1002]
    assert data["episodes"]["ddsa"]["ceiling_at"] == data["episodes"]["cpfa"]["ceiling_at"]


def test_cli_bad_input_names_what_is_allowed(tmp_path):
    conf = tmp_path / "maac.yml"
    conf.write_text("default:\n  n_timesteps: 100\n  policy: MlpPolicy\n  learning_rat: 0.001\n")
    cases = [
        ("maac_sb3.train", ["--algo", "sac"], "--algo sac is not one of ours; valid: maac, cpfa, ddsa, ppo"),
        ("maac_sb3.train", ["--algo", "ddsa", "--env", "CartPole-v1"], "--env CartPole-v1 is not one of our worlds; "
                                                                       "valid ids: ForagingRandom-v0"),
        ("maac_sb3.train", ["--algo", "maac", "-params", "batchsize:64"], "hyperparameter 'batchsize' (from"),
        ("maac_sb3.train", ["--algo", "ddsa", "--env-kwargs", "n_agent:3"], "unknown ForagingConfig field"),
        ("maac_sb3.train", ["--algo", "maac", "--sampler", "genetic"], "--sampler genetic is not allowed; valid: "
                                                                       "random, tpe, auto, nsgaii"),
        ("maac_sb3.train", ["--algo", "maac", "--conf-file", str(conf)], "hyperparameter 'learning_rat'"),
        ("maac_sb3.evaluate", ["--algo", "maac"], "no maac run for ForagingSemiClustered-v0"),
    ]
    extra = {"maac_sb3.train": ["-n", "10", "-f", str(tmp_path)], "maac_sb3.evaluate": ["-f", str(tmp_path)]}
    procs = run_all([(module, [*args, *extra[module]]) for module, args, _ in cases])
    for (module, args, message), proc in zip(cases, procs):
        assert proc.returncode != 0, (module, args)
        assert message in proc.stderr + proc.stdout, (module, args, proc.stderr[-2000:])
    assert "learning_rate" in procs[5].stderr  # the bad yaml key's message lists the valid ones


def rewrite_world(path: Path, **fields) -> None:
    """Change fields of the world a MAAC zip recorded (its ``data`` member), as an older version would have saved
    it."""
    import zipfile

    with zipfile.ZipFile(path) as zf:
        members = {name: zf.read(name) for name in zf.namelist()}
    data = json.loads(members["data"])
    data["world"].update(fields)
    members["data"] = json.dumps(data).encode()
    with zipfile.ZipFile(path, "w") as zf:
        for name, content in members.items():
            zf.writestr(name, content)


@pytest.mark.slow
def test_cli_killed_training_resumes_from_its_last_checkpoint_with_its_replay_buffer(tmp_path):
    logs = tmp_path / "logs"
    cmd = [sys.executable, "-m", "maac_sb3.train", "--algo", "maac", "--env", ENV, "-f", str(logs), "--eval-freq",
           "-1", "--save-freq", "400", "--seed", "1", *SMALL, "-n", "100000", "-params", "batch_size:64",
           "learning_starts:64", "buffer_size:20000", "n_envs:4"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    run_dir = logs / "maac" / f"{ENV}_1"
    deadline = time.time() + 240
    while time.time() < deadline and len(list(run_dir.glob("rl_model_replay_buffer_*_steps.pkl"))) < 2:
        time.sleep(0.5)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    # the buffer is written before its model: a kill between the two leaves the newest buffer without a model,
    # and the newest complete checkpoint is the one before
    saved = sorted(int(p.name.split("_")[-2]) for p in run_dir.glob("rl_model_replay_buffer_*_steps.pkl")
                   if (run_dir / f"rl_model_{p.name.split('_')[-2]}_steps.zip").exists())
    assert saved, "no checkpoint was written before the kill"
    last = saved[-1]
    config = (run_dir / ENV / "config.yml").read_text()
    # a world default that changed after the run started (r_dis did): the resumed run keeps the world its
    # checkpoint recorded
    assert json.loads((run_dir / "manifest.json").read_text())["world"]["r_dis"] == -0.1
    rewrite_world(run_dir / f"rl_model_{last}_steps.zip", r_dis=-0.5)
    monitor_before = (run_dir / "monitor.csv").read_bytes()
    # the same flags minus those that would change the run: it keeps its own hyperparameters, world and checkpoint
    # frequency (--save-freq is not given again)
    out = run("maac_sb3.train", "-f", str(logs), "--eval-freq", "-1", "-n", str(last + 400),
              "--resume", str(run_dir)).stdout
    assert f"rl_model_replay_buffer_{last}_steps.pkl" in out
    assert "Resuming with the run's hyperparameters" in out and "'n_envs': 4" in out
    assert (run_dir / ENV / "config.yml").read_text() == config  # not overwritten
    assert len(list(run_dir.glob("rl_model_replay_buffer_*_steps.pkl"))) <= 2  # the old segment's are pruned too
    assert f"Resuming at {last} of {last + 400} timesteps" in out
    assert "it keeps the world it trained in: r_dis=-0.5 (default now -0.1)" in out
    manifest = json.loads((run_dir / "manifest.json").read_text())
    assert manifest["world"]["r_dis"] == -0.5
    # every segment with its budget and seed; the run's budget is the newest segment's
    assert [s["budget_timesteps"] for s in manifest["segments"]] == [100000, last + 400]
    assert manifest["segments"][0]["seed"] == 1 and isinstance(manifest["segments"][1]["seed"], int)
    assert manifest["budget_timesteps"] == last + 400
    # monitor.csv keeps the killed segment's episodes up to the checkpoint (those after it are played again) and
    # appends the resumed one's, in one time line
    from maac_sb3.harness.envs import monitor_rows_until

    kept = monitor_rows_until(monitor_before, last).decode().splitlines()
    assert len(kept) > 2 and sum(int(float(r.split(",")[1])) for r in kept[2:]) <= last
    monitor_after = (run_dir / "monitor.csv").read_text().splitlines()
    assert monitor_after[:len(kept)] == kept and len(monitor_after) > len(kept)
    times = [float(line.split(",")[2]) for line in monitor_after[2:] if line.count(",") >= 2]
    assert times == sorted(times)

    from maac_sb3 import MAAC
    model = MAAC.load(run_dir / f"{ENV}.zip")
    assert model.num_timesteps == last + 400  # one budget, counted across the kill
    assert (run_dir / f"rl_model_{last + 400}_steps.zip").exists()


@pytest.mark.slow
@pytest.mark.parametrize("sampler", ["tpe", "nsgaii"])
def test_cli_optimize_maac_with_the_zoo_machinery(tmp_path, sampler):
    storage = tmp_path / "study.log"
    out = run("maac_sb3.train", "--algo", "maac", "--env", ENV, "-f", str(tmp_path), "-optimize", "--n-trials", "2",
              "--n-evaluations", "1", "--eval-episodes", "1", "--sampler", sampler, "--pruner", "none",
              "--storage", str(storage), "--study-name", "maac-test", "--no-optim-plots", "--seed", "0", *SMALL,
              "-n", "300", "-params", "learning_starts:64", "buffer_size:5000", "n_envs:2").stdout
    assert "Number of finished trials:  2" in out
    import optuna
    study = optuna.load_study(study_name="maac-test", storage=optuna.storages.JournalStorage(
        optuna.storages.journal.JournalFileBackend(str(storage))))
    assert len(study.trials) == 2 and {"learning_rate", "tau", "batch_size"} <= set(study.trials[0].params)
    assert glob.glob(str(tmp_path / "maac" / "report_*.csv"))


def test_cli_enjoy_records_a_gif(tmp_path):
    logs = str(tmp_path / "logs")
    run("maac_sb3.train", "--algo", "ddsa", "--env", ENV, "-f", logs, "--eval-freq", "-1", *SMALL, "-n", "100")
    gif = tmp_path / "ddsa.gif"
    out = run("maac_sb3.enjoy", "--algo", "ddsa", "-f", logs, "--env", ENV, "--gif", str(gif), "--max-steps", "20",
              "--every", "5", "--size", "120").stdout
    assert gif.read_bytes()[:6] in (b"GIF89a", b"GIF87a") and "4 frames" in out


@pytest.mark.slow
def test_cli_user_errors_are_one_line_not_a_traceback(tmp_path):
    logs = str(tmp_path / "logs")
    run("maac_sb3.train", "--algo", "ddsa", "--env", ENV, "-f", logs, "--eval-freq", "-1", *SMALL, "-n", "100")
    cases = [
        ("maac_sb3.train", ["--algo", "ddsa", "--env-kwargs", "n_agents:0", "-n", "10", "-f", logs]),
        ("maac_sb3.evaluate", ["--algo", "ddsa", "-f", logs, "--env", ENV, "--env-kwargs", "n_agents:0"]),
        ("maac_sb3.enjoy", ["--algo", "ddsa", "-f", logs, "--env", ENV, "--gif", str(tmp_path / "x.gif"),
                            "--env-kwargs", "n_agents:0"]),
        ("maac_sb3.train", ["--algo", "maac", "-params", "normalize:True", "-n", "10", "-f", logs]),
        ("maac_sb3.train", ["--resume", f"{logs}/ddsa/{ENV}_1", "--env", "ForagingRandom-v0"]),
        ("maac_sb3.evaluate", ["--algo", "ddsa", "-f", logs, "--env", ENV, "--load-last-checkpoint"]),
        ("maac_sb3.train", ["--resume", f"{logs}/maac/{ENV}_9"]),
    ]
    procs = run_all(cases)
    for (module, args), proc in zip(cases, procs):
        assert proc.returncode != 0, (module, args)
        assert "Traceback" not in proc.stderr, (module, args, proc.stderr[-2000:])
        assert f"{module}: error:" in proc.stderr, (module, args, proc.stderr[-2000:])
    assert "--load-last-checkpoint" in procs[-2].stderr
    proc = procs[-1]
    assert f"--resume {logs}/maac/{ENV}_9: no such run folder" in proc.stderr, proc.stderr[-2000:]


MODELS = Path(__file__).resolve().parents[2] / "benchmarks" / "paper" / "models"


def test_cli_compare_published_model_files_with_labels_and_modes(tmp_path):
    """The committed models side by side: MAAC by argmax and sampled, CPFA and DDSA in one table, on the same seeds;
    the outputs go to <folder>/eval, never into the models folder; the header says which world each ran in."""
    before = sorted(p.name for p in MODELS.iterdir())
    logs = tmp_path / "logs"
    out = run("maac_sb3.evaluate", "--compare", f"MAAC argmax=maac:{MODELS}/maac_semi.zip:argmax",
              f"MAAC sampled=maac:{MODELS}/maac_semi.zip:sampled", f"cpfa:{MODELS}/cpfa_semi.zip",
              f"ddsa:{MODELS}/ddsa.zip", "-f", str(logs), "--episodes", "2", "--max-steps", "100",
              "--no-progress").stdout
    for name in ("MAAC argmax", "MAAC sampled", "cpfa", "ddsa"):
        assert f"| {name} collected" in out or f" {name} collected |" in out, out
    assert "ddsa (argmax, " in out and "another world than it trained in: max_steps 1000 -> 100" in out
    (path,) = (logs / "eval").glob("*.json")
    assert path.name == ("evaluation_MAAC-argmax-maac_semi_MAAC-sampled-maac_semi_cpfa-argmax-cpfa_semi_"
                         "ddsa-argmax-ddsa_ForagingSemiClustered-v0_100steps_seeds1000-1001.json")
    meta = json.loads(path.read_text())["meta"]
    assert [m["mode"] for m in meta["models"].values()] == ["argmax", "sampled", "argmax", "argmax"]
    assert sorted(p.name for p in MODELS.iterdir()) == before


@pytest.mark.slow
def test_cli_bad_values_damaged_files_and_unwritable_folders_are_one_line(tmp_path):
    """Each as a new user meets it: a value the zoo cannot evaluate, a bad world before any hyperparameter dump, a
    truncated or corrupted MAAC zip, a model of another algorithm, a log folder that cannot be written."""
    import shutil
    import zipfile

    truncated = tmp_path / "truncated.zip"
    truncated.write_bytes((MODELS / "maac_semi.zip").read_bytes()[:3_000_000])
    corrupted = tmp_path / "corrupted.zip"
    shutil.copy(MODELS / "maac_semi.zip", corrupted)
    with zipfile.ZipFile(corrupted) as zf:
        offset = zf.getinfo("policy.pth").header_offset + 200
    data = bytearray(corrupted.read_bytes())
    data[offset:offset + 64] = bytes(64)
    corrupted.write_bytes(bytes(data))
    afile = tmp_path / "afile"
    afile.write_text("x")
    cases = [
        ("maac_sb3.train", ["--algo", "maac", "-params", "batch_size:abc"], "-params batch_size:abc: 'abc' is not a "
                                                                            "Python value"),
        ("maac_sb3.train", ["--algo", "maac", "--env-kwargs", "max_steps:abc"], "--env-kwargs max_steps:abc"),
        ("maac_sb3.train", ["--algo", "maac", "--env-kwargs", "bogus:3"], "unknown ForagingConfig field(s) 'bogus'"),
        ("maac_sb3.train", ["--algo", "ddsa", "-f", str(afile / "logs")], "Not a directory"),
        ("maac_sb3.evaluate", ["--algo", "maac", "--model", str(truncated)], "is not a readable model zip"),
        ("maac_sb3.evaluate", ["--algo", "maac", "--model", str(corrupted)], "cannot be loaded as a maac model"),
        ("maac_sb3.evaluate", ["--algo", "maac", "--model", str(MODELS / "ddsa.zip")], "holds a ddsa model, not "
                                                                                        "maac: use --algo ddsa"),
        ("maac_sb3.evaluate", ["--algo", "ddsa", "--model", str(MODELS / "ddsa.zip"), "--max-steps", "50"],
         "shorter than the world's metrics_interval"),
        ("maac_sb3.enjoy", ["--algo", "ddsa", "--model", str(MODELS / "maac_semi.zip"), "--gif",
                            str(tmp_path / "x.gif")], "holds a maac model, not ddsa"),
    ]
    extra = ["-n", "10", "-f", str(tmp_path / "logs")]
    procs = run_all([(module, [*args, *(extra if module.endswith("train") and "-f" not in args else [])])
                     for module, args, _ in cases])
    for (module, args, message), proc in zip(cases, procs):
        assert proc.returncode != 0, (module, args)
        assert "Traceback" not in proc.stderr, (module, args, proc.stderr[-2000:])
        lines = (proc.stdout + proc.stderr).strip().splitlines()
        assert lines[-1].startswith(f"{module}: error:") and message in lines[-1], (module, args, lines[-5:])
        if "--env-kwargs" in args or "-params" in args:
            assert len(lines) == 1, (args, lines[:5])  # no hyperparameter dump before it


def test_a_checkpoint_on_a_full_disk_leaves_no_part_file(tmp_path):
    """A write that fails (a full disk) removes its .part and raises; the checkpoint before it stays whole."""
    import errno

    from maac_sb3.common.files import write_whole

    def full_disk(path):
        with open(path, "wb") as f:
            f.write(b"half a buffer")
        raise OSError(errno.ENOSPC, "No space left on device", path)

    target = tmp_path / "rl_model_replay_buffer_100_steps.pkl"
    with pytest.raises(OSError, match="No space left"):
        write_whole(str(target), full_disk)
    assert not list(tmp_path.iterdir())
    write_whole(str(target), lambda path: Path(path).write_bytes(b"whole"))
    assert target.read_bytes() == b"whole" and not list(tmp_path.glob("*.part"))
