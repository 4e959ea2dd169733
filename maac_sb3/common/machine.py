"""What a measurement depends on, described once: a run's manifest and every benchmark's results use this.

:func:`machine` is the record (CPU, cores, torch, its threads, CUDA, Python); :func:`machine_line` its one-line
form; :func:`code_version` the code a run trained with; :func:`command_line` the command a results file was written
by; :func:`load_average` and :func:`bf16_hardware` the extras some benchmarks print beside it;
:func:`has_bf16_matmul` what ``MAAC(bf16="auto")`` decides by and :func:`mkl_off_its_fast_path` what
``MAAC(onednn_float32=True)`` does. torch is imported only when the record asks for it.
"""

from __future__ import annotations

import functools
import os
import platform
import shlex
import sys
from typing import Any


def _cpuinfo() -> dict[str, str]:
    """The first processor's fields of /proc/cpuinfo ({} where there is none)."""
    fields: dict[str, str] = {}
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if not line.strip():
                    break
                key, _, value = line.partition(":")
                fields.setdefault(key.strip(), value.strip())
    except OSError:
        pass
    return fields


def _bf16_flags(flags: set[str]) -> list[str]:
    """The CPU flags of bf16 matrix instructions among ``flags``, the faster first."""
    return [f for f in ("amx_bf16", "avx512_bf16") if f in flags]


def cpu_name() -> str:
    """The CPU's model name from /proc/cpuinfo with its family, model and widest vector instructions, e.g.
    ``"AMD EPYC (family 26 model 2, AVX-512, avx512_bf16)"``: virtual machines often show one name for CPUs that
    round and run differently (an AVX2 EPYC and an AVX-512 one). Else what ``platform`` knows, else ``"unknown"``."""
    info = _cpuinfo()
    if "model name" not in info:
        return platform.processor() or platform.machine() or "unknown"
    flags = set(info.get("flags", "").split())
    isa = "AMX" if "amx_tile" in flags else "AVX-512" if "avx512f" in flags else "AVX2" if "avx2" in flags else None
    bf16 = _bf16_flags(flags)[:1]
    ident = [f"family {info['cpu family']} model {info['model']}"] if "cpu family" in info and "model" in info else []
    detail = ", ".join(ident + ([isa] if isa else []) + bf16)
    return f"{info['model name']} ({detail})" if detail else info["model name"]


def machine(torch: bool = True) -> dict[str, Any]:
    """What a run's numbers depend on: ``cpu``, ``cores``, ``torch``, ``torch_threads``, ``cuda``, ``python``.

    :param torch: False leaves out the torch fields (and does not import torch).
    """
    out: dict[str, Any] = {"cpu": cpu_name(), "cores": os.cpu_count()}
    if torch:
        import torch as th

        out.update(torch=th.__version__, torch_threads=th.get_num_threads(), cuda=th.cuda.is_available())
    out["python"] = platform.python_version()
    return out


def machine_line() -> str:
    """``"<cpu>, <cores> cores, Python <version>"``: the machine in a results file's header."""
    m = machine(torch=False)
    return f"{m['cpu']}, {m['cores']} cores, Python {m['python']}"


@functools.lru_cache(maxsize=None)
def code_version() -> dict[str, Any] | None:
    """The code a run trains with: ``commit`` (the git HEAD of the checkout this package is imported from) and
    ``dirty`` (uncommitted changes to tracked files), or None outside a git checkout of this package (an installed
    wheel, even inside another repository). Two runs of one seed differ when the code between them changed how a
    draw or a sum falls, so the record says which. Read once per process (a training calls it as it starts): the
    checkout may move on while it runs."""
    import subprocess

    here = os.path.dirname(os.path.abspath(__file__))
    try:
        git = lambda *a: subprocess.run(["git", "-C", here, *a], capture_output=True, text=True,  # noqa: E731
                                        timeout=10, check=True).stdout.strip()
        git("ls-files", "--error-unmatch", os.path.basename(__file__))  # this package's checkout, not one around it
        return {"commit": git("rev-parse", "HEAD"), "dirty": bool(git("status", "--porcelain", "--untracked-files=no"))}
    except (OSError, subprocess.SubprocessError):
        return None


def command_line(*program: str, argv: list[str] | None = None) -> str:
    """The command as it was run, shell-quoted so that it reruns as written: ``python``, ``program`` (a script's path
    from the repository's root, or ``-m`` and a module) and its arguments (``argv``, by default ``sys.argv[1:]``)."""
    return shlex.join(["python", *program, *(sys.argv[1:] if argv is None else argv)])


def load_average() -> tuple[float, float, float]:
    """The 1, 5 and 15 minute load averages, rounded to 2 decimals (the machine is shared: say how busy)."""
    return tuple(round(x, 2) for x in os.getloadavg())


def _cpu_bf16_flags() -> list[str] | None:
    """The CPU's bf16 matrix-instruction flags (``_bf16_flags``), None where its flags cannot be read."""
    flags = _cpuinfo().get("flags")
    return None if flags is None else _bf16_flags(set(flags.split()))


@functools.lru_cache(maxsize=1)
def has_bf16_matmul() -> bool:
    """Whether the CPU has bf16 matrix instructions (``amx_bf16`` or ``avx512_bf16``), where bf16 autocast is faster
    than float32 (``MAAC(bf16="auto")``); False where the CPU's flags cannot be read."""
    return bool(_cpu_bf16_flags())


def bf16_hardware() -> str:
    """Which bf16 matrix instructions the CPU has (without them torch emulates bf16 matmuls, slower than float32)."""
    found = _cpu_bf16_flags()
    if found is None:
        return "unknown"
    return ", ".join(found) if found else "none (no amx_bf16 or avx512_bf16: bf16 matmuls are emulated)"


@functools.lru_cache(maxsize=1)
def mkl_off_its_fast_path() -> bool:
    """Whether the CPU has AVX-512 and is not Intel's: there MKL, which runs torch's float32 matmuls on CPU, takes
    a generic code path (its verbose log names no instruction set), while oneDNN, which picks its kernels by the
    CPU's instructions, runs AVX-512 ones. On an AMD EPYC of family 26 the update round's 49 float32 products, timed
    alone, took 14.0 ms on oneDNN against 34.4 on MKL (two profiles of 2026-12-24, docs/maac.md, Speed); other
    AVX-512 CPUs that are not Intel's are not measured. False where the CPU's fields cannot be read."""
    info = _cpuinfo()
    flags = set(info.get("flags", "").split())
    return "avx512f" in flags and info.get("vendor_id", "GenuineIntel") != "GenuineIntel"
