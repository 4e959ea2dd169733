"""Stopping a training run as users do, literally: ``timeout -s TERM`` (what schedulers and container runtimes
send), and a run started with ``&`` in a non-interactive shell (SIGINT ignored, as such a background job starts)
stopped with ``kill -INT``. Each writes a final save that ``--resume`` continues."""

import json
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ENV = "ForagingSemiClustered-v0"
TRAIN = [sys.executable, "-m", "maac_sb3.train", "--algo", "maac", "--env", ENV, "--eval-freq", "-1", "--save-freq",
         "400", "--seed", "1", "--env-kwargs", "max_steps:50", "-n", "100000", "-params", "batch_size:64",
         "learning_starts:64", "buffer_size:5000", "n_envs:4"]


def wait_for_checkpoint(run_dir: Path, seconds: float = 240) -> None:
    deadline = time.time() + seconds
    while time.time() < deadline and not list(run_dir.glob("rl_model_*_steps.zip")):
        time.sleep(0.5)
    assert list(run_dir.glob("rl_model_*_steps.zip")), "no checkpoint before the deadline"
    time.sleep(1.0)  # somewhere between two checkpoints


def check_saved_and_resumes(logs: Path) -> None:
    """The model and a checkpoint with its buffer at the step reached, the manifest short of its budget, no .part;
    then --resume continues from there to a new budget."""
    from maac_sb3 import MAAC

    run_dir = logs / "maac" / f"{ENV}_1"
    manifest = json.loads((run_dir / "manifest.json").read_text())
    reached = manifest["timesteps"]
    assert 400 <= reached == MAAC.load(run_dir / f"{ENV}.zip").num_timesteps < manifest["budget_timesteps"]
    assert (run_dir / f"rl_model_{reached}_steps.zip").exists()
    assert (run_dir / f"rl_model_replay_buffer_{reached}_steps.pkl").exists()
    assert not list(run_dir.glob("*.part"))

    from benchmarks.paper import common as C

    paper_run = C.Run("stopped", "maac", ENV, "test", seed=1, folder=str(logs))
    assert not C.finished(paper_run) and "--resume" in C.train_command(paper_run)

    proc = subprocess.run([sys.executable, "-m", "maac_sb3.train", "--resume", str(run_dir), "-n", str(reached + 200)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert f"Resuming at {reached} of {reached + 200} timesteps" in proc.stdout
    assert MAAC.load(run_dir / f"{ENV}.zip").num_timesteps >= reached + 200


@pytest.mark.slow
def test_timeout_sends_sigterm_and_the_run_saves_and_resumes(tmp_path):
    logs = tmp_path / "logs"
    run_dir = logs / "maac" / f"{ENV}_1"
    proc = subprocess.Popen(["timeout", "--preserve-status", "-s", "TERM", "600", *TRAIN, "-f", str(logs)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    wait_for_checkpoint(run_dir)
    # timeout's time is up now: GNU timeout counts with alarm(), and on SIGALRM sends the run its -s signal
    proc.send_signal(signal.SIGALRM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 128 + signal.SIGTERM, err[-2000:]
    assert "Stopped by signal 15" in err
    check_saved_and_resumes(logs)


@pytest.mark.slow
def test_a_background_job_of_a_script_stops_on_kill_int_and_resumes(tmp_path):
    logs = tmp_path / "logs"
    run_dir = logs / "maac" / f"{ENV}_1"
    script = (f"{shlex.join([*TRAIN, '-f', str(logs)])} > {tmp_path}/train.log 2>&1 &\n"
              f"echo $! > {tmp_path}/pid\nwait $!\necho $? > {tmp_path}/rc\n")
    shell = subprocess.Popen(["bash", "-c", script])  # non-interactive: the job starts with SIGINT ignored
    wait_for_checkpoint(run_dir)
    pid = int((tmp_path / "pid").read_text())
    subprocess.run(["kill", "-INT", str(pid)], check=True)
    shell.wait(timeout=120)
    log = (tmp_path / "train.log").read_text()
    assert (tmp_path / "rc").read_text().strip() == str(128 + signal.SIGINT), log[-2000:]
    assert "Stopped by signal 2" in log
    check_saved_and_resumes(logs)
