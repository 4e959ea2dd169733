import subprocess
import sys


def test_main_job_prints_metrics_and_writes_the_frame(tmp_path):
    out = tmp_path / "frame.png"
    proc = subprocess.run([sys.executable, "-m", "maac_sb3.demo", "--episodes", "1", "--out", str(out)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "collected" in proc.stdout and "@1000" in proc.stdout and "agent_coll" in proc.stdout
    assert out.read_bytes()[:4] == b"\x89PNG"


def test_main_job_rejects_unknown_env():
    proc = subprocess.run([sys.executable, "-m", "maac_sb3.demo", "--env", "Nope-v0"], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 2 and "invalid choice: 'Nope-v0'" in proc.stderr
