"""Suite-wide pytest settings."""

import os

# Under pytest-xdist (make test: one worker per core) each worker gets its share of the cores for torch's threads,
# and the CLIs it starts inherit it. Set before anything imports torch, which reads both when it loads (MKL's own
# count too: with OMP_NUM_THREADS alone the workers still spent more CPU time for the same tests). Two workers of
# 2 threads each on 2 cores wait on each other's threads; the suite ran slower than on one process.
_WORKERS = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
if _WORKERS > 1:
    for _name in ("OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(_name, str(max(1, len(os.sched_getaffinity(0)) // _WORKERS)))

from mpe_foraging import _kernels  # noqa: E402  (after the thread setting)


def pytest_configure(config):
    # pytest resets warning filters around every test: the world's own filter for its chunk kernels' expected numba
    # warning (envs/mpe_foraging/_kernels.py) is lost once the first test ends, so the suite applies it too
    config.addinivalue_line("filterwarnings",
                            f"ignore:{_kernels.NOTHING_TO_PARALLELISE}:numba.core.errors.NumbaPerformanceWarning")
