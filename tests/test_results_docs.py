"""The README's headline table is the one benchmarks/paper/reproduce.py last wrote (headline.md)."""

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_readme_quotes_the_committed_headline_table():
    headline = (ROOT / "benchmarks" / "results" / "paper" / "headline.md").read_text()
    rows = [line for line in headline.splitlines() if line.startswith("|")]
    assert rows, "headline.md has no table"
    readme = (ROOT / "README.md").read_text()
    missing = [r for r in rows if r not in readme.splitlines()]
    assert not missing, f"README.md does not quote these rows of headline.md: {missing}"
