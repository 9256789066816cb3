"""Test-wide setup for the suite and the doctests of the package.

Built shared libraries go to a fresh per-run cache directory (never the user's cache),
and matplotlib draws off-screen. Each test process does its linear algebra on one
thread: pytest-xdist already runs one worker per core, and a BLAS thread pool per worker
on top of that oversubscribes the cores (its threads spin between calls). Measured on the
2-core machine, back to back: 249 s with the pools, 233 s with one thread each. Set
before numpy is first imported (matplotlib imports it); a value given outside wins.
"""

import os
import tempfile

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import matplotlib  # noqa: E402  (after the thread settings, which numpy reads once)

matplotlib.use("Agg")

if "FLATCTL_CACHE_DIR" not in os.environ:
    os.environ["FLATCTL_CACHE_DIR"] = tempfile.mkdtemp(prefix="flatctl-test-cache-")

# Property tests draw the same examples on every run (reproducible CI); set
# HYPOTHESIS_PROFILE=explore to draw new ones while developing.
try:
    from hypothesis import settings

    settings.register_profile("reproducible", derandomize=True)
    settings.register_profile("explore", derandomize=False)
    settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "reproducible"))
except ImportError:  # pragma: no cover - hypothesis is a test extra
    pass
