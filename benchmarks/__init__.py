"""Benchmarks and the paper's experiments, each a script run from the checkout's root
(``python benchmarks/throughput.py``, ``python benchmarks/paper/reproduce.py``).

A package installed with the project (``pip install -e .``), so the scripts and the tests import each other's
modules as ``benchmarks.<name>`` and ``benchmarks.paper.<name>`` from anywhere, without path edits.
"""
