"""Every CLI line of the README works as written, with tiny budgets appended (the flags a line gives later win,
as argparse takes the last), in a fresh folder that holds nothing but the committed models."""

import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
MODELS = ROOT / "benchmarks" / "paper" / "models"
# appended to each kind of line: a few hundred transitions, small batches, short episodes
TINY_TRAIN = {
    "maac": ["-n", "600", "-params", "batch_size:64", "learning_starts:64", "buffer_size:5000", "n_envs:4",
             "demo_transitions:600", "--save-freq", "300"],  # demo_transitions: a preset with a demonstrator
    "ppo": ["-n", "1200", "-params", "n_envs:1", "n_steps:100", "batch_size:100", "n_epochs:1"],
    "ddsa": ["-n", "600"],
    "cpfa": ["-n", "1200", "-params", "population_size:4", "n_eval_episodes:2"],
}
TINY = {
    "resume": ["-n", "900"],
    "optimize": ["-n", "300", "--n-trials", "2", "--n-evaluations", "1", "--eval-episodes", "1", "--no-optim-plots",
                 "-params", "learning_starts:64", "buffer_size:5000", "n_envs:2"],
    # validation in the test world's layout, but 100-step episodes (tests/harness/test_cli.py checks the full one)
    "validate": ["--eval-freq", "300", "--eval-episodes", "1", "--eval-env-kwargs", "max_steps:100"],
    "maac_sb3.evaluate": ["--episodes", "2", "--max-steps", "100", "--no-progress"],
    "maac_sb3.enjoy": ["--max-steps", "20", "--every", "5", "--size", "120"],
}


def readme_commands() -> list[list[str]]:
    """The ``python -m maac_sb3.<cli>`` lines of the README's bash blocks, continuation lines joined, comments
    dropped."""
    text = (ROOT / "README.md").read_text()
    commands = []
    for block in re.findall(r"```bash\n(.*?)```", text, re.S):
        for line in block.replace("\\\n", " ").splitlines():
            words = shlex.split(line, comments=True)
            if words[:3] and words[:2] == ["python", "-m"] and words[2].startswith("maac_sb3."):
                commands.append(words[2:])
    return commands


def tiny(words: list[str]) -> list[str]:
    module, args = words[0], words[1:]
    if module != "maac_sb3.train":
        return [*words, *TINY.get(module, [])]
    if "--resume" in args:
        return [*words, *TINY["resume"]]
    if "-optimize" in args:
        return [*words, *TINY["optimize"]]
    algo = args[args.index("--algo") + 1] if "--algo" in args else "maac"
    return [*words, *TINY_TRAIN[algo], *(TINY["validate"] if "--eval-freq" in args else ["--eval-freq", "-1"])]


def test_readme_lists_the_clis():
    modules = {words[0] for words in readme_commands()}
    assert modules == {"maac_sb3.train", "maac_sb3.evaluate", "maac_sb3.enjoy"}, modules


@pytest.mark.slow
def test_every_readme_cli_line_works_as_written(tmp_path):
    (tmp_path / "benchmarks" / "paper").mkdir(parents=True)
    (tmp_path / "benchmarks" / "paper" / "models").symlink_to(MODELS)
    before = sorted(p.name for p in MODELS.iterdir())
    for words in readme_commands():
        command = [sys.executable, "-m", *tiny(words)]
        proc = subprocess.run(command, cwd=tmp_path, capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0, (f"README line failed: python -m {shlex.join(words)}\n{proc.stdout[-2000:]}\n"
                                      f"{proc.stderr[-3000:]}")
    assert sorted(p.name for p in MODELS.iterdir()) == before  # nothing written beside the committed models
    assert list((tmp_path / "logs" / "eval").glob("evaluation_*.json"))


def readme_python_blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", (ROOT / "README.md").read_text(), re.S)


@pytest.mark.parametrize("index", range(len(readme_python_blocks())))
def test_every_readme_python_block_runs_on_its_own(tmp_path, index):
    """Each block in a fresh interpreter, as a reader pastes it (a training budget cut to a few hundred steps)."""
    code = readme_python_blocks()[index].replace("model.learn(200_000", "model.learn(600")
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, f"README python block {index + 1} failed:\n{code}\n{proc.stderr[-3000:]}"
