"""Suite-wide pytest settings."""

from mpe_foraging import _kernels


def pytest_configure(config):
    # pytest resets warning filters around every test: the world's own filter for its chunk kernels' expected numba
    # warning (envs/mpe_foraging/_kernels.py) is lost once the first test ends, so the suite applies it too
    config.addinivalue_line("filterwarnings",
                            f"ignore:{_kernels.NOTHING_TO_PARALLELISE}:numba.core.errors.NumbaPerformanceWarning")
