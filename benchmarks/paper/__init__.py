"""The paper's experiments: ``python benchmarks/paper/reproduce.py`` runs them all (README, docs/results.md)."""
