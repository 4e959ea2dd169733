"""Code of another git revision beside this checkout's, for before-and-after measurements in one run.

:func:`worktree` checks a revision out into a temporary folder; :func:`run_in` runs a snippet in a fresh interpreter
on the code of a checkout. Alternating fresh processes of the two is how the speed benchmarks compare code on a
shared machine whose timings drift between runs.
"""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


@contextlib.contextmanager
def worktree(rev: str) -> Iterator[Path]:
    """This repository at git revision ``rev``, checked out (detached) into a temporary folder while in use."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "checkout"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", "-q", str(path), rev], check=True)
        try:
            yield path
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(path)], check=False)


def run_in(root: Path, code: str, *args: str, env: dict[str, str] | None = None) -> str:
    """Run ``code`` (with ``args`` as sys.argv[1:]) in a fresh interpreter on the code of checkout ``root`` and return
    its stdout: it runs in ``root`` with it and its envs/ first on PYTHONPATH, so that checkout's maac_sb3,
    mpe_foraging and benchmarks come before the installed ones (an older checkout's benchmarks/ without __init__.py
    imports as a namespace package). ``env``: variables to set on top of this process's."""
    full = dict(os.environ, **(env or {}))
    full["PYTHONPATH"] = os.pathsep.join([str(root), str(root / "envs")] + ([full["PYTHONPATH"]]
                                                                            if full.get("PYTHONPATH") else []))
    return subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, check=True, cwd=root,
                          env=full).stdout

